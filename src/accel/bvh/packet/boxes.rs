//! The packet traversal's box tests: one box against eight rays (the single-ray slab test per
//! lane), the interval-arithmetic frustum test (Algorithm 2's frustum exit) of a node's eight
//! children, or of one box against eight groups' bounds, and the searches for the first and
//! last ray of a range that enter a box.

use std::arch::x86_64::*;

use super::rays::Ia;
use super::rays::{active, Rays};
use crate::accel::kernels::simd::{bits, lane8, ld};
use crate::accel::packet::PacketQuery;
use crate::accel::widen::{WIDEN, WIDEN_T};

/// Slab test of one box against the eight rays of group `g` (the single-ray test's
/// operations per lane): the mask of rays whose interval overlaps the box, and their
/// entry distances. `PAR`: some ray of the packet is axis-parallel.
#[inline(always)]
pub(super) unsafe fn box8<const PAR: bool>(
    q: &PacketQuery,
    r: &Rays,
    g: usize,
    bmin: [f32; 3],
    bmax: [f32; 3],
) -> (u32, __m256) {
    // The far limit widened as `widen_t` does (see `traverse_wide::WIDEN_T`).
    let t = _mm256_loadu_ps(q.t.as_ptr().add(8 * g));
    let t = _mm256_min_ps(
        _mm256_max_ps(
            _mm256_mul_ps(t, _mm256_set1_ps(WIDEN_T)),
            _mm256_mul_ps(t, _mm256_set1_ps(2.0 - WIDEN_T)),
        ),
        _mm256_set1_ps(f32::MAX),
    );
    let tn = _mm256_max_ps(
        _mm256_loadu_ps(q.tnear.as_ptr().add(8 * g)),
        _mm256_set1_ps(-f32::MAX),
    );
    let mut lo = tn;
    let mut exit = _mm256_set1_ps(f32::INFINITY);
    let mut outside = _mm256_setzero_ps();
    for a in 0..3 {
        let o = lane8(&q.org[a], g);
        let i = lane8(&q.inv_dir[a], g);
        let (mn, mx) = (_mm256_set1_ps(bmin[a]), _mm256_set1_ps(bmax[a]));
        let x0 = _mm256_mul_ps(_mm256_sub_ps(mn, o), i);
        let x1 = _mm256_mul_ps(_mm256_sub_ps(mx, o), i);
        let (near, far) = (_mm256_min_ps(x0, x1), _mm256_max_ps(x0, x1));
        if PAR && r.par[g][a] != 0 {
            // Parallel lanes decide this axis by containment, as `RayPre::parallel` says.
            let p = bits(r.par[g][a] as u32);
            outside = _mm256_or_ps(
                outside,
                _mm256_and_ps(
                    p,
                    _mm256_or_ps(
                        _mm256_cmp_ps::<_CMP_LT_OQ>(o, mn),
                        _mm256_cmp_ps::<_CMP_GT_OQ>(o, mx),
                    ),
                ),
            );
            lo = _mm256_max_ps(lo, _mm256_blendv_ps(near, lo, p));
            exit = _mm256_min_ps(exit, _mm256_blendv_ps(far, exit, p));
        } else {
            lo = _mm256_max_ps(lo, near);
            exit = _mm256_min_ps(exit, far);
        }
    }
    let hi = _mm256_min_ps(
        t,
        _mm256_max_ps(
            _mm256_mul_ps(exit, _mm256_set1_ps(WIDEN)),
            _mm256_mul_ps(exit, _mm256_set1_ps(2.0 - WIDEN)),
        ),
    );
    let hit = _mm256_andnot_ps(outside, _mm256_cmp_ps::<_CMP_LE_OQ>(lo, hi));
    (_mm256_movemask_ps(hit) as u32, lo)
}

/// The interval test shared by `frustum_misses` and `groups_may_hit`, eight lanes at a
/// time: lane `j` holds interval bounds of some rays (`tmin`, `tmax`, and per axis `a`,
/// `axis(a)` gives `[min, max]` of origin and reciprocal direction and the box's);
/// the result has bit `j` set when no such ray can hit the box. Every bound is a
/// correctly rounded product of interval ends, so by monotonicity of rounding it bounds
/// what the per-ray test computes: the test is conservative bit for bit. Axes with a
/// parallel ray are left out (they are decided by containment).
#[inline(always)]
pub(super) unsafe fn interval_misses(
    r: &Rays,
    tmin: __m256,
    tmax: __m256,
    axis: impl Fn(usize) -> [[__m256; 2]; 3],
) -> u32 {
    let mut lo = tmin;
    let mut exit = _mm256_set1_ps(f32::INFINITY);
    for a in 0..3 {
        if r.parallel & (1 << a) != 0 {
            continue;
        }
        // Loaded per axis: all three at once would not fit in the registers.
        let [o, inv, b] = axis(a);
        let mut lb = _mm256_set1_ps(f32::INFINITY);
        let mut ub = _mm256_set1_ps(f32::NEG_INFINITY);
        for bb in b {
            for d in [_mm256_sub_ps(bb, o[1]), _mm256_sub_ps(bb, o[0])] {
                for i in inv {
                    let p = _mm256_mul_ps(d, i);
                    lb = _mm256_min_ps(lb, p);
                    ub = _mm256_max_ps(ub, p);
                }
            }
        }
        // Per ray, entry = min(x0, x1) >= lb and exit = max(x0, x1) <= ub.
        lo = _mm256_max_ps(lo, lb);
        exit = _mm256_min_ps(exit, ub);
    }
    let hi = _mm256_min_ps(
        tmax,
        _mm256_max_ps(
            _mm256_mul_ps(exit, _mm256_set1_ps(WIDEN)),
            _mm256_mul_ps(exit, _mm256_set1_ps(2.0 - WIDEN)),
        ),
    );
    // Ordered: a NaN (none can arise for non-empty boxes and groups) would never cull.
    _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(lo, hi)) as u32
}

