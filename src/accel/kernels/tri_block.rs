//! A block of up to eight triangles in structure-of-arrays layout, the unit every engine's
//! leaves store: one SIMD load per coordinate reads a vertex of all eight.

use super::LANES;
use crate::geometry::TriangleMesh;
use crate::math::{Aabb, Vec3};

/// Up to eight triangles (a leaf, a cell's run): `v[vertex][axis][lane]`, with the original
/// triangle index per lane. Lanes past the count are unused (`prim` is `u32::MAX` there).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub(crate) struct TriBlock {
    pub(crate) v: [[[f32; LANES]; 3]; 3],
    pub(crate) prim: [u32; LANES],
    /// Bit per lane: the triangle has zero area (its edges' cross product is exactly zero in
    /// double precision). Such triangles are never hit, even where rounding in the single
    /// precision test would find a non-zero determinant.
    pub(crate) degenerate: u8,
}

/// Whether a triangle has exactly zero area in double precision.
#[inline]
pub(crate) fn is_degenerate(t: &[Vec3; 3]) -> bool {
    let [a, b, c] = t.map(|p| p.as_dvec3());
    (b - a).cross(c - a) == glam::DVec3::ZERO
}

impl TriBlock {
    pub(crate) fn new(prims: &[u32], mesh: &TriangleMesh) -> Self {
        let mut b = TriBlock {
            v: [[[0.0; LANES]; 3]; 3],
            prim: [u32::MAX; LANES],
            degenerate: 0,
        };
        b.prim[..prims.len()].copy_from_slice(prims);
        b.refit(prims.len(), mesh);
        b
    }

    /// Rewrites the first `count` lanes from `mesh` and returns their bounds.
    #[inline]
    pub(crate) fn refit(&mut self, count: usize, mesh: &TriangleMesh) -> Aabb {
        let mut bounds = Aabb::EMPTY;
        self.degenerate = 0;
        for lane in 0..count.min(LANES) {
            let tri = mesh.triangle(self.prim[lane]);
            bounds = bounds.union(Aabb::new(
                tri[0].min(tri[1]).min(tri[2]),
                tri[0].max(tri[1]).max(tri[2]),
            ));
            self.degenerate |= (is_degenerate(&tri) as u8) << lane;
            for (vi, vert) in tri.iter().enumerate() {
                for k in 0..3 {
                    self.v[vi][k][lane] = vert[k];
                }
            }
        }
        bounds
    }

    /// The triangle in `lane`.
    #[inline(always)]
    pub(crate) fn triangle(&self, lane: usize) -> [Vec3; 3] {
        let p = |vi: usize| {
            Vec3::new(
                self.v[vi][0][lane],
                self.v[vi][1][lane],
                self.v[vi][2][lane],
            )
        };
        [p(0), p(1), p(2)]
    }
}
