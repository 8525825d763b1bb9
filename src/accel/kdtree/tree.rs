//! A kd-tree as a builder makes it, before `layout` packs it into nodes and blocks.

/// A node of the builder's tree.
pub(super) enum Tree {
    /// The triangles of a leaf (original indices).
    Leaf(Vec<u32>),
    Inner {
        axis: usize,
        split: f32,
        below: Box<Tree>,
        above: Box<Tree>,
    },
}
