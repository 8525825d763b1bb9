//! Refitting (reference section 6.4.1): keep the topology, recompute every box bottom-up from
//! the moved vertices. The top levels split into independent subtrees refitted in parallel;
//! builds that do not track bounds while splitting (spatial median, Morton) fit them the same way.

use super::node::Node;
use super::Bvh;
use crate::error::{try_copy, Result};
use crate::geometry::TriangleMesh;
use crate::math::Aabb;

/// Subtrees at this depth and above are refitted as separate tasks (up to 2^PAR_DEPTH).
const PAR_DEPTH: usize = 6;
/// Trees smaller than this are refitted on the calling thread only.
const PAR_NODES: usize = 1 << 14;

/// The node array shared by refit tasks. Each task writes only the nodes of its own subtree,
/// and every node belongs to exactly one subtree, so the writes never overlap.
struct Nodes(*mut Node);
unsafe impl Send for Nodes {}
unsafe impl Sync for Nodes {}

/// Recomputes every node's box from `leaf_bounds(prim)`, bottom-up.
pub(crate) fn fit(nodes: &mut [Node], prims: &[u32], leaf_bounds: &(impl Fn(u32) -> Aabb + Sync)) {
    if nodes.len() < PAR_NODES {
        // Children always follow their parent, so a reverse sweep sees them first.
        for i in (0..nodes.len()).rev() {
            let n = nodes[i];
            let b = if n.is_leaf() {
                leaf_box(&n, prims, leaf_bounds)
            } else {
                nodes[n.offset as usize]
                    .bounds()
                    .union(nodes[n.offset as usize + 1].bounds())
            };
            nodes[i].set_bounds(b);
        }
        return;
    }
    let ptr = Nodes(nodes.as_mut_ptr());
    fit_subtree(&ptr, nodes.len(), 0, prims, leaf_bounds, 0);
}

fn leaf_box(n: &Node, prims: &[u32], leaf_bounds: &impl Fn(u32) -> Aabb) -> Aabb {
    prims[n.offset as usize..(n.offset + n.count()) as usize]
        .iter()
        .fold(Aabb::EMPTY, |b, &p| b.union(leaf_bounds(p)))
}

fn fit_subtree(
    nodes: &Nodes,
    len: usize,
    i: usize,
    prims: &[u32],
    leaf_bounds: &(impl Fn(u32) -> Aabb + Sync),
    depth: usize,
) -> Aabb {
    assert!(i < len);
    // SAFETY: `i` is in bounds, and node `i` is read and written only by this call: a tree
    // reaches every node exactly once.
    let n = unsafe { *nodes.0.add(i) };
    let b = if n.is_leaf() {
        leaf_box(&n, prims, leaf_bounds)
    } else {
        let (l, r) = (n.offset as usize, n.offset as usize + 1);
        let (bl, br) = if depth < PAR_DEPTH {
            rayon::join(
                || fit_subtree(nodes, len, l, prims, leaf_bounds, depth + 1),
                || fit_subtree(nodes, len, r, prims, leaf_bounds, depth + 1),
            )
        } else {
            (
                fit_subtree(nodes, len, l, prims, leaf_bounds, depth + 1),
                fit_subtree(nodes, len, r, prims, leaf_bounds, depth + 1),
            )
        };
        bl.union(br)
    };
    // SAFETY: as above.
    unsafe { (*nodes.0.add(i)).set_bounds(b) };
    b
}

impl Bvh {
    /// A copy to refit, made fallibly (frames still tracing keep the original).
    pub(crate) fn try_clone(&self) -> Result<Bvh> {
        Ok(Bvh {
            nodes: try_copy(&self.nodes)?,
            prims: try_copy(&self.prims)?,
            wide: self.wide.try_clone()?,
            isa: self.isa,
            topology: self.topology,
        })
    }

    /// Refits to `mesh`, which must have the connectivity the tree was built for. Runs on the
    /// current rayon pool (the caller installs the context's). With the wide collapse, only
    /// the wide tree is refitted, and the binary boxes are read through it (`node_bounds`).
    pub fn refit(&mut self, mesh: &TriangleMesh) {
        if self.is_empty() {
            return;
        }
        if self.wide.blocks.is_empty() {
            fit(&mut self.nodes, &self.prims, &|p| mesh.triangle_bounds(p));
            return;
        }
        let root = self.wide.refit(mesh);
        if self.nodes.len() == 1 {
            // A one-leaf tree has no lanes to hold its box.
            self.nodes[0].set_bounds(root);
        }
    }

    /// Refits to `mesh` from `fitted`, the vertices the tree fits now: when few of them moved,
    /// only the blocks holding their triangles and the boxes above those are rewritten (the
    /// result is the full refit's, bit for bit: untouched boxes are the same unions of the
    /// same vertices). Fails only with `OutOfMemory`, before changing anything.
    pub(crate) fn refit_from(
        &mut self,
        mesh: &TriangleMesh,
        fitted: Option<&TriangleMesh>,
    ) -> Result<()> {
        let Some(old) = fitted.filter(|_| !self.wide.blocks.is_empty() && self.nodes.len() > 1)
        else {
            self.refit(mesh);
            return Ok(());
        };
        if !self.wide.refit_partial(mesh, old)? {
            self.refit(mesh);
        }
        Ok(())
    }

    /// The refit before the wide tree was refitted directly: the binary tree from the mesh,
    /// then the wide tree from the binary tree and the mesh. The tests' reference.
    #[cfg(test)]
    pub(crate) fn refit_two_pass(&mut self, mesh: &TriangleMesh) {
        fit(&mut self.nodes, &self.prims, &|p| mesh.triangle_bounds(p));
        self.wide.refit_from_binary(&self.nodes, mesh);
    }
}
