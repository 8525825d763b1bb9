//! Packet traversal of the 8-wide BVH, SIMD over rays: the DynBVH algorithm (Wald, Boulos,
//! Shirley 2007; reference section 6.2.2, Algorithm 2) applied to each child box of a wide node.
//!
//! A child is entered by the whole packet as soon as one ray hits it, and below it only rays
//! from that one on are considered (first-active tracking). Each child is decided by at most
//! three steps, counted for the reference's Table 2 ([`PacketStats`]):
//! 1. early hit: the parent's first active ray hits the child (one 8-wide test decides all
//!    eight children at once);
//! 2. frustum exit: interval arithmetic over the packet's origins and reciprocal directions
//!    shows that no ray can hit it (also eight children at once);
//! 3. last resort: rays are tested eight at a time until one hits.
//!
//! At a leaf, every group of eight rays from the first active one on is tested against the
//! leaf's box and only groups with a ray inside intersect the triangles (the variant the
//! reference credits to Wald et al. 2007b, which beats the last-active-ray range on coherent
//! tiles). The triangle test is the watertight one of `geometry::triangle`, with the same
//! operations in the same order per ray as the single-ray kernels, so packets and single rays
//! give bit-identical hits. It needs one axis permutation for all rays, so each permutation in
//! the packet is traced as a packet of its own. Rays of a permutation held by fewer than 8
//! rays or a quarter of the packet, and incoherent packets, go ray by ray (see `x86::prepare`).

use std::sync::atomic::{AtomicU64, Ordering};

/// Counts of child-box decisions in packet traversal, summed over all packets since the last
/// [`take_packet_stats`]: the reference's Table 2 categories.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PacketStats {
    /// Decided by the first active ray hitting the box.
    pub early_hit: u64,
    /// Decided by the interval-arithmetic frustum missing the box.
    pub frustum_exit: u64,
    /// Decided by testing the remaining rays (whether or not one hit).
    pub last_resort: u64,
    /// Traversals of packets (a packet holding rays of two axis permutations counts twice),
    /// and packets of which some rays went ray by ray instead (an axis permutation held by
    /// too few of them, or no AVX2).
    pub packets: u64,
    pub fallback_packets: u64,
    /// Of `packets`, those whose rays share one origin (the cheaper leaf test).
    pub common_origin: u64,
}

static STATS: [AtomicU64; 6] = [const { AtomicU64::new(0) }; 6];

impl PacketStats {
    fn flush(&self) {
        let v = [
            self.early_hit,
            self.frustum_exit,
            self.last_resort,
            self.packets,
            self.fallback_packets,
            self.common_origin,
        ];
        for (s, x) in STATS.iter().zip(v) {
            if x != 0 {
                s.fetch_add(x, Ordering::Relaxed);
            }
        }
    }
}

/// The counts since the previous call (process-wide), resetting them.
pub fn take_packet_stats() -> PacketStats {
    let t = |i: usize| STATS[i].swap(0, Ordering::Relaxed);
    PacketStats {
        early_hit: t(0),
        frustum_exit: t(1),
        last_resort: t(2),
        packets: t(3),
        fallback_packets: t(4),
        common_origin: t(5),
    }
}

/// Records a packet that was traced ray by ray.
pub(super) fn count_fallback() {
    PacketStats {
        fallback_packets: 1,
        ..Default::default()
    }
    .flush();
}

