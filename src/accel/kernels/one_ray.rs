//! The watertight triangle test (`geometry::triangle`) of one ray against a block of eight
//! triangles, for any engine whose leaves hold `TriBlock`s: lane by lane in scalar code, all
//! eight at once with AVX2, with the same operations in the same order per lane, so every
//! path finds the same hits bit for bit.

use super::{TriBlock, LANES};
use crate::accel::hit::ObjHit;
use crate::geometry::intersect_triangle;
use crate::math::{RayPre, Vec3};

/// Closest hit among the first `count` triangles of `b` with `tnear < t < hit.t`, as testing
/// each lane in order finds it (ties keep the lower lane); updates `hit`.
#[inline(always)]
pub(crate) fn closest_scalar(
    b: &TriBlock,
    count: usize,
    r: &RayPre,
    tnear: f32,
    hit: &mut ObjHit,
) -> bool {
    let mut found = false;
    for lane in (0..count).filter(|&l| b.degenerate & (1 << l) == 0) {
        let [v0, v1, v2] = b.triangle(lane);
        if let Some(h) = intersect_triangle(r, v0, v1, v2, tnear, hit.t) {
            *hit = ObjHit {
                t: h.t,
                u: h.u,
                v: h.v,
                prim: b.prim[lane],
            };
            found = true;
        }
    }
    found
}

/// Whether one of the first `count` triangles of `b` lies in `(tnear, tfar)`.
#[inline(always)]
pub(crate) fn any_scalar(b: &TriBlock, count: usize, r: &RayPre, tnear: f32, tfar: f32) -> bool {
    (0..count)
        .filter(|&l| b.degenerate & (1 << l) == 0)
        .any(|lane| {
            let [v0, v1, v2] = b.triangle(lane);
            intersect_triangle(r, v0, v1, v2, tnear, tfar).is_some()
        })
}

#[cfg(target_arch = "x86_64")]
pub(crate) use x86::{any_avx2, closest_avx2};

/// The test of one ray against a block, as a traversal runs it at each leaf or cell: one
/// instruction set's plain test (each instantiated inside a function compiled for that set),
/// or a filter's (`Filtered`), which carries the caller's callback.
pub(crate) trait Kernel {
    fn closest(
        &mut self,
        b: &TriBlock,
        count: usize,
        r: &RayPre,
        tnear: f32,
        hit: &mut ObjHit,
    ) -> bool;
    fn any(&mut self, b: &TriBlock, count: usize, r: &RayPre, tnear: f32, tfar: f32) -> bool;
    /// Fills `b` with the triangles `ids` (at most eight) of `tris`, for engines that
    /// gather a block per test instead of storing blocks (`TriBlock::gather`).
    fn gather(b: &mut TriBlock, tris: &[[Vec3; 3]], ids: &[u32]);
}

pub(crate) struct Scalar;
impl Kernel for Scalar {
    #[inline(always)]
    fn closest(
        &mut self,
        b: &TriBlock,
        count: usize,
        r: &RayPre,
        tnear: f32,
        hit: &mut ObjHit,
    ) -> bool {
        closest_scalar(b, count, r, tnear, hit)
    }
    #[inline(always)]
    fn any(&mut self, b: &TriBlock, count: usize, r: &RayPre, tnear: f32, tfar: f32) -> bool {
        any_scalar(b, count, r, tnear, tfar)
    }
    #[inline(always)]
    fn gather(b: &mut TriBlock, tris: &[[Vec3; 3]], ids: &[u32]) {
        b.gather(tris, ids)
    }
}

/// A candidate hit handed to a filter: accepted (`true`) or rejected.
pub(crate) type Accept<'a> = dyn FnMut(&ObjHit) -> bool + 'a;

/// The kernel of objects with a hit filter: every hit the plain test would consider (inside
/// `(tnear, hit.t)`) goes to `accept`, nearest first within a block, and only accepted ones
/// count, so a rejected triangle is as if absent. Lane by lane in scalar code, with the plain
/// test's formula: filtered and plain objects find the same candidates.
pub(crate) struct Filtered<'a, 'f> {
    pub(crate) accept: &'a mut Accept<'f>,
}

