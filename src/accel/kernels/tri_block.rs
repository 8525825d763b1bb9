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
    /// No triangles (every lane unused).
    pub(crate) const EMPTY: TriBlock = TriBlock {
        v: [[[0.0; LANES]; 3]; 3],
        prim: [u32::MAX; LANES],
        degenerate: 0,
    };

    /// Writes triangle `prim`, `tri`, into `lane` (not marked degenerate: the caller's
    /// triangles have area).
    #[inline(always)]
    pub(crate) fn put(&mut self, lane: usize, tri: &[Vec3; 3], prim: u32) {
        for (vi, p) in tri.iter().enumerate() {
            for a in 0..3 {
                self.v[vi][a][lane] = p[a];
            }
        }
        self.prim[lane] = prim;
    }

    /// Fills the block with the triangles `ids` (at most eight) of `tris`, lane by lane;
    /// the lanes past them keep what they held (the kernels ignore lanes past a count).
    #[inline(always)]
    pub(crate) fn gather(&mut self, tris: &[[Vec3; 3]], ids: &[u32]) {
        for (lane, &t) in ids.iter().enumerate() {
            self.put(lane, &tris[t as usize], t);
        }
    }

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

#[cfg(target_arch = "x86_64")]
pub(crate) use x86::gather_avx2;

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::TriBlock;
    use crate::math::Vec3;

    /// [`TriBlock::gather`] with AVX2: the first eight floats of each triangle are loaded
    /// as one vector and the eight vectors transposed in registers, so the block's rows are
    /// written whole (the kernels' row loads then forward from these stores, where scalar
    /// stores into a row would stall them). Lanes past `ids` get zeros.
    ///
    /// # Safety
    /// The CPU must support AVX2, and the caller must be compiled with it enabled.
    #[inline(always)]
    pub(crate) unsafe fn gather_avx2(b: &mut TriBlock, tris: &[[Vec3; 3]], ids: &[u32]) {
        debug_assert!(ids.len() <= 8);
        const _: () = assert!(std::mem::size_of::<[Vec3; 3]>() == 36);
        let zero = _mm256_setzero_ps();
        let mut rows = [zero; 8];
        let mut last = [0f32; 8];
        for (lane, &t) in ids.iter().enumerate() {
            let tri = &tris[t as usize];
            // Nine floats: the first eight as a vector, the ninth (v2.z) alone.
            rows[lane] = _mm256_loadu_ps(tri.as_ptr() as *const f32);
            last[lane] = tri[2].z;
            b.prim[lane] = t;
        }
        let [r0, r1, r2, r3, r4, r5, r6, r7] = rows;
        let t0 = _mm256_unpacklo_ps(r0, r1);
        let t1 = _mm256_unpackhi_ps(r0, r1);
        let t2 = _mm256_unpacklo_ps(r2, r3);
        let t3 = _mm256_unpackhi_ps(r2, r3);
        let t4 = _mm256_unpacklo_ps(r4, r5);
        let t5 = _mm256_unpackhi_ps(r4, r5);
        let t6 = _mm256_unpacklo_ps(r6, r7);
        let t7 = _mm256_unpackhi_ps(r6, r7);
        let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
        let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
        let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
        let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
        let u4 = _mm256_shuffle_ps::<0x44>(t4, t6);
        let u5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
        let u6 = _mm256_shuffle_ps::<0x44>(t5, t7);
        let u7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
        // Row f holds float f of every lane: v0.xyz, v1.xyz, v2.xy.
        let f = [
            _mm256_permute2f128_ps::<0x20>(u0, u4),
            _mm256_permute2f128_ps::<0x20>(u1, u5),
            _mm256_permute2f128_ps::<0x20>(u2, u6),
            _mm256_permute2f128_ps::<0x20>(u3, u7),
            _mm256_permute2f128_ps::<0x31>(u0, u4),
            _mm256_permute2f128_ps::<0x31>(u1, u5),
            _mm256_permute2f128_ps::<0x31>(u2, u6),
            _mm256_permute2f128_ps::<0x31>(u3, u7),
        ];
        for (k, row) in f.iter().enumerate() {
            _mm256_store_ps(b.v[k / 3][k % 3].as_mut_ptr(), *row);
        }
        _mm256_store_ps(b.v[2][2].as_mut_ptr(), _mm256_loadu_ps(last.as_ptr()));
        b.degenerate = 0;
    }
}
