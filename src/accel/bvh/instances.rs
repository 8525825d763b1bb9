//! The top level of a frame: a binary BVH over the instances' world boxes (reference section
//! 7, two-level hierarchies), walked by single rays and packets, handing each leaf's instances
//! to the caller. A commit that moves some instances refits it (all of it, or only the paths
//! above the moved ones), and rebuilds when the refit has grown its SAH cost too much
//! (refit with a rebuild trigger, reference 6.4.1).

use std::sync::Arc;

use super::built::Built;
use super::node::Node;
use super::refit::fit;
use super::{build_binned, traverse};
use crate::accel::packet::PacketQuery;
use crate::accel::sah::SAH_INSTANCES;
use crate::error::{try_copy, try_vec, Result};
use crate::math::Aabb;
use crate::math::RayPre;

/// No parent: the root's entry in `Topology::parent`.
const ROOT_PARENT: u32 = u32::MAX;

/// A BVH whose primitives are instance slots.
#[derive(Clone, Debug)]
pub(crate) struct InstanceTree {
    nodes: Vec<Node>,
    /// What refits keep: shared by every tree refitted from one build.
    topology: Arc<Topology>,
    /// `sum over nodes of weight * area`, the SAH cost before dividing by the root's area;
    /// kept up to date by path refits, which change a few areas.
    weighted_area: f64,
    /// The SAH cost when built.
    built_cost: f32,
}

#[derive(Debug)]
struct Topology {
    /// Instance slots in leaf order.
    slots: Vec<u32>,
    /// Each node's parent (`ROOT_PARENT` for the root).
    parent: Vec<u32>,
    /// The leaf holding each slot.
    leaf_of: Vec<u32>,
}

/// A node's weight in the SAH cost (its area times this, over the root's area).
fn weight(n: &Node) -> f64 {
    if n.is_leaf() {
        SAH_INSTANCES.leaf(1.0, n.count() as usize) as f64
    } else {
        SAH_INSTANCES.inner(1.0) as f64
    }
}

fn weighted_area(nodes: &[Node]) -> f64 {
    nodes
        .iter()
        .map(|n| weight(n) * n.bounds().area_f64())
        .sum()
}

impl InstanceTree {
    /// The tree over no instance.
    pub(crate) fn empty() -> Self {
        let Built { nodes, prims } = Built::empty();
        Self::with_topology(nodes, prims).expect("the empty tree allocates nothing")
    }

    /// The tree over instances with world boxes `bounds` (slot `i` is `bounds[i]`); fails only
    /// with `OutOfMemory`. Runs on the current rayon pool.
    pub(crate) fn build(bounds: &[Aabb]) -> Result<Self> {
        let Built { nodes, prims } = build_binned::build(bounds, &SAH_INSTANCES)?;
        Self::with_topology(nodes, prims)
    }

    fn with_topology(nodes: Vec<Node>, slots: Vec<u32>) -> Result<Self> {
        let mut parent = try_vec(nodes.len())?;
        parent.resize(nodes.len(), ROOT_PARENT);
        let mut leaf_of = try_vec(slots.len())?;
        leaf_of.resize(slots.len(), 0);
        for (i, n) in nodes.iter().enumerate() {
            let (first, count) = (n.offset as usize, n.count() as usize);
            if n.is_leaf() {
                for &s in &slots[first..first + count] {
                    leaf_of[s as usize] = i as u32;
                }
            } else {
                parent[first] = i as u32;
                parent[first + 1] = i as u32;
            }
        }
        let mut tree = Self {
            weighted_area: weighted_area(&nodes),
            nodes,
            topology: Arc::new(Topology {
                slots,
                parent,
                leaf_of,
            }),
            built_cost: 0.0,
        };
        tree.built_cost = tree.sah_cost();
        Ok(tree)
    }

    /// The same tree fitted to the boxes `bounds(slot)`, which changed only for the slots in
    /// `moved` (every slot when `None`). A short list rewrites the boxes on the paths from
    /// their leaves up, stopping where a box comes out unchanged; otherwise every box is
    /// refitted (in parallel on the current rayon pool). Fails only with `OutOfMemory`.
    pub(crate) fn refitted(
        &self,
        moved: Option<&[u32]>,
        bounds: &(impl Fn(u32) -> Aabb + Sync),
    ) -> Result<Self> {
        let mut nodes = try_copy(&self.nodes)?;
        let topo = &self.topology;
        let weighted_area = match moved {
            None => {
                fit(&mut nodes, &topo.slots, bounds);
                weighted_area(&nodes)
            }
            Some(moved) => {
                let mut sum = self.weighted_area;
                for &slot in moved {
                    let mut i = topo.leaf_of[slot as usize];
                    while i != ROOT_PARENT {
                        let n = nodes[i as usize];
                        let b = if n.is_leaf() {
                            let (first, count) = (n.offset as usize, n.count() as usize);
                            topo.slots[first..first + count]
                                .iter()
                                .fold(Aabb::EMPTY, |b, &s| b.union(bounds(s)))
                        } else {
                            let l = n.offset as usize;
                            nodes[l].bounds().union(nodes[l + 1].bounds())
                        };
                        if b == n.bounds() {
                            break;
                        }
                        sum += weight(&n) * (b.area_f64() - n.bounds().area_f64());
                        nodes[i as usize].set_bounds(b);
                        i = topo.parent[i as usize];
                    }
                }
                sum
            }
        };
        Ok(Self {
            nodes,
            topology: topo.clone(),
            weighted_area,
            built_cost: self.built_cost,
        })
    }

