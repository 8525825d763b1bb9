//! Preparation of a packet for the traversal: which rays take part (one axis permutation at a
//! time), whether they share an origin, and the interval bounds of their origins, reciprocal
//! directions and intervals over runs of groups of eight, for the frustum tests.

use std::arch::x86_64::*;

use crate::accel::kernels::simd::{bits, hmax, hmin, lane8, ld, L8};
use crate::accel::packet::{PacketQuery, PACKET_MAX};
use crate::accel::widen::widen_t;
use crate::math::PERM;

pub(super) const GROUPS: usize = PACKET_MAX / 8;
/// Fewer rays than this sharing an axis permutation go ray by ray: a traversal's
/// bookkeeping per packet would cost them more than it saves.
pub(super) const MIN_PACKET: usize = 8;
/// Packets whose directions spread wider than this (see [`prepare`]) go ray by ray.
pub(super) const MAX_SPREAD: f32 = 0.5;

/// What the traversal needs of the packet beyond its arrays (`PacketQuery`, whose lanes
/// it reads in groups of eight: group `g` is rays `8 g..8 g + 8`).
pub(super) struct Rays {
    /// Lanes the call may touch (`first..len`), as a bit mask per group.
    pub(super) lanes: [u8; GROUPS],
    /// Bit k: some ray is axis-parallel on k (`RayPre::parallel`).
    pub(super) parallel: u8,
    /// Per group and axis, the lanes parallel on that axis.
    pub(super) par: [[u8; 3]; GROUPS],
    /// Every ray has the same origin (bit for bit): leaves translate their vertices once
    /// for the whole packet (`Translated`).
    pub(super) common: bool,
    pub(super) k: [usize; 3],
    /// The common origin in the permuted axes (when `common`).
    pub(super) corg: [f32; 3],
    /// Interval bounds of runs of groups, a sparse table: `ia[l][g]` bounds groups
    /// `g..g + 2^l`, so any range of groups is the union of two entries.
    pub(super) ia: [[Ia; GROUPS]; LEVELS],
    /// The same bounds per group, transposed: block `b` holds groups `8 b..8 b + 8` in
    /// lanes, so one test tells which of eight groups may hit a box (`groups_may_hit`).
    pub(super) gia: [GroupIa; GROUPS / 8],
    /// The groups in play: `g0..groups`.
    pub(super) g0: usize,
    pub(super) groups: usize,
}

pub(super) const LEVELS: usize = GROUPS.trailing_zeros() as usize + 1;

/// Interval bounds of eight groups, one per lane: `min[q]`, `max[q]` with `q` as in `Ia`.
/// Groups without rays hold the empty interval, and `valid` clears them.
#[derive(Clone, Copy)]
pub(super) struct GroupIa {
    pub(super) min: [L8; 7],
    pub(super) max: [L8; 7],
    pub(super) valid: u8,
}

/// Interval bounds over some rays: lanes 0-2 origin, 3-5 reciprocal direction, 6 tnear
/// (`min`) and tfar (`max`).
#[derive(Clone, Copy)]
pub(super) struct Ia {
    pub(super) min: L8,
    pub(super) max: L8,
}

impl Ia {
    #[inline(always)]
    unsafe fn union(a: &Ia, b: &Ia) -> Ia {
        let mut u = *a;
        _mm256_store_ps(u.min.0.as_mut_ptr(), _mm256_min_ps(ld(&a.min), ld(&b.min)));
        _mm256_store_ps(u.max.0.as_mut_ptr(), _mm256_max_ps(ld(&a.max), ld(&b.max)));
        u
    }
}

/// Bounds of the rays in groups `g0..=g1`.
#[inline(always)]
pub(super) unsafe fn range_ia(r: &Rays, g0: usize, g1: usize) -> Ia {
    let l = (usize::BITS - 1 - (g1 - g0 + 1).leading_zeros()) as usize;
    Ia::union(&r.ia[l][g0], &r.ia[l][g1 + 1 - (1 << l)])
}

