//! The one SAH cost model shared by builds and reports (Goldsmith-Salmon / MacDonald-Booth;
//! reference section 6.1): expected cost of a random ray through the tree, relative to
//! entering the root.

#[derive(Clone, Copy, Debug)]
pub struct SahCosts {
    /// Cost of visiting an inner node (one box test pair).
    pub traversal: f32,
    /// Cost of one primitive test: a block of `block` triangles tested at once.
    pub intersection: f32,
    /// Primitives one test decides together. Object BVHs keep their leaves in SIMD blocks of
    /// eight triangles (`bvh::wide`): a leaf of one triangle costs as much as one of eight,
    /// so leaves are sized for blocks (with a cost per triangle, leaves averaged 1.7
    /// triangles, leaving 80% of every block's lanes and memory unused).
    pub block: usize,
}

/// Object BVHs (triangles in blocks of eight); also what `sah_cost` reports.
pub const SAH: SahCosts = SahCosts {
    traversal: 1.0,
    intersection: 1.0,
    block: 8,
};

/// The top level: each instance in a leaf is a traversal of its own, after a transform into
/// its object's space, worth several node steps; so a leaf holds one instance (its box then
/// tested by its wide parent, before any transform) unless splitting cannot separate boxes.
pub const SAH_INSTANCES: SahCosts = SahCosts {
    block: 1,
    intersection: 8.0,
    ..SAH
};

impl SahCosts {
    /// Cost of a leaf with `n` primitives, weighted by `area / root_area`.
    #[inline]
    pub fn leaf(&self, rel_area: f32, n: usize) -> f32 {
        rel_area * n.div_ceil(self.block) as f32 * self.intersection
    }

    #[inline]
    pub fn inner(&self, rel_area: f32) -> f32 {
        rel_area * self.traversal
    }
}
