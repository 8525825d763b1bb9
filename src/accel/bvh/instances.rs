//! The top level of a frame: a binary BVH over the instances' world boxes (reference section
//! 7, two-level hierarchies), walked by single rays and packets, handing each leaf's instances
//! to the caller. A commit that moves some instances refits it (all of it, or only the paths
//! above the moved ones), and rebuilds when the refit has grown its SAH cost too much
//! (refit with a rebuild trigger, reference 6.4.1).

use std::sync::Arc;

use super::built::Built;
use super::node::Node;
#[cfg(target_arch = "x86_64")]
use super::packet;
use super::refit::fit;
use super::wide::{collapse_nodes, leaf_ref, WideNode, EMPTY, WIDTH};
use super::{build_binned, traverse, traverse_wide};
use crate::accel::isa::Isa;
use crate::accel::packet::{PacketQuery, RaySet};
use crate::accel::sah::SAH_INSTANCES;
use crate::error::{try_copy, try_push, try_vec, Result};
use crate::math::Aabb;
use crate::math::RayPre;

/// No parent: the root's entry in `Topology::parent`.
const ROOT_PARENT: u32 = u32::MAX;

/// Most slots the wide tree's leaf references can address (`wide::leaf_ref`); a larger top
/// level is walked through its binary nodes.
const WIDE_SLOTS: usize = 1 << 27;

/// A BVH whose primitives are instance slots: binary nodes (built, refitted, walked by packets)
/// and their 8-wide collapse (walked by single rays with the objects' SIMD box test, reference
/// section 6: the top level as fast as an object's tree).
#[derive(Clone, Debug)]
pub(crate) struct InstanceTree {
    nodes: Vec<Node>,
    /// The collapse of `nodes`, its boxes kept equal to theirs by every refit; `wide_root` is
    /// `EMPTY` for no instance (or more than `WIDE_SLOTS`).
    wide: Vec<WideNode>,
    wide_root: u32,
    isa: Isa,
    /// What refits keep: shared by every tree refitted from one build.
    topology: Arc<Topology>,
    /// `sum over nodes of weight * area`, the SAH cost before dividing by the root's area;
    /// kept up to date by path refits, which change a few areas.
    weighted_area: f64,
    /// The SAH cost when built.
    built_cost: f32,
    /// Refits since the build, and the binary nodes the last one changed (`None`: all, or
    /// unknown): what a spare tree of the previous generation copies to catch up.
    generation: u64,
    touched: Option<Vec<u32>>,
}