/// Fills `r` from the active rays of `first..q.len` whose axis permutation is `perm` (an
/// index in `PERM`; `None`: any, for a top level, which tests no triangle); the others are
/// masked out. Groups of eight are `q`'s own lanes (`8 g..8 g + 8`), so the
/// traversal reads and writes `q` in place, and inactive rays stay in their lanes,
/// masked (`lanes`). No compaction and no sort: callers' packets are tiles or rays
/// already sorted (`RTA_TRACE_COHERENT`), and on 16x16 tiles a Morton sort saved 1.5%
/// of the traversal's instructions at seven times that cost.
#[inline(always)]
pub(super) unsafe fn prepare(
    q: &PacketQuery,
    first: usize,
    r: &mut Rays,
    perm: Option<u8>,
) -> Prepared {
    let (g0, groups) = (first / 8, q.len.div_ceil(8));
    r.g0 = g0;
    r.groups = groups;
    r.parallel = 0;
    for g in g0..groups {
        r.par[g] = [0; 3];
    }
    // Eight lanes at a time: active, in `first..len`, and of permutation `perm`.
    let (mut n, mut others) = (0, 0);
    let mut i0 = None;
    let want = _mm_set1_epi8(perm.unwrap_or(0) as i8);
    for g in g0..groups {
        let t = lane8(&q.t, g);
        let tn = lane8(&q.tnear, g);
        let mut act = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(t, tn)) as u32;
        if g == g0 {
            act &= !0u32 << (first % 8);
        }
        if g + 1 == groups {
            act &= !(!0u32 << (q.len - 8 * g));
        }
        let bytes = |x: &[u8; PACKET_MAX]| _mm_loadl_epi64(x.as_ptr().add(8 * g) as *const __m128i);
        let same = match perm {
            Some(_) => _mm_movemask_epi8(_mm_cmpeq_epi8(bytes(&q.perm), want)) as u32 & 0xFF,
            None => 0xFF,
        };
        let lanes = act & same;
        others += (act & !same).count_ones() as usize;
        n += lanes.count_ones() as usize;
        r.lanes[g] = lanes as u8;
        if lanes != 0 {
            i0.get_or_insert(8 * g + lanes.trailing_zeros() as usize);
            let p = bytes(&q.parallel);
            for a in 0..3 {
                let bit = _mm_set1_epi8(1 << a);
                let m =
                    _mm_movemask_epi8(_mm_cmpeq_epi8(_mm_and_si128(p, bit), bit)) as u32 & lanes;
                r.par[g][a] = m as u8;
                r.parallel |= ((m != 0) as u8) << a;
            }
        }
    }
    let (inf, ninf) = (
        _mm256_set1_ps(f32::INFINITY),
        _mm256_set1_ps(f32::NEG_INFINITY),
    );
    // The largest range of the direction slopes `dir[kx] / dir[kz]`, `dir[ky] / dir[kz]`
    // (each in [-1, 1]): 2 for rays over a hemisphere, about 0.01 for a 16x16 tile of a
    // 1024-pixel-wide 40-degree camera.
    let (mut smin, mut smax) = ([inf; 2], [ninf; 2]);
    for g in g0..groups {
        let live = bits(r.lanes[g] as u32);
        for a in 0..2 {
            let sh = lane8(&q.shear[a], g);
            smin[a] = _mm256_min_ps(smin[a], _mm256_blendv_ps(inf, sh, live));
            smax[a] = _mm256_max_ps(smax[a], _mm256_blendv_ps(ninf, sh, live));
        }
    }
    let spread = (0..2)
        .map(|a| hmax(smax[a]) - hmin(smin[a]))
        .fold(0.0, f32::max);
    // Incoherent rays (directions spread wide) and a minority permutation (under a
    // quarter of the rays: a tile's corner across an axis boundary, or incoherent rays
    // spread over all six) would be traced with sparse lanes, at more cost per ray than
    // the single-ray traversal.
    let Some(i0) = i0.filter(|_| n >= MIN_PACKET && 3 * n >= others && spread <= MAX_SPREAD) else {
        return Prepared {
            others,
            packet: false,
        };
    };
    let k = PERM[perm.unwrap_or(q.perm[i0]) as usize].map(|a| a as usize);
    r.k = k;
    let o0 = [0, 1, 2].map(|a| q.org[a][i0]);
    let o0v = o0.map(|x| _mm256_set1_epi32(x.to_bits() as i32));
    let mut common = true;
    for g in g0..groups {
        let live = bits(r.lanes[g] as u32);
        let mut b = Ia {
            min: L8([f32::INFINITY; 8]),
            max: L8([f32::NEG_INFINITY; 8]),
        };
        for (a, o0a) in o0v.iter().enumerate() {
            let (o, inv) = (lane8(&q.org[a], g), lane8(&q.inv_dir[a], g));
            let same = _mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_castps_si256(o), *o0a));
            common &= _mm256_movemask_ps(_mm256_andnot_ps(same, live)) == 0;
            b.min.0[a] = hmin(_mm256_blendv_ps(inf, o, live));
            b.max.0[a] = hmax(_mm256_blendv_ps(ninf, o, live));
            b.min.0[3 + a] = hmin(_mm256_blendv_ps(inf, inv, live));
            b.max.0[3 + a] = hmax(_mm256_blendv_ps(ninf, inv, live));
        }
        let (tn, t) = (lane8(&q.tnear, g), lane8(&q.t, g));
        b.min.0[6] = hmin(_mm256_blendv_ps(inf, tn, live)).max(-f32::MAX);
        b.max.0[6] = widen_t(hmax(_mm256_blendv_ps(ninf, t, live))).min(f32::MAX);
        r.ia[0][g] = b;
    }
    for blk in g0 / 8..groups.div_ceil(8) {
        let gi = &mut r.gia[blk];
        gi.valid = 0;
        for q in 0..7 {
            gi.min[q] = L8([f32::INFINITY; 8]);
            gi.max[q] = L8([f32::NEG_INFINITY; 8]);
        }
        for g in (8 * blk).max(g0)..(8 * blk + 8).min(groups) {
            if r.lanes[g] == 0 {
                continue;
            }
            gi.valid |= 1 << (g % 8);
            for q in 0..7 {
                gi.min[q].0[g % 8] = r.ia[0][g].min.0[q];
                gi.max[q].0[g % 8] = r.ia[0][g].max.0[q];
            }
        }
    }
    r.common = common;
    r.corg = k.map(|ka| o0[ka]);
    // Interval bounds of runs of 2, 4, .. groups.
    for l in 1..LEVELS {
        let h = 1 << (l - 1);
        for g in g0..(groups + 1).saturating_sub(2 * h) {
            r.ia[l][g] = Ia::union(&r.ia[l - 1][g], &r.ia[l - 1][g + h]);
        }
    }
    Prepared {
        others,
        packet: true,
    }
}

/// What [`prepare`] found.
pub(super) struct Prepared {
    /// Active rays with another permutation.
    pub(super) others: usize,
    /// They are worth a packet traversal (else they go ray by ray, and `Rays` holds only
    /// their lanes).
    pub(super) packet: bool,
}

/// Active lanes of group `g`: allowed, and `t > tnear`.
#[inline(always)]
pub(super) unsafe fn active(q: &PacketQuery, r: &Rays, g: usize) -> u32 {
    let t = _mm256_loadu_ps(q.t.as_ptr().add(8 * g));
    let tn = _mm256_loadu_ps(q.tnear.as_ptr().add(8 * g));
    _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(t, tn)) as u32 & r.lanes[g] as u32
}