/// The frustum test of Algorithm 2 by interval arithmetic, for all eight children of a
/// node at once: the mask of children no ray of the packet can hit.
#[inline(always)]
pub(super) unsafe fn frustum_misses(
    r: &Rays,
    ia: &Ia,
    n: &crate::accel::bvh::wide::WideNode,
) -> u32 {
    let s = |x: f32| _mm256_set1_ps(x);
    interval_misses(r, s(ia.min.0[6]), s(ia.max.0[6]), |a| {
        [
            [s(ia.min.0[a]), s(ia.max.0[a])],
            [s(ia.min.0[3 + a]), s(ia.max.0[3 + a])],
            [
                _mm256_load_ps(n.min[a].as_ptr()),
                _mm256_load_ps(n.max[a].as_ptr()),
            ],
        ]
    })
}

/// The groups of block `blk` (bit `g % 8` for group `g`) whose interval bounds may reach
/// the box: `frustum_misses` with the roles turned, eight groups against one box.
#[inline(always)]
pub(super) unsafe fn groups_may_hit(r: &Rays, blk: usize, bmin: [f32; 3], bmax: [f32; 3]) -> u32 {
    let gi = &r.gia[blk];
    let pair = |q: usize| [ld(&gi.min[q]), ld(&gi.max[q])];
    let missed = interval_misses(r, ld(&gi.min[6]), ld(&gi.max[6]), |a| {
        [
            pair(a),
            pair(3 + a),
            [_mm256_set1_ps(bmin[a]), _mm256_set1_ps(bmax[a])],
        ]
    });
    !missed & gi.valid as u32
}

/// Groups `g0..=g1` (bit `g`) whose interval bounds may reach the box.
#[inline(always)]
pub(super) unsafe fn candidates(
    r: &Rays,
    g0: usize,
    g1: usize,
    bmin: [f32; 3],
    bmax: [f32; 3],
) -> u32 {
    let mut c = 0u32;
    for blk in g0 / 8..=g1 / 8 {
        c |= groups_may_hit(r, blk, bmin, bmax) << (8 * blk);
    }
    let span = !0u32 << g0;
    span & (!0u32 >> (31 - g1)) & c
}

/// The first ray of `from..=to` that hits the box, with its entry distance. Only groups
/// whose bounds may reach the box are tested: a third of the children that come here are
/// hit by no ray (bunny, 16x16 tiles), and then every group of the range would be.
#[inline(always)]
pub(super) unsafe fn find_first<const PAR: bool>(
    q: &PacketQuery,
    r: &Rays,
    from: usize,
    to: usize,
    bmin: [f32; 3],
    bmax: [f32; 3],
) -> Option<(usize, f32)> {
    let mut c = candidates(r, from / 8, to / 8, bmin, bmax);
    while c != 0 {
        let g = c.trailing_zeros() as usize;
        c &= c - 1;
        let mut act = active(q, r, g);
        if g == from / 8 {
            act &= !0u32 << (from % 8);
        }
        if g == to / 8 {
            act &= !(!1u32 << (to % 8));
        }
        if act != 0 {
            let (m, lo) = box8::<PAR>(q, r, g, bmin, bmax);
            let m = m & act;
            if m != 0 {
                let l = m.trailing_zeros() as usize;
                let mut t = [0f32; 8];
                _mm256_storeu_ps(t.as_mut_ptr(), lo);
                return Some((8 * g + l, t[l]));
            }
        }
    }
    None
}

/// The last ray of `from..=to` that hits the box, knowing that ray `from` does (DynBVH's
/// last active ray, here for every node: it bounds the rays below it).
#[inline(always)]
pub(super) unsafe fn find_last<const PAR: bool>(
    q: &PacketQuery,
    r: &Rays,
    from: usize,
    to: usize,
    bmin: [f32; 3],
    bmax: [f32; 3],
) -> usize {
    let mut g = to / 8;
    let mut end = !(!1u32 << (to % 8));
    while g > from / 8 {
        let act = active(q, r, g) & end;
        if act != 0 {
            let m = box8::<PAR>(q, r, g, bmin, bmax).0 & act;
            if m != 0 {
                return 8 * g + 31 - m.leading_zeros() as usize;
            }
        }
        end = !0;
        g -= 1;
    }
    let act = active(q, r, g) & end & (!0u32 << (from % 8));
    let m = box8::<PAR>(q, r, g, bmin, bmax).0 & act;
    if m != 0 {
        8 * g + 31 - m.leading_zeros() as usize
    } else {
        from
    }
}
