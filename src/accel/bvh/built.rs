//! The binary tree every builder makes, and the limits on its shape that size the traversal
//! stacks: a build cannot exceed them, because every builder stops splitting by cost or
//! position at `MAX_SPLIT_DEPTH` and halves by index below it.

use super::node::Node;
use crate::math::Aabb;

/// Leaves hold at most this many primitives (one `kernels::TriBlock`): larger sets are always
/// split, by index when nothing else separates them.
pub(crate) const MAX_LEAF: usize = 8;

/// Depth past which builders split only by median index.
pub(crate) const MAX_SPLIT_DEPTH: usize = 64;

/// Deepest leaf (root = 1) of any built tree: `MAX_SPLIT_DEPTH` levels, then halvings by
/// index of at most 2^32 primitives (32 levels), then the leaf.
pub(crate) const MAX_DEPTH: usize = MAX_SPLIT_DEPTH + 33;

/// Stack entries a binary traversal needs: one pop and two pushes per level.
pub(crate) const BINARY_STACK: usize = MAX_DEPTH + 1;

/// Stack entries a traversal of the 8-wide collapse needs: each wide level spans at least one
/// binary level and pushes at most seven entries.
pub(crate) const WIDE_STACK: usize = 7 * MAX_DEPTH + 1;

/// Output of a build: nodes (root at 0, children adjacent and after their parent) and the
/// primitive indices in leaf order.
pub struct Built {
    pub(crate) nodes: Vec<Node>,
    pub(crate) prims: Vec<u32>,
}

impl Built {
    /// The tree of no primitives: one empty leaf.
    pub fn empty() -> Self {
        Built {
            nodes: vec![Node::leaf(Aabb::EMPTY, 0, 0)],
            prims: Vec::new(),
        }
    }

    /// Depth of the deepest leaf (root = 1).
    pub(crate) fn depth(&self) -> usize {
        // Parents come before their children: one pass in order.
        let mut depth = vec![0u8; self.nodes.len()];
        depth[0] = 1;
        let mut deepest = 1;
        for (i, n) in self.nodes.iter().enumerate() {
            if n.is_leaf() {
                deepest = deepest.max(depth[i] as usize);
            } else {
                let c = n.offset as usize;
                depth[c] = depth[i].saturating_add(1);
                depth[c + 1] = depth[i].saturating_add(1);
            }
        }
        deepest
    }
}