    /// The SAH cost (`accel::sah`, instance leaves): the expected cost of a ray through the
    /// tree, relative to entering the root; 0 for an empty or degenerate tree.
    pub(crate) fn sah_cost(&self) -> f32 {
        let root = self.nodes[0].bounds().area_f64();
        if root > 0.0 && root.is_finite() && self.weighted_area.is_finite() {
            (self.weighted_area / root) as f32
        } else {
            0.0
        }
    }

    /// The SAH cost the tree had when built (refits keep it, to measure their growth).
    pub(crate) fn built_cost(&self) -> f32 {
        self.built_cost
    }

    /// Heap bytes of the nodes and the topology.
    pub(crate) fn memory_bytes(&self) -> usize {
        let t = &self.topology;
        self.nodes.capacity() * std::mem::size_of::<Node>()
            + (t.slots.capacity() + t.parent.capacity() + t.leaf_of.capacity()) * 4
    }

    /// The root's box (empty for no instance).
    pub(crate) fn bounds(&self) -> Aabb {
        self.nodes[0].bounds()
    }

    fn leaf_slots(&self, first: u32, count: u32) -> &[u32] {
        &self.topology.slots[first as usize..(first + count) as usize]
    }

    /// Visits the instances whose boxes the ray enters within `(tnear, tfar)`, nearest leaf
    /// first; `visit(slot, tfar)` lowers `tfar` when it finds a closer hit.
    #[inline]
    pub(crate) fn closest(
        &self,
        r: &RayPre,
        tnear: f32,
        tfar: &mut f32,
        mut visit: impl FnMut(usize, &mut f32),
    ) {
        traverse::closest(&self.nodes, r, tnear, tfar, |first, count, tfar| {
            for &slot in self.leaf_slots(first, count) {
                visit(slot as usize, tfar);
            }
        });
    }

    /// Whether `blocks(slot)` holds for an instance whose box the ray enters within
    /// `(tnear, tfar)`; stops at the first.
    #[inline]
    pub(crate) fn any(
        &self,
        r: &RayPre,
        tnear: f32,
        tfar: f32,
        mut blocks: impl FnMut(usize) -> bool,
    ) -> bool {
        traverse::any(&self.nodes, r, tnear, tfar, |first, count| {
            self.leaf_slots(first, count)
                .iter()
                .any(|&slot| blocks(slot as usize))
        })
    }

    /// Walks the packet's rays through the tree; at each leaf, `visit(q, slot, ray_first)`
    /// handles the rays from `ray_first` on (the first active one entering the leaf). With
    /// `any_hit`, the walk ends once no ray is left active.
    #[inline]
    pub(crate) fn packet(
        &self,
        q: &mut PacketQuery,
        any_hit: bool,
        mut visit: impl FnMut(&mut PacketQuery, u32, usize),
    ) {
        traverse::packet(&self.nodes, q, 0, any_hit, |q, first, count, rfirst| {
            for &slot in self.leaf_slots(first, count) {
                visit(q, slot, rfirst);
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;

    fn boxes(n: usize, shift: impl Fn(usize) -> f32) -> Vec<Aabb> {
        (0..n)
            .map(|i| {
                let c = Vec3::new((i % 13) as f32, (i / 13 % 7) as f32, (i / 91) as f32 * 2.0);
                let c = c + Vec3::splat(shift(i));
                Aabb::new(c - 0.4, c + 0.4)
            })
            .collect()
    }

    /// Refitting the paths above a few moved boxes gives the same boxes as refitting all
    /// of them, and keeps the SAH cost as recomputed from scratch.
    #[test]
    fn path_refit_matches_the_full_refit() {
        let n = 1000;
        let tree = InstanceTree::build(&boxes(n, |_| 0.0)).expect("build");
        let moved: Vec<u32> = vec![3, 4, 250, 251, 600, 999];
        let after = boxes(n, |i| {
            if moved.contains(&(i as u32)) {
                3.5
            } else {
                0.0
            }
        });
        let bounds = |s: u32| after[s as usize];
        let path = tree.refitted(Some(&moved), &bounds).expect("path refit");
        let full = tree.refitted(None, &bounds).expect("full refit");
        assert_eq!(path.nodes, full.nodes);
        let exact = (weighted_area(&path.nodes) / path.nodes[0].bounds().area_f64()) as f32;
        assert!(
            (path.sah_cost() - exact).abs() <= 1e-5 * exact,
            "{} vs {exact}",
            path.sah_cost()
        );
        assert_eq!(path.built_cost(), tree.built_cost());
        // The original is untouched: frames still tracing read it.
        assert_eq!(
            tree.nodes,
            InstanceTree::build(&boxes(n, |_| 0.0)).unwrap().nodes
        );
    }

    /// Every slot's leaf contains its box after any refit: the tree stays conservative.
    #[test]
    fn refitted_leaves_contain_their_boxes() {
        let n = 300;
        let tree = InstanceTree::build(&boxes(n, |_| 0.0)).expect("build");
        let after = boxes(n, |i| (i * 37 % 11) as f32 - 5.0);
        let bounds = |s: u32| after[s as usize];
        let all: Vec<u32> = (0..n as u32).collect();
        for t in [
            tree.refitted(Some(&all), &bounds).unwrap(),
            tree.refitted(None, &bounds).unwrap(),
        ] {
            for (s, b) in after.iter().enumerate() {
                let mut i = t.topology.leaf_of[s];
                while i != ROOT_PARENT {
                    let nb = t.nodes[i as usize].bounds();
                    assert!(nb.union(*b) == nb, "node {i} misses slot {s}");
                    i = t.topology.parent[i as usize];
                }
            }
        }
    }
}
