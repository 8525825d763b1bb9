//! A kd-tree as a builder makes it, before `layout` packs it into nodes and blocks, and what
//! builders are given and told.

use crate::math::Aabb;

/// A triangle in a node: its index and its bounds clipped to the node's cell.
#[derive(Clone, Copy, Debug)]
pub(super) struct Ref {
    pub(super) tri: u32,
    pub(super) bounds: Aabb,
}

/// How a build runs.
#[derive(Clone, Copy)]
pub(super) struct Plan {
    /// Nodes of at most this many triangles are left unbuilt (lazy cells, built when a ray
    /// first reaches them); 0 builds everything.
    pub(super) lazy_max: usize,
    /// Whether triangles straddling a split are clipped to each side (perfect splits); else
    /// their bounds are only cut at the plane (the eager top of a lazy build, whose cells
    /// clip again when built).
    pub(super) clip: bool,
    /// Whether the build may use rayon (only on the context's pool: a lazy cell is built on
    /// the tracing thread, which may belong to no pool at all).
    pub(super) parallel: bool,
}

/// A node of the builder's tree.
pub(super) enum Tree {
    /// The triangles of a leaf (original indices).
    Leaf(Vec<u32>),
    /// A cell left for later, with its triangles.
    Lazy(Vec<Ref>),
    Inner {
        axis: usize,
        split: f32,
        below: Box<Tree>,
        above: Box<Tree>,
    },
}
