//! The kd-tree's node: eight bytes (reference 5.1, Wald's compact layout), so that a cache
//! line holds eight nodes and a traversal step is one load.

/// An inner node (a split plane on one axis) or a leaf (a run of triangle blocks).
///
/// `bits & 3` is the axis of an inner node, or 3 for a leaf. An inner node's children are a
/// pair from `bits >> 4` on, the one below the plane first, so the nearer of the two is
/// found by adding the direction's sign bit; bits 2 and 3 say which child is an empty leaf,
/// so that traversal skips empty cells without visiting them (most cells a ray crosses are
/// empty). A leaf's triangles are the blocks from `bits >> 2` on, and its `data` is their
/// count.
#[derive(Clone, Copy, Debug)]
#[repr(C)]
pub(crate) struct KdNode {
    /// The split position (inner node) or the bits of the triangle count (leaf).
    data: u32,
    bits: u32,
}

const LEAF: u32 = 3;

/// A leaf's `data` marking a lazy cell: its `bits >> 2` is the cell's index.
const LAZY: u32 = u32::MAX;

impl KdNode {
    /// A leaf without triangles.
    pub(crate) const EMPTY: KdNode = KdNode {
        data: 0,
        bits: LEAF,
    };

    /// A cell built when a ray first reaches it (`KdTree::lazy[cell]`).
    pub(crate) fn lazy(cell: usize) -> Self {
        debug_assert!(cell <= MAX_INDEX);
        Self {
            data: LAZY,
            bits: (cell as u32) << 2 | LEAF,
        }
    }

    /// A leaf that is a lazy cell.
    #[inline(always)]
    pub(crate) fn is_lazy(self) -> bool {
        self.data == LAZY
    }

    /// A lazy cell's index.
    #[inline(always)]
    pub(crate) fn cell(self) -> usize {
        (self.bits >> 2) as usize
    }
}

/// Largest index a node can reference (nodes or blocks): 28 bits.
pub(crate) const MAX_INDEX: usize = (1 << 28) - 1;

impl KdNode {
    /// `empty`: bit 0 (1) when the child below (above) is an empty leaf.
    pub(crate) fn inner(axis: usize, split: f32, children: usize, empty: u32) -> Self {
        debug_assert!(axis < 3 && children < MAX_INDEX && empty < 3);
        Self {
            data: split.to_bits(),
            bits: (children as u32) << 4 | empty << 2 | axis as u32,
        }
    }

    /// Bit 0 (1): the child below (above) the plane is an empty leaf.
    #[inline(always)]
    pub(crate) fn empty_children(self) -> u32 {
        (self.bits >> 2) & 3
    }

    pub(crate) fn leaf(first_block: usize, triangles: usize) -> Self {
        debug_assert!(first_block <= MAX_INDEX && triangles <= u32::MAX as usize);
        Self {
            data: triangles as u32,
            bits: (first_block as u32) << 2 | LEAF,
        }
    }

    #[inline(always)]
    pub(crate) fn is_leaf(self) -> bool {
        self.bits & 3 == LEAF
    }

    /// The split axis of an inner node.
    #[inline(always)]
    pub(crate) fn axis(self) -> usize {
        (self.bits & 3) as usize
    }

    #[inline(always)]
    pub(crate) fn split(self) -> f32 {
        f32::from_bits(self.data)
    }

    /// The child below the plane (inner node); the one above follows it.
    #[inline(always)]
    pub(crate) fn below(self) -> usize {
        (self.bits >> 4) as usize
    }

    /// A leaf's first block.
    #[inline(always)]
    pub(crate) fn first_block(self) -> usize {
        (self.bits >> 2) as usize
    }

    /// A leaf's triangle count (not for lazy cells).
    #[inline(always)]
    pub(crate) fn triangles(self) -> usize {
        self.data as usize
    }
}

const _: () = assert!(std::mem::size_of::<KdNode>() == 8);