#[cfg(target_arch = "x86_64")]
pub(super) use x86::{any as any_avx2, closest as closest_avx2};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::PacketStats;
    use crate::accel::bvh::traverse_wide::{
        self, box_ray_of, uncertain_avx2, widen_t, Avx2, BoxTest, WIDEN, WIDEN_T,
    };
    use crate::accel::bvh::wide::{is_leaf, leaf_range, TriBlock, WideBvh, EMPTY, WIDTH};
    use crate::accel::{ObjHit, PacketQuery, PACKET_MAX};
    use crate::geometry::intersect_exact;
    use crate::math::Vec3;
    use crate::math::PERM;

    const GROUPS: usize = PACKET_MAX / 8;
    /// Fewer rays than this sharing an axis permutation go ray by ray: a traversal's
    /// bookkeeping per packet would cost them more than it saves.
    const MIN_PACKET: usize = 8;
    /// Packets whose directions spread wider than this (see [`prepare`]) go ray by ray.
    const MAX_SPREAD: f32 = 0.5;
    /// As the single-ray traversal: seven entries per wide level, at most 100 levels.
    const STACK: usize = 7 * 100 + 1;

    #[derive(Clone, Copy)]
    #[repr(C, align(32))]
    struct L8([f32; 8]);

    /// What the traversal needs of the packet beyond its arrays (`PacketQuery`, whose lanes
    /// it reads in groups of eight: group `g` is rays `8 g..8 g + 8`).
    struct Rays {
        /// Lanes the call may touch (`first..len`), as a bit mask per group.
        lanes: [u8; GROUPS],
        /// Bit k: some ray is axis-parallel on k (`RayPre::parallel`).
        parallel: u8,
        /// Per group and axis, the lanes parallel on that axis.
        par: [[u8; 3]; GROUPS],
        /// Every ray has the same origin (bit for bit): leaves translate their vertices once
        /// for the whole packet (`Translated`).
        common: bool,
        k: [usize; 3],
        /// The common origin in the permuted axes (when `common`).
        corg: [f32; 3],
        /// Interval bounds of runs of groups, a sparse table: `ia[l][g]` bounds groups
        /// `g..g + 2^l`, so any range of groups is the union of two entries.
        ia: [[Ia; GROUPS]; LEVELS],
        /// The same bounds per group, transposed: block `b` holds groups `8 b..8 b + 8` in
        /// lanes, so one test tells which of eight groups may hit a box (`groups_may_hit`).
        gia: [GroupIa; GROUPS / 8],
        /// The groups in play: `g0..groups`.
        g0: usize,
        groups: usize,
    }

    const LEVELS: usize = GROUPS.trailing_zeros() as usize + 1;

    /// Interval bounds of eight groups, one per lane: `min[q]`, `max[q]` with `q` as in `Ia`.
    /// Groups without rays hold the empty interval, and `valid` clears them.
    #[derive(Clone, Copy)]
    struct GroupIa {
        min: [L8; 7],
        max: [L8; 7],
        valid: u8,
    }

    /// Interval bounds over some rays: lanes 0-2 origin, 3-5 reciprocal direction, 6 tnear
    /// (`min`) and tfar (`max`).
    #[derive(Clone, Copy)]
    struct Ia {
        min: L8,
        max: L8,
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
    unsafe fn range_ia(r: &Rays, g0: usize, g1: usize) -> Ia {
        let l = (usize::BITS - 1 - (g1 - g0 + 1).leading_zeros()) as usize;
        Ia::union(&r.ia[l][g0], &r.ia[l][g1 + 1 - (1 << l)])
    }

    #[derive(Clone, Copy)]
    struct Entry {
        node: u32,
        /// The first and last ray that may hit the node (rays outside missed an ancestor).
        first: u16,
        last: u16,
        /// The wide node holding this child's box, and its lane (`EMPTY` for a root leaf).
        parent: u32,
        lane: u32,
    }

    thread_local! {
        /// The traversal's state beyond the packet (masks and interval tables, about 15 KB),
        /// one per thread: a packet costs no allocation and no clearing.
        static SCRATCH: std::cell::RefCell<Option<Box<Rays>>> =
            const { std::cell::RefCell::new(None) };
    }

    /// Fills `r` from the active rays of `first..q.len` whose axis permutation is `perm` (an
    /// index in `PERM`); the others are masked out. Groups of eight are `q`'s own lanes (`8 g..8 g + 8`), so the
    /// traversal reads and writes `q` in place, and inactive rays stay in their lanes,
    /// masked (`lanes`). No compaction and no sort: callers' packets are tiles or rays
    /// already sorted (`RTA_TRACE_COHERENT`), and on 16x16 tiles a Morton sort saved 1.5%
    /// of the traversal's instructions at seven times that cost.
    #[inline(always)]
    unsafe fn prepare(q: &PacketQuery, first: usize, r: &mut Rays, perm: u8) -> Prepared {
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
        let want = _mm_set1_epi8(perm as i8);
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
            let bytes =
                |x: &[u8; PACKET_MAX]| _mm_loadl_epi64(x.as_ptr().add(8 * g) as *const __m128i);
            let same = _mm_movemask_epi8(_mm_cmpeq_epi8(bytes(&q.perm), want)) as u32 & 0xFF;
            let lanes = act & same;
            others += (act & !same).count_ones() as usize;
            n += lanes.count_ones() as usize;
            r.lanes[g] = lanes as u8;
            if lanes != 0 {
                i0.get_or_insert(8 * g + lanes.trailing_zeros() as usize);
                let p = bytes(&q.parallel);
                for a in 0..3 {
                    let bit = _mm_set1_epi8(1 << a);
                    let m = _mm_movemask_epi8(_mm_cmpeq_epi8(_mm_and_si128(p, bit), bit)) as u32
                        & lanes;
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
        let Some(i0) = i0.filter(|_| n >= MIN_PACKET && 3 * n >= others && spread <= MAX_SPREAD)
        else {
            return Prepared {
                others,
                packet: false,
            };
        };
        let k = PERM[perm as usize].map(|a| a as usize);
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
    struct Prepared {
        /// Active rays with another permutation.
        others: usize,
        /// They are worth a packet traversal (else they go ray by ray, and `Rays` holds only
        /// their lanes).
        packet: bool,
    }

    /// Group `g` of one of the packet's arrays (aligned: `PacketQuery` is).
    #[inline(always)]
    unsafe fn lane8(x: &[f32; PACKET_MAX], g: usize) -> __m256 {
        _mm256_load_ps(x.as_ptr().add(8 * g))
    }

    /// Smallest and largest lane (no NaN among them).
    #[inline(always)]
    unsafe fn hmin(v: __m256) -> f32 {
        let m = _mm_min_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
        let m = _mm_min_ps(m, _mm_movehl_ps(m, m));
        _mm_cvtss_f32(_mm_min_ss(m, _mm_shuffle_ps::<1>(m, m)))
    }

    #[inline(always)]
    unsafe fn hmax(v: __m256) -> f32 {
        let m = _mm_max_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
        let m = _mm_max_ps(m, _mm_movehl_ps(m, m));
        _mm_cvtss_f32(_mm_max_ss(m, _mm_shuffle_ps::<1>(m, m)))
    }

    #[inline(always)]
    unsafe fn ld(x: &L8) -> __m256 {
        _mm256_load_ps(x.0.as_ptr())
    }

    /// Mask (8 bits) to vector mask.
    #[inline(always)]
    unsafe fn bits(m: u32) -> __m256 {
        let lanes = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
        _mm256_castsi256_ps(_mm256_cmpeq_epi32(
            _mm256_and_si256(_mm256_set1_epi32(m as i32), lanes),
            lanes,
        ))
    }

    /// Active lanes of group `g`: allowed, and `t > tnear`.
    #[inline(always)]
    unsafe fn active(q: &PacketQuery, r: &Rays, g: usize) -> u32 {
        let t = _mm256_loadu_ps(q.t.as_ptr().add(8 * g));
        let tn = _mm256_loadu_ps(q.tnear.as_ptr().add(8 * g));
        _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(t, tn)) as u32 & r.lanes[g] as u32
    }

    /// Slab test of one box against the eight rays of group `g` (the single-ray test's
    /// operations per lane): the mask of rays whose interval overlaps the box, and their
    /// entry distances. `PAR`: some ray of the packet is axis-parallel.
    #[inline(always)]
    unsafe fn box8<const PAR: bool>(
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
    unsafe fn interval_misses(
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
    unsafe fn frustum_misses(r: &Rays, ia: &Ia, n: &crate::accel::bvh::wide::WideNode) -> u32 {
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
    unsafe fn groups_may_hit(r: &Rays, blk: usize, bmin: [f32; 3], bmax: [f32; 3]) -> u32 {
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

    /// A block's vertices minus the packet's common origin, in the permuted axes:
    /// `[vertex][axis]`, eight triangles per entry.
    type Translated = [[L8; 3]; 3];

    /// Translates a block once for a packet with a common origin: the same subtraction each
    /// lane of `leaf8` would do, so the results are bit for bit the same.
    #[inline(always)]
    unsafe fn translate(r: &Rays, b: &TriBlock, tv: &mut Translated) {
        for (vi, t) in tv.iter_mut().enumerate() {
            for (a, &ka) in r.k.iter().enumerate() {
                let o = _mm256_set1_ps(r.corg[a]);
                let v = _mm256_sub_ps(_mm256_load_ps(b.v[vi][ka].as_ptr()), o);
                _mm256_store_ps(t[a].0.as_mut_ptr(), v);
            }
        }
    }

    /// Hits of the block's triangles for the rays `mask` of group `g`, as the watertight
    /// test finds them (see `traverse_wide::woop8`, the same operations per lane). Closest
    /// hits are written into `q`; for `ANY`, the mask of rays that hit something is returned
    /// and their results are left to the caller.
    #[inline(always)]
    unsafe fn leaf8<const ANY: bool, const CO: bool>(
        q: &mut PacketQuery,
        r: &Rays,
        g: usize,
        mask: u32,
        b: &TriBlock,
        count: usize,
        tv: &Translated,
    ) -> u32 {
        let [kx, ky, kz] = r.k;
        let (ox, oy, oz) = (
            lane8(&q.org[kx], g),
            lane8(&q.org[ky], g),
            lane8(&q.org[kz], g),
        );
        let (sx, sy, sz) = (
            lane8(&q.shear[0], g),
            lane8(&q.shear[1], g),
            lane8(&q.shear[2], g),
        );
        // `geometry::ShearBound` lane by lane: 4 max(|Sx|, |Sy|) and 2^-20 of it.
        let sigma = {
            let sign = _mm256_set1_ps(-0.0);
            _mm256_max_ps(_mm256_andnot_ps(sign, sx), _mm256_andnot_ps(sign, sy))
        };
        let k_first = _mm256_mul_ps(sigma, _mm256_set1_ps(4.0));
        let k_second = _mm256_mul_ps(sigma, _mm256_set1_ps(crate::geometry::EDGE_SECOND_ORDER));
        let tn = _mm256_loadu_ps(q.tnear.as_ptr().add(8 * g));
        let mut t = _mm256_loadu_ps(q.t.as_ptr().add(8 * g));
        let (mut u_out, mut v_out) = (
            _mm256_loadu_ps(q.u.as_ptr().add(8 * g)),
            _mm256_loadu_ps(q.v.as_ptr().add(8 * g)),
        );
        let mut prim = _mm256_loadu_si256(q.prim.as_ptr().add(8 * g) as *const __m256i);
        let live = bits(mask);
        let zero = _mm256_setzero_ps();
        let mut any_hit = 0u32;
        for l in 0..count {
            if b.degenerate & (1 << l) != 0 {
                continue;
            }
            macro_rules! vert {
                ($vi:expr) => {{
                    let (x, y, z) = if CO {
                        (
                            _mm256_set1_ps(tv[$vi][0].0[l]),
                            _mm256_set1_ps(tv[$vi][1].0[l]),
                            _mm256_set1_ps(tv[$vi][2].0[l]),
                        )
                    } else {
                        (
                            _mm256_sub_ps(_mm256_set1_ps(b.v[$vi][kx][l]), ox),
                            _mm256_sub_ps(_mm256_set1_ps(b.v[$vi][ky][l]), oy),
                            _mm256_sub_ps(_mm256_set1_ps(b.v[$vi][kz][l]), oz),
                        )
                    };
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
            macro_rules! cmp3 {
                ($op:ident) => {
                    _mm256_or_ps(
                        _mm256_or_ps(_mm256_cmp_ps::<$op>(u, zero), _mm256_cmp_ps::<$op>(v, zero)),
                        _mm256_cmp_ps::<$op>(w, zero),
                    )
                };
            }
            let near_edge = uncertain_avx2!(
                [ax, ay, bx, by, cx, cy],
                [az, bz, cz],
                [u, v, w],
                k_first,
                k_second
            );
            let near_edge_rays = _mm256_movemask_ps(_mm256_and_ps(near_edge, live)) as u32;
            if near_edge_rays != 0 {
                // Rays whose edge signs single precision cannot vouch for: the exact test,
                // at this triangle's turn (so ties come out as in the single-ray kernel).
                let tri = b.triangle(l);
                if ANY {
                    any_hit |= exact_any(q, g, near_edge_rays, tri);
                } else {
                    exact_closest(
                        q,
                        g,
                        near_edge_rays,
                        tri,
                        b.prim[l],
                        [&mut t, &mut u_out, &mut v_out],
                        &mut prim,
                    );
                }
            }
            let neg = cmp3!(_CMP_LT_OQ);
            let pos = cmp3!(_CMP_GT_OQ);
            // Most triangles of a leaf lie outside a coherent group's footprint: skip the
            // division and the distance for them (`ok` below would be empty).
            let inside = _mm256_andnot_ps(_mm256_and_ps(neg, pos), live);
            if _mm256_movemask_ps(inside) as u32 & !near_edge_rays == 0 {
                continue;
            }
            let det = _mm256_add_ps(_mm256_add_ps(u, v), w);
            let abs = _mm256_andnot_ps(_mm256_set1_ps(-0.0), det);
            let det_ok = _mm256_and_ps(
                _mm256_cmp_ps::<_CMP_NEQ_OQ>(det, zero),
                _mm256_cmp_ps::<_CMP_LT_OQ>(abs, _mm256_set1_ps(f32::INFINITY)),
            );
            let inv = _mm256_div_ps(_mm256_set1_ps(1.0), det);
            // The shear's scale last: `u az sz` can overflow where `t` does not (tiny directions).
            let tt = _mm256_mul_ps(
                _mm256_mul_ps(
                    _mm256_add_ps(
                        _mm256_add_ps(_mm256_mul_ps(u, az), _mm256_mul_ps(v, bz)),
                        _mm256_mul_ps(w, cz),
                    ),
                    inv,
                ),
                sz,
            );
            let in_range = _mm256_and_ps(
                _mm256_cmp_ps::<_CMP_GT_OQ>(tt, tn),
                _mm256_cmp_ps::<_CMP_LT_OQ>(tt, t),
            );
            let ok = _mm256_andnot_ps(
                bits(near_edge_rays),
                _mm256_and_ps(
                    _mm256_and_ps(_mm256_andnot_ps(_mm256_and_ps(neg, pos), det_ok), in_range),
                    live,
                ),
            );
            let m = _mm256_movemask_ps(ok) as u32;
            if m == 0 {
                continue;
            }
            if ANY {
                any_hit |= m;
                continue;
            }
            t = _mm256_blendv_ps(t, tt, ok);
            u_out = _mm256_blendv_ps(u_out, _mm256_mul_ps(v, inv), ok);
            v_out = _mm256_blendv_ps(v_out, _mm256_mul_ps(w, inv), ok);
            prim = _mm256_castps_si256(_mm256_blendv_ps(
                _mm256_castsi256_ps(prim),
                _mm256_castsi256_ps(_mm256_set1_epi32(b.prim[l] as i32)),
                ok,
            ));
        }
        if !ANY {
            _mm256_storeu_ps(q.t.as_mut_ptr().add(8 * g), t);
            _mm256_storeu_ps(q.u.as_mut_ptr().add(8 * g), u_out);
            _mm256_storeu_ps(q.v.as_mut_ptr().add(8 * g), v_out);
            _mm256_storeu_si256(q.prim.as_mut_ptr().add(8 * g) as *mut __m256i, prim);
        }
        any_hit
    }

    /// The exact test (`geometry::intersect_exact`) of triangle `tri` for the rays `rays` of
    /// group `g`: the rays that hit it within their intervals.
    #[cold]
    #[inline(never)]
    fn exact_any(q: &PacketQuery, g: usize, rays: u32, tri: [Vec3; 3]) -> u32 {
        let mut hit = 0;
        for lane in (0..8).filter(|l| rays & (1 << l) != 0) {
            let i = 8 * g + lane;
            let ray = q.ray(i);
            if intersect_exact(&ray, tri[0], tri[1], tri[2], q.tnear[i], q.t[i]).is_some() {
                hit |= 1 << lane;
            }
        }
        hit
    }

    /// [`exact_any`] for closest hits: a hit nearer than the ray's current one replaces it in
    /// the group's registers (`t`, `u`, `v`, `prim`).
    #[cold]
    #[inline(never)]
    #[target_feature(enable = "avx2")]
    unsafe fn exact_closest(
        q: &PacketQuery,
        g: usize,
        rays: u32,
        tri: [Vec3; 3],
        id: u32,
        [t, u, v]: [&mut __m256; 3],
        prim: &mut __m256i,
    ) {
        let mut lanes = [[0f32; 8]; 3];
        let mut prims = [0u32; 8];
        _mm256_storeu_ps(lanes[0].as_mut_ptr(), *t);
        _mm256_storeu_ps(lanes[1].as_mut_ptr(), *u);
        _mm256_storeu_ps(lanes[2].as_mut_ptr(), *v);
        _mm256_storeu_si256(prims.as_mut_ptr() as *mut __m256i, *prim);
        for lane in (0..8).filter(|l| rays & (1 << l) != 0) {
            let i = 8 * g + lane;
            let ray = q.ray(i);
            let tfar = lanes[0][lane];
            if let Some(h) = intersect_exact(&ray, tri[0], tri[1], tri[2], q.tnear[i], tfar) {
                [lanes[0][lane], lanes[1][lane], lanes[2][lane]] = [h.t, h.u, h.v];
                prims[lane] = id;
            }
        }
        *t = _mm256_loadu_ps(lanes[0].as_ptr());
        *u = _mm256_loadu_ps(lanes[1].as_ptr());
        *v = _mm256_loadu_ps(lanes[2].as_ptr());
        *prim = _mm256_loadu_si256(prims.as_ptr() as *const __m256i);
    }

    /// Inserts `(entry, distance)` into `order[..k]`, kept farthest first (ties keep lane
    /// order, as the single-ray traversal).
    #[inline(always)]
    fn insert(order: &mut [(Entry, f32); WIDTH], k: &mut usize, e: Entry, d: f32) {
        let mut j = *k;
        while j > 0 && order[j - 1].1 < d {
            order[j] = order[j - 1];
            j -= 1;
        }
        order[j] = (e, d);
        *k += 1;
    }

    /// Groups `g0..=g1` (bit `g`) whose interval bounds may reach the box.
    #[inline(always)]
    unsafe fn candidates(r: &Rays, g0: usize, g1: usize, bmin: [f32; 3], bmax: [f32; 3]) -> u32 {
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
    unsafe fn find_first<const PAR: bool>(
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
    unsafe fn find_last<const PAR: bool>(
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

    #[inline(always)]
    fn lane_box(w: &WideBvh, parent: u32, lane: u32) -> ([f32; 3], [f32; 3]) {
        let n = &w.nodes[parent as usize];
        let l = lane as usize;
        (
            [n.min[0][l], n.min[1][l], n.min[2][l]],
            [n.max[0][l], n.max[1][l], n.max[2][l]],
        )
    }

    /// The traversal; `ANY` for occlusion. Returns false when the packet is not suitable
    /// (see [`load`]); the caller then traces ray by ray.
    #[inline(always)]
    unsafe fn traverse<const ANY: bool, const PAR: bool, const CO: bool>(
        w: &WideBvh,
        q: &mut PacketQuery,
        r: &Rays,
        first: usize,
        stats: &mut PacketStats,
    ) {
        // Not zero-filled (11 KB per packet); only entries below `sp` are read.
        let mut stack = [std::mem::MaybeUninit::<Entry>::uninit(); STACK];
        stack[0].write(Entry {
            node: w.root,
            first: first as u16,
            last: (q.len - 1) as u16,
            parent: EMPTY,
            lane: 0,
        });
        let mut sp = 1;
        let mut tbuf = [0f32; WIDTH];
        let mut tv: Translated = [[L8([0.0; 8]); 3]; 3];
        while sp > 0 {
            sp -= 1;
            // SAFETY: entries below `sp` were written.
            let e = unsafe { stack[sp].assume_init() };
            let f = e.first as usize;
            let last = e.last as usize;
            if is_leaf(e.node) {
                let (bi, count) = leaf_range(e.node);
                let block = &w.blocks[bi];
                let mut hit_any = false;
                let mut translated = false;
                // Groups in range as bits (cheaper to walk than the range here).
                let mut c = (!0u32 << (f / 8)) & (!0u32 >> (31 - last / 8));
                while c != 0 {
                    let g = c.trailing_zeros() as usize;
                    c &= c - 1;
                    let mut m = active(q, r, g);
                    if g == f / 8 {
                        m &= !0u32 << (f % 8);
                    }
                    if g == last / 8 {
                        m &= !(!1u32 << (last % 8));
                    }
                    if m == 0 {
                        continue;
                    }
                    if e.parent != EMPTY {
                        let (bmin, bmax) = lane_box(w, e.parent, e.lane);
                        m &= box8::<PAR>(q, r, g, bmin, bmax).0;
                        if m == 0 {
                            continue;
                        }
                    }
                    if CO && !translated {
                        translate(r, block, &mut tv);
                        translated = true;
                    }
                    let h = leaf8::<ANY, CO>(q, r, g, m, block, count, &tv);
                    if ANY && h != 0 {
                        hit_any = true;
                        let mut hm = h;
                        while hm != 0 {
                            let i = 8 * g + hm.trailing_zeros() as usize;
                            hm &= hm - 1;
                            q.record(i, f32::NEG_INFINITY, 0.0, 0.0, 0);
                        }
                    }
                }
                if ANY && hit_any && (r.g0..r.groups).all(|g| active(q, r, g) == 0) {
                    return;
                }
                continue;
            }
            // Inner node: decide each child for the packet (Algorithm 2 per child).
            let n = &w.nodes[e.node as usize];
            let mut early = if q.active(f) {
                let (o, i) = (&q.org, &q.inv_dir);
                let br = box_ray_of(
                    [o[0][f], o[1][f], o[2][f]],
                    [i[0][f], i[1][f], i[2][f]],
                    q.parallel[f],
                );
                Avx2::hits::<PAR>(
                    n,
                    &br,
                    q.tnear[f].max(-f32::MAX),
                    widen_t(q.t[f]).min(f32::MAX),
                    &mut tbuf,
                )
            } else {
                0
            };
            let mut valid = 0u32;
            for (i, &c) in n.child.iter().enumerate() {
                valid |= ((c != EMPTY) as u32) << i;
            }
            early &= valid;
            let mut rest = valid & !early;
            stats.early_hit += early.count_ones() as u64;
            if rest != 0 {
                // The frustum of the rays that can still reach this node (first..last):
                // much tighter than the whole packet's deep in the tree.
                let ia = range_ia(r, f / 8, last / 8);
                let culled = frustum_misses(r, &ia, n) & rest;
                stats.frustum_exit += culled.count_ones() as u64;
                rest &= !culled;
            }
            let mut order = [(e, 0f32); WIDTH];
            let mut k = 0;
            let mut m = early;
            while m != 0 {
                let i = m.trailing_zeros() as usize;
                m &= m - 1;
                let (bmin, bmax) = lane_box(w, e.node, i as u32);
                let child = Entry {
                    node: n.child[i],
                    first: f as u16,
                    last: find_last::<PAR>(q, r, f, last, bmin, bmax) as u16,
                    parent: e.node,
                    lane: i as u32,
                };
                insert(&mut order, &mut k, child, tbuf[i]);
            }
            let mut m = rest;
            while m != 0 {
                let i = m.trailing_zeros() as usize;
                m &= m - 1;
                stats.last_resort += 1;
                let (bmin, bmax) = lane_box(w, e.node, i as u32);
                if let Some((fi, d)) = find_first::<PAR>(q, r, f, last, bmin, bmax) {
                    let child = Entry {
                        node: n.child[i],
                        first: fi as u16,
                        last: find_last::<PAR>(q, r, fi, last, bmin, bmax) as u16,
                        parent: e.node,
                        lane: i as u32,
                    };
                    insert(&mut order, &mut k, child, d);
                }
            }
            for (s, o) in stack[sp..sp + k].iter_mut().zip(&order[..k]) {
                s.write(o.0);
            }
            sp += k;
        }
    }

    #[target_feature(enable = "avx2")]
    unsafe fn run<const ANY: bool>(w: &WideBvh, q: &mut PacketQuery, first: usize) {
        if w.root == EMPTY {
            return;
        }
        let mut slot = SCRATCH.with(|c| c.borrow_mut().take());
        let r = slot.get_or_insert_with(|| {
            // SAFETY: all fields are numbers, for which zero bits are valid.
            unsafe { Box::new_zeroed().assume_init() }
        });
        // Rays by axis permutation: the triangle test needs one for the whole packet, so
        // each permutation with enough rays is traced as a packet of its own (a tile on the
        // boundary between dominant axes takes two passes), and the others go ray by ray.
        let mut stats = PacketStats::default();
        let Some(mut i0) = (first..q.len).find(|&i| q.active(i)) else {
            return;
        };
        let mut done = 0u8; // bit p: permutation p traced
        loop {
            let perm = q.perm[i0];
            let Prepared { others, packet } = prepare(q, first, r, perm);
            done |= 1 << perm;
            if packet {
                stats.packets += 1;
                stats.common_origin += r.common as u64;
                match (r.parallel != 0, r.common) {
                    (true, true) => traverse::<ANY, true, true>(w, q, r, first, &mut stats),
                    (true, false) => traverse::<ANY, true, false>(w, q, r, first, &mut stats),
                    (false, true) => traverse::<ANY, false, true>(w, q, r, first, &mut stats),
                    (false, false) => traverse::<ANY, false, false>(w, q, r, first, &mut stats),
                }
            } else {
                stats.fallback_packets += 1;
                for g in r.g0..r.groups {
                    let mut m = r.lanes[g];
                    while m != 0 {
                        let i = 8 * g + m.trailing_zeros() as usize;
                        m &= m - 1;
                        single::<ANY>(w, q, i);
                    }
                }
            }
            if others == 0 {
                break;
            }
            // The next permutation not traced yet (rays traced above may have become
            // inactive, which only shortens the search).
            match (i0 + 1..q.len).find(|&i| q.active(i) && done & (1 << q.perm[i]) == 0) {
                Some(i) => i0 = i,
                None => break,
            }
        }
        stats.flush();
        SCRATCH.with(|c| *c.borrow_mut() = slot);
    }

    /// Ray `i` alone, with the single-ray traversal.
    #[inline(always)]
    unsafe fn single<const ANY: bool>(w: &WideBvh, q: &mut PacketQuery, i: usize) {
        let ray = &q.ray(i);
        if ANY {
            if traverse_wide::any_avx2(w, ray, q.tnear[i], q.t[i]) {
                q.record(i, f32::NEG_INFINITY, 0.0, 0.0, 0);
            }
        } else {
            let mut h = ObjHit::miss(q.t[i]);
            if traverse_wide::closest_avx2(w, ray, q.tnear[i], &mut h) {
                q.record(i, h.t, h.u, h.v, h.prim);
            }
        }
    }

    /// Closest hits of rays `first..q.len`.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    pub unsafe fn closest(w: &WideBvh, q: &mut PacketQuery, first: usize) {
        run::<false>(w, q, first)
    }

    /// Occlusion of rays `first..q.len` (occluded rays get `t = -inf`).
    ///
    /// # Safety
    /// The CPU must support AVX2.
    pub unsafe fn any(w: &WideBvh, q: &mut PacketQuery, first: usize) {
        run::<true>(w, q, first)
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;
    use crate::accel::bvh::traverse_wide::{self, Isa};
    use crate::accel::bvh::{build_with, Bvh};
    use crate::accel::{ObjHit, PacketQuery};
    use crate::geometry::{shapes, TriangleMesh};
    use crate::math::{Ray, Vec3};
    use crate::types::BuildKind;

    fn rng(state: &mut u64) -> f32 {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        (*state >> 40) as f32 / (1u64 << 24) as f32
    }

    /// A torus, a sphere and loose random triangles, some of them degenerate.
    fn scene() -> TriangleMesh {
        let mut v: Vec<Vec3> = Vec::new();
        let mut t: Vec<[u32; 3]> = Vec::new();
        for (m, off) in [
            (shapes::torus(48, 24, 2.0, 0.6), Vec3::ZERO),
            (shapes::sphere(40, 1.0), Vec3::new(3.0, 1.0, 0.5)),
        ] {
            let b = v.len() as u32;
            v.extend(m.vertices.iter().map(|p| Vec3::from(*p) + off));
            t.extend(m.triangles.iter().map(|tr| tr.map(|i| i + b)));
        }
        let mut s = 7u64;
        for i in 0..300 {
            let c = Vec3::new(rng(&mut s), rng(&mut s), rng(&mut s)) * 8.0 - 4.0;
            let b = v.len() as u32;
            for _ in 0..3 {
                let d = Vec3::new(rng(&mut s), rng(&mut s), rng(&mut s)) - 0.5;
                v.push(c + d * 0.7);
            }
            // Every 50th triangle is degenerate (a repeated vertex).
            t.push(if i % 50 == 0 {
                [b, b, b + 2]
            } else {
                [b, b + 1, b + 2]
            });
        }
        TriangleMesh::new(v, t.into())
    }

    fn bvh(mesh: &TriangleMesh, kind: BuildKind) -> Bvh {
        let bounds: Vec<_> = (0..mesh.len() as u32)
            .map(|p| mesh.triangle_bounds(p))
            .collect();
        let mut b = Bvh::for_mesh(build_with(kind, &bounds).unwrap(), mesh).unwrap();
        b.set_isa(Isa::Avx2);
        b
    }

    struct Case {
        rays: Vec<(Vec3, Vec3, f32, f32)>,
        first: usize,
        /// Rays that run along shared edges by design, so that most hits are exact ties
        /// (both triangles meet the ray at the same `t`, decided in double precision).
        along_edges: bool,
    }

    /// Packets of many shapes: coherent camera tiles (common origin or not), partial and
    /// offset packets, inactive rays, axis-parallel directions, cut intervals, rays from
    /// inside the geometry.
    fn cases() -> Vec<Case> {
        let mut out = Vec::new();
        let eye = Vec3::new(0.5, 0.3, 9.0);
        let tile = |x0: f32, y0: f32, n: usize, w: f32, jitter: bool| {
            let mut s = 99u64;
            let mut rays = Vec::new();
            for j in 0..n {
                for i in 0..n {
                    let px = x0 + w * i as f32 / n as f32;
                    let py = y0 + w * j as f32 / n as f32;
                    let o = if jitter {
                        eye + Vec3::new(rng(&mut s), rng(&mut s), 0.0) * 0.2
                    } else {
                        eye
                    };
                    rays.push((o, Vec3::new(px, py, -1.0), 0.0, f32::INFINITY));
                }
            }
            rays
        };
        for (x0, y0) in [(-0.5, -0.5), (-0.1, -0.2), (0.1, 0.05), (0.6, 0.6)] {
            out.push(Case {
                rays: tile(x0, y0, 16, 0.3, false),
                first: 0,
                along_edges: false,
            });
            out.push(Case {
                rays: tile(x0, y0, 8, 0.1, true),
                first: 0,
                along_edges: false,
            });
        }
        let mut partial = tile(-0.2, -0.2, 16, 0.4, false);
        partial.truncate(37);
        out.push(Case {
            rays: partial.clone(),
            first: 5,
            along_edges: false,
        });
        // Inactive rays (empty interval), cut intervals and a single ray.
        let mut mixed = tile(-0.3, -0.3, 16, 0.5, false);
        for (i, r) in mixed.iter_mut().enumerate() {
            match i % 7 {
                0 => r.3 = f32::NEG_INFINITY,
                1 => r.3 = 8.5,
                2 => r.2 = 9.0,
                _ => {}
            }
        }
        out.push(Case {
            rays: mixed,
            first: 3,
            along_edges: false,
        });
        out.push(Case {
            rays: vec![(eye, Vec3::new(0.0, 0.1, -1.0), 0.0, f32::INFINITY)],
            first: 0,
            along_edges: false,
        });
        // Axis-parallel rays, some lying in box faces of the loose triangles' grid.
        let mut par = Vec::new();
        for i in 0..64 {
            let x = -3.0 + 0.1 * i as f32;
            par.push((Vec3::new(x, 0.0, 9.0), Vec3::new(0.0, 0.0, -1.0), 0.0, 1e30));
            par.push((
                Vec3::new(x, 0.5, 9.0),
                Vec3::new(0.25, 0.0, -1.0),
                0.0,
                1e30,
            ));
        }
        out.push(Case {
            rays: par,
            first: 0,
            along_edges: true,
        });
        // Three axis permutations in one packet, interleaved: two with enough rays to be
        // traced as packets of their own, one with too few (ray by ray).
        let mut s = 11u64;
        let mixed_axes = (0..83)
            .map(|i| {
                let (a, b) = (5.0 * rng(&mut s) - 2.5, 5.0 * rng(&mut s) - 2.5);
                match i % 10 {
                    0..=4 => (Vec3::new(a, b, 9.0), Vec3::new(0.1 * b, 0.1 * a, -1.0)),
                    5..=8 => (Vec3::new(9.0, a, b), Vec3::new(-1.0, 0.1 * a, 0.1 * b)),
                    _ => (Vec3::new(a, 9.0, b), Vec3::new(0.1 * a, -1.0, 0.1 * b)),
                }
            })
            .map(|(o, d)| (o, d, 0.0, f32::INFINITY))
            .collect();
        out.push(Case {
            rays: mixed_axes,
            first: 2,
            along_edges: false,
        });
        // Rays from inside the torus outwards, sharing the dominant axis.
        let mut s = 5u64;
        let inside = (0..200)
            .map(|_| {
                let d = Vec3::new(rng(&mut s) - 0.5, rng(&mut s) - 0.5, 1.0);
                (Vec3::new(2.0, 0.013, 0.01), d, 0.0, f32::INFINITY)
            })
            .collect();
        out.push(Case {
            rays: inside,
            first: 0,
            along_edges: false,
        });
        out
    }

    fn load(case: &Case) -> Box<PacketQuery> {
        let mut q = PacketQuery::new();
        q.len = case.rays.len();
        for (i, &(o, d, tn, tf)) in case.rays.iter().enumerate() {
            let mut r = Ray::new(o, d);
            (r.tnear, r.tfar) = (tn, tf);
            q.set(i, &r);
            q.prim[i] = crate::accel::NO_PRIM;
        }
        q.precompute(0);
        q
    }

    #[test]
    fn packets_match_single_rays_bit_for_bit() {
        if Isa::detect() != Isa::Avx2 {
            return;
        }
        let mesh = scene();
        for kind in [
            BuildKind::BinnedSah,
            BuildKind::SpatialMedian,
            BuildKind::Morton,
        ] {
            let b = bvh(&mesh, kind);
            for (ci, case) in cases().iter().enumerate() {
                let mut q = load(case);
                let before = load(case);
                // SAFETY: AVX2 was detected.
                unsafe { closest_avx2(&b.wide, &mut q, case.first) };
                let (mut hits, mut ties) = (0, 0);
                for i in 0..q.len {
                    let (t, prim) = (q.t[i].to_bits(), q.prim[i]);
                    if i < case.first || !before.active(i) {
                        assert_eq!((t, prim), (before.t[i].to_bits(), before.prim[i]));
                        continue;
                    }
                    let mut h = ObjHit::miss(before.t[i]);
                    traverse_wide::closest(Isa::Avx2, &b.wide, &q.ray(i), q.tnear[i], &mut h);
                    let got = (t, q.u[i].to_bits(), q.v[i].to_bits(), prim);
                    let want = (h.t.to_bits(), h.u.to_bits(), h.v.to_bits(), h.prim);
                    if h.prim != crate::accel::NO_PRIM {
                        assert_eq!(t, want.0, "{kind:?} case {ci} ray {i}");
                        if got != want {
                            // A tie between leaves (a ray through a shared edge or vertex):
                            // the visiting order decides, and the packet's order follows its
                            // first active ray. The packet's triangle must be hit at that t.
                            let tri = mesh.triangle(prim);
                            let again = crate::geometry::intersect_triangle(
                                &q.ray(i),
                                tri[0],
                                tri[1],
                                tri[2],
                                q.tnear[i],
                                f32::INFINITY,
                            );
                            assert_eq!(again.map(|h| h.t.to_bits()), Some(t), "case {ci} ray {i}");
                            ties += 1;
                        }
                        hits += 1;
                    } else {
                        assert_eq!(prim, crate::accel::NO_PRIM, "{kind:?} case {ci} ray {i}");
                    }
                }
                // Ties are each checked above; outside the cases built for them, they stay rare
                // (so that the check above is not what most rays pass by).
                assert!(
                    case.along_edges || ties * 10 <= hits.max(10),
                    "{kind:?} case {ci}: {ties} ties of {hits}"
                );
            }
        }
        let s = take_packet_stats();
        assert!(
            s.early_hit > 0 && s.last_resort > 0 && s.packets > 0,
            "{s:?}"
        );
        // Both leaf paths ran: the cases hold packets with one origin and jittered ones;
        // and the packet of three axis permutations had some rays traced ray by ray.
        assert!(s.common_origin > 0 && s.common_origin < s.packets, "{s:?}");
        assert!(s.fallback_packets > 0, "{s:?}");
    }

    #[test]
    fn occlusion_packets_match_single_rays() {
        if Isa::detect() != Isa::Avx2 {
            return;
        }
        let mesh = scene();
        let b = bvh(&mesh, BuildKind::BinnedSah);
        let (mut occluded, mut free) = (0, 0);
        for case in cases() {
            let mut q = load(&case);
            let before = load(&case);
            // SAFETY: AVX2 was detected.
            unsafe { any_avx2(&b.wide, &mut q, case.first) };
            for i in case.first..q.len {
                if !before.active(i) {
                    continue;
                }
                let want =
                    traverse_wide::any(Isa::Avx2, &b.wide, &q.ray(i), q.tnear[i], before.t[i]);
                let got = q.t[i] == f32::NEG_INFINITY;
                assert_eq!(got, want, "ray {i}");
                if got {
                    occluded += 1;
                } else {
                    free += 1;
                    assert_eq!(q.t[i], before.t[i]);
                }
            }
        }
        assert!(occluded > 100 && free > 100, "{occluded} {free}");
    }
}
