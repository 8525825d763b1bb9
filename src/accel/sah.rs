//! The one SAH cost model shared by builds and reports (Goldsmith-Salmon / MacDonald-Booth;
//! reference section 6.1): expected cost of a random ray through the tree, relative to
//! entering the root.

#[derive(Clone, Copy, Debug)]
pub struct SahCosts {
    /// Cost of visiting an inner node (one box test pair).
    pub traversal: f32,
    /// Cost of one ray-triangle test.
    pub intersection: f32,
}

pub const SAH: SahCosts = SahCosts {
    traversal: 1.0,
    intersection: 1.0,
};

impl SahCosts {
    /// Cost of a leaf with `n` primitives, weighted by `area / root_area`.
    #[inline]
    pub fn leaf(&self, rel_area: f32, n: usize) -> f32 {
        rel_area * n as f32 * self.intersection
    }

    #[inline]
    pub fn inner(&self, rel_area: f32) -> f32 {
        rel_area * self.traversal
    }
}
