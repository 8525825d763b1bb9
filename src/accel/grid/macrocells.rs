//! Macrocells (reference 7.3): blocks of `MACRO`^3 cells with one flag saying whether any of
//! them holds a triangle, so that a ray crosses an empty block in one step.

/// Cells per macrocell along each axis.
pub(super) const MACRO: u32 = 4;

pub(super) struct Macrocells {
    pub(super) dims: [u32; 3],
    /// 1 where the block holds a triangle; x fastest, z slowest, as the cells.
    pub(super) full: Vec<u8>,
}

impl Macrocells {
    /// Whether the block of macrocell coordinates `m` holds a triangle.
    #[inline(always)]
    pub(super) fn is_full(&self, m: [u32; 3]) -> bool {
        let i = m[0] as usize
            + self.dims[0] as usize * (m[1] as usize + self.dims[1] as usize * m[2] as usize);
        debug_assert!(i < self.full.len());
        // SAFETY: the traversal passes coordinates of cells inside the grid, divided by MACRO.
        unsafe { *self.full.get_unchecked(i) != 0 }
    }

    pub(super) fn memory_bytes(&self) -> usize {
        self.full.capacity()
    }
}