#[derive(Debug)]
struct Topology {
    /// Instance slots in leaf order.
    slots: Vec<u32>,
    /// Each node's parent (`ROOT_PARENT` for the root).
    parent: Vec<u32>,
    /// The leaf holding each slot.
    leaf_of: Vec<u32>,
    /// The wide lane (`node * WIDTH + lane`) of each binary node, `EMPTY` if none.
    lane_of: Vec<u32>,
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
        let mut lane_of = try_vec(nodes.len())?;
        lane_of.resize(nodes.len(), EMPTY);
        let mut wide = Vec::new();
        let wide_root = if slots.is_empty() || slots.len() > WIDE_SLOTS {
            EMPTY
        } else {
            wide.try_reserve_exact(nodes.len() / 4 + 1)?;
            collapse_nodes(&nodes, &mut wide, &mut lane_of, &mut |n| {
                Ok(leaf_ref(n.offset, n.count()))
            })?
        };
        let mut tree = Self {
            weighted_area: weighted_area(&nodes),
            nodes,
            wide,
            wide_root,
            isa: Isa::detect(),
            topology: Arc::new(Topology {
                slots,
                parent,
                leaf_of,
                lane_of,
            }),
            built_cost: 0.0,
            generation: 0,
            touched: None,
        };
        tree.built_cost = tree.sah_cost();
        Ok(tree)
    }

    /// The same tree fitted to the boxes `bounds(slot)`, which changed only for the slots in
    /// `moved` (every slot when `None`). A short list rewrites the boxes on the paths from
    /// their leaves up, stopping where a box comes out unchanged; otherwise every box is
    /// refitted (in parallel on the current rayon pool). The result is written into `spare`
    /// when it is an earlier refit of the same build that no frame holds any more (it first
    /// copies the nodes the refit after it changed): no allocation, and work that follows the
    /// change. Fails only with `OutOfMemory`.
    pub(crate) fn refitted(
        &self,
        spare: Option<InstanceTree>,
        moved: Option<&[u32]>,
        bounds: &(impl Fn(u32) -> Aabb + Sync),
    ) -> Result<Self> {
        let mut tree = match spare.filter(|s| Arc::ptr_eq(&s.topology, &self.topology)) {
            Some(mut spare) => {
                spare.catch_up(self);
                spare
            }
            None => Self {
                nodes: try_copy(&self.nodes)?,
                wide: try_copy(&self.wide)?,
                topology: self.topology.clone(),
                touched: None,
                ..*self
            },
        };
        tree.refit(moved, bounds)?;
        Ok(tree)
    }

    /// Makes this tree, an earlier refit of `newer`'s build, equal to `newer`.
    fn catch_up(&mut self, newer: &InstanceTree) {
        match &newer.touched {
            Some(list) if self.generation + 1 == newer.generation => {
                for &i in list {
                    let b = newer.nodes[i as usize].bounds();
                    self.nodes[i as usize].set_bounds(b);
                    self.set_lane(i as usize, b);
                }
            }
            _ => {
                self.nodes.copy_from_slice(&newer.nodes);
                self.wide.copy_from_slice(&newer.wide);
            }
        }
        self.weighted_area = newer.weighted_area;
        self.generation = newer.generation;
    }

    /// Gives the wide lane of binary node `i`, if it has one, the box `b`.
    fn set_lane(&mut self, i: usize, b: Aabb) {
        let lane = self.topology.lane_of[i];
        if lane != EMPTY && !self.wide.is_empty() {
            self.wide[lane as usize / WIDTH].set_box(lane as usize % WIDTH, b);
        }
    }

    /// `refitted` in place (see there), recording what changed for the next catch-up.
    fn refit(
        &mut self,
        moved: Option<&[u32]>,
        bounds: &(impl Fn(u32) -> Aabb + Sync),
    ) -> Result<()> {
        self.generation += 1;
        let topo = self.topology.clone();
        let Some(moved) = moved else {
            self.touched = None;
            fit(&mut self.nodes, &topo.slots, bounds);
            for i in 0..self.nodes.len() {
                self.set_lane(i, self.nodes[i].bounds());
            }
            self.weighted_area = weighted_area(&self.nodes);
            return Ok(());
        };
        let mut touched = self.touched.take().unwrap_or_default();
        touched.clear();
        for &slot in moved {
            let mut i = topo.leaf_of[slot as usize];
            while i != ROOT_PARENT {
                let n = self.nodes[i as usize];
                let b = if n.is_leaf() {
                    let (first, count) = (n.offset as usize, n.count() as usize);
                    topo.slots[first..first + count]
                        .iter()
                        .fold(Aabb::EMPTY, |b, &s| b.union(bounds(s)))
                } else {
                    let l = n.offset as usize;
                    self.nodes[l].bounds().union(self.nodes[l + 1].bounds())
                };
                if b == n.bounds() {
                    break;
                }
                try_push(&mut touched, i)?;
                self.weighted_area += weight(&n) * (b.area_f64() - n.bounds().area_f64());
                self.nodes[i as usize].set_bounds(b);
                self.set_lane(i as usize, b);
                i = topo.parent[i as usize];
            }
        }
        self.touched = Some(touched);
        Ok(())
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
            + self.wide.capacity() * std::mem::size_of::<WideNode>()
            + (t.slots.capacity() + t.parent.capacity() + t.leaf_of.capacity()) * 4
            + t.lane_of.capacity() * 4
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
        let slots = &self.topology.slots;
        if self.wide_root == EMPTY {
            traverse::closest(&self.nodes, r, tnear, tfar, |first, count, tfar| {
                for &slot in self.leaf_slots(first, count) {
                    visit(slot as usize, tfar);
                }
            });
            return;
        }
        let leaf = |first: usize, count: usize, tfar: &mut f32| {
            for &slot in &slots[first..first + count] {
                visit(slot as usize, tfar);
            }
        };
        // SAFETY: `wide` and `wide_root` come from `collapse_nodes` (refits change only boxes).
        unsafe {
            traverse_wide::closest_leaves(
                self.isa,
                &self.wide,
                self.wide_root,
                r,
                tnear,
                tfar,
                leaf,
            )
        }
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
        let slots = &self.topology.slots;
        if self.wide_root == EMPTY {
            return traverse::any(&self.nodes, r, tnear, tfar, |first, count| {
                self.leaf_slots(first, count)
                    .iter()
                    .any(|&slot| blocks(slot as usize))
            });
        }
        let leaf = |first: usize, count: usize| {
            slots[first..first + count]
                .iter()
                .any(|&slot| blocks(slot as usize))
        };
        // SAFETY: as in `closest`.
        unsafe {
            traverse_wide::any_leaves(self.isa, &self.wide, self.wide_root, r, tnear, tfar, leaf)
        }
    }

    /// Walks the packet's rays through the tree; at each leaf, `visit(q, slot, rays, first)`
    /// handles the rays from `first` on that may enter the leaf: those in `rays` (`None`: all
    /// active ones). With `any_hit`, the walk ends once no ray is left active.
    #[inline]
    pub(crate) fn packet(
        &self,
        q: &mut PacketQuery,
        any_hit: bool,
        mut visit: impl FnMut(&mut PacketQuery, u32, Option<&RaySet>, usize),
    ) {
        #[cfg(target_arch = "x86_64")]
        if self.isa == Isa::Avx2 && self.wide_root != EMPTY {
            let each = |q: &mut PacketQuery, slot: u32, rays: &RaySet| {
                visit(q, slot, Some(rays), rays.first)
            };
            // SAFETY: AVX2 was detected; `wide` comes from `collapse_nodes` over `slots`.
            let walked = unsafe {
                packet::instances(
                    &self.wide,
                    self.wide_root,
                    &self.topology.slots,
                    q,
                    any_hit,
                    each,
                )
            };
            if walked {
                return;
            }
        }
        traverse::packet(&self.nodes, q, 0, any_hit, |q, first, count, rfirst| {
            for &slot in self.leaf_slots(first, count) {
                visit(q, slot, None, rfirst);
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
        let path = tree
            .refitted(None, Some(&moved), &bounds)
            .expect("path refit");
        let full = tree.refitted(None, None, &bounds).expect("full refit");
        assert_eq!(path.nodes, full.nodes);
        // The wide lanes follow the binary boxes, whichever way the refit went.
        for t in [&path, &full] {
            let lanes = t.topology.lane_of.iter().enumerate();
            for (k, &lane) in lanes.filter(|(_, &l)| l != EMPTY) {
                let (node, lane) = (lane as usize / WIDTH, lane as usize % WIDTH);
                assert_eq!(
                    t.wide[node].lane_box(lane),
                    t.nodes[k].bounds(),
                    "lane of node {k}"
                );
            }
        }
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
            tree.refitted(None, Some(&all), &bounds).unwrap(),
            tree.refitted(None, None, &bounds).unwrap(),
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

    /// A refit into a spare (an earlier generation of the same build) gives the tree a refit
    /// into fresh memory gives, whether the spare is one generation behind (it copies what
    /// the last refit changed) or further (it copies everything).
    #[test]
    fn refits_into_a_spare_match_refits_into_fresh_memory() {
        let n = 700;
        let frame = |k: usize| {
            boxes(n, move |i| {
                if (i * 7 + k).is_multiple_of(50) {
                    k as f32 * 0.7
                } else {
                    0.0
                }
            })
        };
        let moved_at = |k: usize| -> Vec<u32> {
            (0..n as u32)
                .filter(|&i| {
                    (i as usize * 7 + k).is_multiple_of(50)
                        || (i as usize * 7 + k - 1).is_multiple_of(50)
                })
                .collect()
        };
        let mut fresh = vec![InstanceTree::build(&frame(0)).expect("build")];
        let mut spared = vec![fresh[0].clone()];
        for k in 1..6 {
            let b = frame(k);
            let bounds = |s: u32| b[s as usize];
            let moved = moved_at(k);
            let by_path = k % 3 != 0;
            let moved = by_path.then_some(&moved[..]);
            fresh.push(fresh[k - 1].refitted(None, moved, &bounds).unwrap());
            // The spare: two generations back (one behind the tree refitted), or, at k = 5,
            // the build itself (four behind).
            let spare = if k == 5 {
                spared[0].clone()
            } else if k >= 2 {
                spared[k - 2].clone()
            } else {
                spared[0].clone()
            };
            let t = spared[k - 1].refitted(Some(spare), moved, &bounds).unwrap();
            assert_eq!(t.nodes, fresh[k].nodes, "frame {k}");
            for (a, b) in t.wide.iter().zip(&fresh[k].wide) {
                assert_eq!(
                    (a.min, a.max, a.child),
                    (b.min, b.max, b.child),
                    "frame {k}"
                );
            }
            assert_eq!(t.sah_cost(), fresh[k].sah_cost(), "frame {k}");
            spared.push(t);
        }
    }
}
