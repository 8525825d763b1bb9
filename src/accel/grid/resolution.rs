//! The grid's shape: about `density` cells per triangle, cells as near cubical as the
//! bounds allow (reference 7.1; Ize et al. 2006 use a few cells per triangle).

use glam::Vec3A;

use crate::math::{Aabb, Vec3};

/// Cells per axis the traversal's integer steps and the macrocell indices hold comfortably.
pub(super) const MAX_AXIS: u32 = 1 << 12;
/// Cells in all, so that cell starts (u32) and the cell array stay within bounds.
pub(super) const MAX_CELLS: u64 = 1 << 26;

/// The box a grid covers and how it is divided.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Shape {
    pub(super) lo: Vec3,
    pub(super) dims: [u32; 3],
    pub(super) cell: Vec3,
    pub(super) inv_cell: Vec3,
    /// The last cell coordinate per axis, as floats.
    pub(super) top: Vec3,
}

impl Shape {
    /// A grid over `bounds` (not empty) with about `density * triangles` cells.
    pub(super) fn fit(bounds: &Aabb, triangles: usize, density: f32) -> Shape {
        // A flat or thin mesh still gets cells of finite size along its thin axes: a
        // thousandth of the largest extent (and a floor for a single point).
        let ext = bounds.extent();
        let floor = (ext.max_element() * 1e-3).max(f32::MIN_POSITIVE * 1e6);
        let ext = ext.max(Vec3::splat(floor));
        let target = (density as f64 * triangles.max(1) as f64).clamp(1.0, MAX_CELLS as f64);
        let volume = ext.x as f64 * ext.y as f64 * ext.z as f64;
        let per_unit = (target / volume).cbrt();
        let mut dims = [0u32; 3];
        for (a, d) in dims.iter_mut().enumerate() {
            *d = ((ext[a] as f64 * per_unit).round() as u32).clamp(1, MAX_AXIS);
        }
        while dims.iter().map(|&d| d as u64).product::<u64>() > MAX_CELLS {
            for d in dims.iter_mut() {
                *d = (*d - *d / 8).max(1);
            }
        }
        // The box is widened by a cell's thousandth on each side, so that no triangle lies
        // exactly on its faces (the entry computations then never clamp a hit away).
        let raw = ext / Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32);
        let lo = bounds.min - raw * 1e-3;
        let hi = bounds.min + ext + raw * 1e-3;
        let cell = (hi - lo) / Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32);
        Shape {
            lo,
            dims,
            cell,
            inv_cell: Vec3::ONE / cell,
            top: Vec3::new(
                (dims[0] - 1) as f32,
                (dims[1] - 1) as f32,
                (dims[2] - 1) as f32,
            ),
        }
    }

    pub(super) fn cells(&self) -> usize {
        self.dims.iter().map(|&d| d as usize).product()
    }

    /// The box the grid covers.
    pub(super) fn bounds(&self) -> Aabb {
        let n = Vec3::new(
            self.dims[0] as f32,
            self.dims[1] as f32,
            self.dims[2] as f32,
        );
        Aabb::new(self.lo, self.lo + self.cell * n)
    }

    /// Index of cell `(x, y, z)`: x fastest, z slowest (slabs of z are contiguous).
    #[inline(always)]
    pub(super) fn index(&self, c: [u32; 3]) -> usize {
        (c[0] as usize)
            + self.dims[0] as usize * (c[1] as usize + self.dims[1] as usize * c[2] as usize)
    }

    /// Centre of cell `(x, y, z)`.
    pub(super) fn center(&self, c: [u32; 3]) -> Vec3 {
        self.lo + (Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32) + 0.5) * self.cell
    }

    /// The cells a triangle's bounding box overlaps, widened by `PAD` of a cell on each
    /// side so that a point the traversal places in a neighbouring cell through rounding
    /// still finds the triangle there: inclusive `(lo, hi)` cell coordinates, clamped to the
    /// grid, as `[lo_x, lo_y, lo_z, hi_x, hi_y, hi_z]`.
    #[inline(always)]
    pub(super) fn cell_range(&self, t: &[Vec3; 3]) -> CellRange {
        // Three lanes at a time (`Vec3A`): plain `Vec3` arithmetic stays scalar.
        let [a, b, c] = t.map(Vec3A::from);
        let (lo, hi) = (a.min(b).min(c), a.max(b).max(c));
        let (origin, inv) = (Vec3A::from(self.lo), Vec3A::from(self.inv_cell));
        let pad = Vec3A::splat(PAD);
        let top = Vec3A::from(self.top);
        let f0 = ((lo - origin) * inv - pad).max(Vec3A::ZERO).min(top);
        let f1 = ((hi - origin) * inv + pad).max(Vec3A::ZERO).min(top);
        // SAFETY: clamped to `[0, top]` (`max` and `min` drop NaN), and `top` fits a u16.
        let c = |x: f32| unsafe { x.to_int_unchecked::<i32>() as u16 };
        [c(f0.x), c(f0.y), c(f0.z), c(f1.x), c(f1.y), c(f1.z)]
    }
}

/// A triangle's inclusive cell range, `[lo_x, lo_y, lo_z, hi_x, hi_y, hi_z]` (`MAX_AXIS` fits
/// 16 bits).
pub(super) type CellRange = [u16; 6];
const _: () = assert!(MAX_AXIS <= 1 << 16);

/// `floor(f)` clamped to `0..=top`: once clamped to be non-negative, truncation is the floor
/// (and costs no call to libm's `floorf`, which x86-64 without SSE4.1 needs). NaN gives 0.
#[inline(always)]
pub(super) fn cell_coord(f: f32, top: f32) -> u32 {
    let c = f.max(0.0).min(top);
    // SAFETY: `max` and `min` return the non-NaN operand, so `c` lies in `[0, top]`, and
    // `top` (a cell count) fits an i32.
    unsafe { c.to_int_unchecked::<i32>() as u32 }
}

/// Padding of triangle ranges, in cells: far above the rounding of the cell coordinates and
/// of the traversal's boundary distances for rays that start within a few thousand cells of
/// the grid.
pub(super) const PAD: f32 = 1.0 / 256.0;