impl Filtered<'_, '_> {
    /// The block's hits in `(tnear, tfar)`, nearest first (equal distances by lane).
    #[inline]
    fn candidates(
        b: &TriBlock,
        count: usize,
        r: &RayPre,
        tnear: f32,
        tfar: f32,
    ) -> ([ObjHit; LANES], usize) {
        let mut c = [ObjHit::miss(tfar); LANES];
        let mut n = 0;
        for lane in (0..count.min(LANES)).filter(|&l| b.degenerate & (1 << l) == 0) {
            let [v0, v1, v2] = b.triangle(lane);
            if let Some(h) = intersect_triangle(r, v0, v1, v2, tnear, tfar) {
                let hit = ObjHit {
                    t: h.t,
                    u: h.u,
                    v: h.v,
                    prim: b.prim[lane],
                };
                // Insertion by distance; the stable order keeps lanes for ties.
                let mut j = n;
                while j > 0 && c[j - 1].t > hit.t {
                    c[j] = c[j - 1];
                    j -= 1;
                }
                c[j] = hit;
                n += 1;
            }
        }
        (c, n)
    }
}

impl Kernel for Filtered<'_, '_> {
    fn closest(
        &mut self,
        b: &TriBlock,
        count: usize,
        r: &RayPre,
        tnear: f32,
        hit: &mut ObjHit,
    ) -> bool {
        let (c, n) = Self::candidates(b, count, r, tnear, hit.t);
        // Nearest first: the first accepted one is the block's closest.
        for cand in &c[..n] {
            if (self.accept)(cand) {
                *hit = *cand;
                return true;
            }
        }
        false
    }

    fn any(&mut self, b: &TriBlock, count: usize, r: &RayPre, tnear: f32, tfar: f32) -> bool {
        let (c, n) = Self::candidates(b, count, r, tnear, tfar);
        c[..n].iter().any(|cand| (self.accept)(cand))
    }

    fn gather(b: &mut TriBlock, tris: &[[Vec3; 3]], ids: &[u32]) {
        b.gather(tris, ids)
    }
}

/// AVX2; only to be used inside functions compiled with AVX2 enabled.
#[cfg(target_arch = "x86_64")]
pub(crate) struct Avx2;
#[cfg(target_arch = "x86_64")]
impl Kernel for Avx2 {
    #[inline(always)]
    fn closest(
        &mut self,
        b: &TriBlock,
        count: usize,
        r: &RayPre,
        tnear: f32,
        hit: &mut ObjHit,
    ) -> bool {
        // SAFETY: `Avx2` is only instantiated inside `target_feature(enable = "avx2")`
        // functions, which callers reach only on CPUs with AVX2.
        unsafe { closest_avx2(b, count, r, tnear, hit) }
    }
    #[inline(always)]
    fn any(&mut self, b: &TriBlock, count: usize, r: &RayPre, tnear: f32, tfar: f32) -> bool {
        // SAFETY: as above.
        unsafe { any_avx2(b, count, r, tnear, tfar) }
    }
    #[inline(always)]
    fn gather(b: &mut TriBlock, tris: &[[Vec3; 3]], ids: &[u32]) {
        // SAFETY: as above.
        unsafe { super::tri_block::gather_avx2(b, tris, ids) }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::super::edge_bound::{beyond_range, uncertain_avx2};
    use super::{TriBlock, LANES};
    use crate::accel::hit::ObjHit;
    use crate::geometry::intersect_exact;
    use crate::math::RayPre;

    /// `closest_scalar` with AVX2.
    ///
    /// # Safety
    /// The CPU must support AVX2, and the caller must be compiled with it enabled.
    #[inline(always)]
    pub(crate) unsafe fn closest_avx2(
        b: &TriBlock,
        count: usize,
        r: &RayPre,
        tnear: f32,
        hit: &mut ObjHit,
    ) -> bool {
        let l = woop8(b, count, r, tnear, hit.t);
        if l.mask == 0 {
            return false;
        }
        // Nearest lane; on equal distances the lowest lane, as the scalar loop keeps.
        let mut best = l.mask.trailing_zeros() as usize;
        let mut m = l.mask & (l.mask - 1);
        while m != 0 {
            let i = m.trailing_zeros() as usize;
            m &= m - 1;
            if l.t[i] < l.t[best] {
                best = i;
            }
        }
        *hit = ObjHit {
            t: l.t[best],
            u: l.u[best],
            v: l.v[best],
            prim: b.prim[best],
        };
        true
    }

    /// `any_scalar` with AVX2.
    ///
    /// # Safety
    /// As for `closest_avx2`.
    #[inline(always)]
    pub(crate) unsafe fn any_avx2(
        b: &TriBlock,
        count: usize,
        r: &RayPre,
        tnear: f32,
        tfar: f32,
    ) -> bool {
        woop8(b, count, r, tnear, tfar).mask != 0
    }

    pub(crate) struct Lanes {
        pub(crate) mask: u32,
        pub(crate) t: [f32; LANES],
        pub(crate) u: [f32; LANES],
        pub(crate) v: [f32; LANES],
    }

    /// The watertight test (`geometry::triangle`) on eight triangles at once, with the same
    /// operations in the same order per lane; lanes whose edge signs single precision cannot
    /// vouch for (`uncertain_avx2`) take the exact test, as the scalar test would.
    #[inline(always)]
    pub(crate) unsafe fn woop8(
        b: &TriBlock,
        count: usize,
        r: &RayPre,
        tnear: f32,
        tfar: f32,
    ) -> Lanes {
        let [kx, ky, kz] = [r.k[0] as usize, r.k[1] as usize, r.k[2] as usize];
        let o = r.org.to_array();
        // Lanes below `count` that are not degenerate.
        let lanes = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
        let live = _mm256_castsi256_ps(_mm256_and_si256(
            _mm256_cmpgt_epi32(
                _mm256_set1_epi32(count as i32),
                _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
            ),
            _mm256_cmpeq_epi32(
                _mm256_and_si256(_mm256_set1_epi32(b.degenerate as i32), lanes),
                _mm256_setzero_si256(),
            ),
        ));
        let (sx, sy, sz) = (
            _mm256_set1_ps(r.s.x),
            _mm256_set1_ps(r.s.y),
            _mm256_set1_ps(r.s.z),
        );
        // Closures would not inherit AVX2 from the caller and would leave the intrinsics as
        // calls; macros inline them. Sheared, translated vertex `vi`: (x, y) and unscaled z.
        macro_rules! vert {
            ($vi:expr) => {{
                let x = _mm256_sub_ps(_mm256_load_ps(b.v[$vi][kx].as_ptr()), _mm256_set1_ps(o[kx]));
                let y = _mm256_sub_ps(_mm256_load_ps(b.v[$vi][ky].as_ptr()), _mm256_set1_ps(o[ky]));
                let z = _mm256_sub_ps(_mm256_load_ps(b.v[$vi][kz].as_ptr()), _mm256_set1_ps(o[kz]));
                (
                    _mm256_sub_ps(x, _mm256_mul_ps(sx, z)),
                    _mm256_sub_ps(y, _mm256_mul_ps(sy, z)),
                    z,
                )
            }};
        }
        let (ax, ay, az) = vert!(0);
        let (bx, by, bz) = vert!(1);
        let (cx, cy, cz) = vert!(2);
        let u = _mm256_sub_ps(_mm256_mul_ps(cx, by), _mm256_mul_ps(cy, bx));
        let v = _mm256_sub_ps(_mm256_mul_ps(ax, cy), _mm256_mul_ps(ay, cx));
        let w = _mm256_sub_ps(_mm256_mul_ps(bx, ay), _mm256_mul_ps(by, ax));
        let zero = _mm256_setzero_ps();
        macro_rules! cmp3 {
            ($op:ident) => {
                _mm256_or_ps(
                    _mm256_or_ps(_mm256_cmp_ps::<$op>(u, zero), _mm256_cmp_ps::<$op>(v, zero)),
                    _mm256_cmp_ps::<$op>(w, zero),
                )
            };
        }
        // `geometry::ShearBound`: 4 max(|Sx|, |Sy|) and 2^-20 of it.
        let sigma = {
            let sign = _mm256_set1_ps(-0.0);
            _mm256_max_ps(_mm256_andnot_ps(sign, sx), _mm256_andnot_ps(sign, sy))
        };
        let near_edge = uncertain_avx2!(
            [ax, ay, bx, by, cx, cy],
            [az, bz, cz],
            [u, v, w],
            _mm256_mul_ps(sigma, _mm256_set1_ps(4.0)),
            _mm256_mul_ps(sigma, _mm256_set1_ps(crate::geometry::EDGE_SECOND_ORDER))
        );
        let uncertain = _mm256_movemask_ps(_mm256_and_ps(near_edge, live)) as u32;
        let neg = cmp3!(_CMP_LT_OQ);
        let pos = cmp3!(_CMP_GT_OQ);
        let mut l = Lanes {
            mask: 0,
            t: [0.0; LANES],
            u: [0.0; LANES],
            v: [0.0; LANES],
        };
        // Usually no triangle of the block holds the ray: skip the division and distances.
        let inside = _mm256_movemask_ps(_mm256_andnot_ps(_mm256_and_ps(neg, pos), live)) as u32;
        if inside & !uncertain == 0 {
            if uncertain != 0 {
                exact_lanes(&mut l, uncertain, b, r, tnear, tfar);
            }
            return l;
        }
        let det = _mm256_add_ps(_mm256_add_ps(u, v), w);
        let sign = _mm256_set1_ps(-0.0);
        let inf = _mm256_set1_ps(f32::INFINITY);
        let det_ok = _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_NEQ_OQ>(det, zero),
            _mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_andnot_ps(sign, det), inf),
        );
        let num = _mm256_add_ps(
            _mm256_add_ps(_mm256_mul_ps(u, az), _mm256_mul_ps(v, bz)),
            _mm256_mul_ps(w, cz),
        );
        let inv = _mm256_div_ps(_mm256_set1_ps(1.0), det);
        // The shear's scale last: `u az sz` can overflow where `t` does not (tiny directions).
        let t = _mm256_mul_ps(_mm256_mul_ps(num, inv), sz);
        let in_range = _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_GT_OQ>(t, _mm256_set1_ps(tnear)),
            _mm256_cmp_ps::<_CMP_LT_OQ>(t, _mm256_set1_ps(tfar)),
        );
        let ok = _mm256_and_ps(
            _mm256_and_ps(_mm256_andnot_ps(_mm256_and_ps(neg, pos), det_ok), in_range),
            live,
        );
        l.mask = _mm256_movemask_ps(ok) as u32 & !uncertain;
        let too_big = beyond_range(inside & !uncertain & !l.mask, det_ok, num);
        _mm256_storeu_ps(l.t.as_mut_ptr(), t);
        _mm256_storeu_ps(l.u.as_mut_ptr(), _mm256_mul_ps(v, inv));
        _mm256_storeu_ps(l.v.as_mut_ptr(), _mm256_mul_ps(w, inv));
        if uncertain | too_big != 0 {
            exact_lanes(&mut l, uncertain | too_big, b, r, tnear, tfar);
        }
        l
    }

    /// The exact test (`geometry::intersect_exact`) for the triangles `lanes` of the block.
    #[cold]
    #[inline(never)]
    fn exact_lanes(l: &mut Lanes, lanes: u32, b: &TriBlock, r: &RayPre, tnear: f32, tfar: f32) {
        for lane in (0..LANES).filter(|i| lanes & (1 << i) != 0) {
            let [v0, v1, v2] = b.triangle(lane);
            if let Some(h) = intersect_exact(r, v0, v1, v2, tnear, tfar) {
                l.mask |= 1 << lane;
                (l.t[lane], l.u[lane], l.v[lane]) = (h.t, h.u, h.v);
            }
        }
    }
}
