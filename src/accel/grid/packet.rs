//! Coherent grid traversal (Wald, Ize, Kensler, Knoll, Parker 2006; reference 7.2-7.4): the
//! packet's rays are bounded by a frustum, which walks the grid slice by slice along the
//! packet's major axis; each slice's overlap box (the frustum's extent over the slice, in
//! cells) lists the cells to visit, empty macrocells are skipped, a triangle is tested once
//! per packet (a mailbox), triangles outside the frustum are culled eight at a time, and the
//! rest are tested against all rays with the shared eight-ray kernel. Rays that do not go the
//! packet's way along the major axis, and packets whose frustum would cover more cells than
//! their rays would visit alone, go ray by ray.

use std::arch::x86_64::*;

use super::macrocells::MACRO;
use super::resolution::{cell_coord, PAD};
use super::{traverse, Grid};
use crate::accel::kernels::eight_rays::{block_rays8, Translated};
use crate::accel::kernels::simd::L8;
use crate::accel::kernels::tri_block::gather_avx2;
use crate::accel::kernels::{TriBlock, LANES};
use crate::accel::packet::{PacketQuery, PACKET_MAX};
use crate::accel::packet_stats::PacketStats;
use crate::math::PERM;

/// Packets of fewer rays going the major axis' way trace ray by ray.
const MIN_RAYS: usize = 8;
/// The frustum is walked while the cells it covers stay within this many times the cells
/// the same rays would visit one by one (about one per slice each).
const CELLS_PER_RAY_SLICE: f32 = 2.0;
/// Entries of the packet's mailbox (hashed by triangle index).
const MAILBOX: usize = 512;

/// Closest hits of rays `first..q.len`.
///
/// # Safety
/// The CPU must support AVX2.
pub(super) unsafe fn closest(g: &Grid, q: &mut PacketQuery, first: usize) {
    run::<false>(g, q, first)
}

/// Occlusion of rays `first..q.len` (occluded rays get `t = -inf`).
///
/// # Safety
/// The CPU must support AVX2.
pub(super) unsafe fn any(g: &Grid, q: &mut PacketQuery, first: usize) {
    run::<true>(g, q, first)
}

/// Ray `i` alone, with the single-ray traversal.
#[inline(always)]
fn single<const ANY: bool>(g: &Grid, q: &mut PacketQuery, i: usize) {
    if ANY {
        q.occluded_alone(i, |r, tnear, tfar| traverse::any(g, r, tnear, tfar));
    } else {
        q.closest_alone(i, |r, tnear, h| traverse::closest(g, r, tnear, h));
    }
}

/// Where a set of rays runs on the frustum's two cross axes: each ray's line, at travel
/// distance `w >= 0` past the frustum's reference plane, has its coordinate on cross axis
/// `j` within `[a_min[j] + w s_min[j], a_max[j] + w s_max[j]]`.
#[derive(Clone, Copy)]
struct Bounds {
    a_min: [f32; 2],
    a_max: [f32; 2],
    s_min: [f32; 2],
    s_max: [f32; 2],
}

impl Bounds {
    const EMPTY: Bounds = Bounds {
        a_min: [f32::INFINITY; 2],
        a_max: [f32::NEG_INFINITY; 2],
        s_min: [f32::INFINITY; 2],
        s_max: [f32::NEG_INFINITY; 2],
    };

    #[inline(always)]
    fn add(&mut self, j: usize, at: f32, slope: f32) {
        self.a_min[j] = self.a_min[j].min(at);
        self.a_max[j] = self.a_max[j].max(at);
        self.s_min[j] = self.s_min[j].min(slope);
        self.s_max[j] = self.s_max[j].max(slope);
    }
}

/// The packet's frustum along major axis `k` travelled in direction `sign`, from the plane
/// `k = kref` on, over cross axes `axes`: the bounds of all its rays, and of each group of
/// eight (triangles are culled against both).
struct Frustum {
    k: usize,
    axes: [usize; 2],
    sign: f32,
    kref: f32,
    all: Bounds,
    groups: [Bounds; PACKET_MAX / 8],
}

impl Bounds {
    /// Both bounds' rays.
    #[inline(always)]
    fn union(&self, o: &Bounds) -> Bounds {
        let f = |a: [f32; 2], b: [f32; 2], m: fn(f32, f32) -> f32| [m(a[0], b[0]), m(a[1], b[1])];
        Bounds {
            a_min: f(self.a_min, o.a_min, f32::min),
            a_max: f(self.a_max, o.a_max, f32::max),
            s_min: f(self.s_min, o.s_min, f32::min),
            s_max: f(self.s_max, o.s_max, f32::max),
        }
    }

    /// The rays' extent on the two cross axes over travel distances `w0..w1`, widened by
    /// the rounding of its own terms.
    #[inline(always)]
    fn extent(&self, w0: f32, w1: f32) -> [(f32, f32); 2] {
        let b = self;
        [0, 1].map(|j| {
            let lo = b.a_min[j] + (w0 * b.s_min[j]).min(w1 * b.s_min[j]);
            let hi = b.a_max[j] + (w0 * b.s_max[j]).max(w1 * b.s_max[j]);
            let err = (b.a_min[j].abs().max(b.a_max[j].abs())
                + w1 * b.s_min[j].abs().max(b.s_max[j].abs()))
                * (8.0 * f32::EPSILON);
            (lo - err, hi + err)
        })
    }
}

#[target_feature(enable = "avx2")]
unsafe fn run<const ANY: bool>(g: &Grid, q: &mut PacketQuery, first: usize) {
    let mut stats = PacketStats::default();
    // The major axis: that of the rays' summed unit directions; members go its way.
    let mut sum = [0.0f32; 3];
    for i in (first..q.len).filter(|&i| q.active(i)) {
        let d = [0, 1, 2].map(|a| q.dir[a][i]);
        let n = d[PERM[q.perm[i] as usize][2] as usize].abs();
        for a in 0..3 {
            sum[a] += d[a] / n;
        }
    }
    let k = (0..3)
        .max_by(|&a, &b| sum[a].abs().total_cmp(&sum[b].abs()))
        .unwrap_or(0);
    let positive = sum[k] > 0.0;
    let mut members = [0u32; PACKET_MAX / 8];
    let mut count = 0;
    for i in first..q.len {
        if q.active(i)
            && q.parallel[i] & (1 << k) == 0
            && (q.dir[k][i] > 0.0) == positive
            && traverse::walkable(g, &q.ray(i), q.tnear[i], q.t[i])
        {
            members[i / 8] |= 1 << (i % 8);
            count += 1;
        }
    }
    let walked = count >= MIN_RAYS && walk::<ANY>(g, q, &members, k, positive);
    for i in first..q.len {
        let member = members[i / 8] & (1 << (i % 8)) != 0;
        if q.active(i) && !(walked && member) {
            single::<ANY>(g, q, i);
        }
    }
    if walked {
        stats.packets += 1;
    } else {
        stats.fallback_packets += 1;
    }
    q.stats.add(&stats);
}

/// Walks the frustum of the `members` rays through the grid; false (nothing traced) when
/// the frustum would cover too many cells, or no member enters the grid's box.
#[target_feature(enable = "avx2")]
unsafe fn walk<const ANY: bool>(
    g: &Grid,
    q: &mut PacketQuery,
    members: &[u32; PACKET_MAX / 8],
    k: usize,
    positive: bool,
) -> bool {
    let s = &g.shape;
    let b = s.bounds();
    let sign = if positive { 1.0f32 } else { -1.0 };
    let axes = [(k + 1) % 3, (k + 2) % 3];
    // Each member's segment inside the grid's box, as positions along the major axis; the
    // members that miss the box are done (`rays` keeps the others).
    let mut rays = *members;
    let (mut start, mut end) = (f32::INFINITY, f32::NEG_INFINITY);
    for gi in 0..members.len() {
        let mut m = members[gi];
        while m != 0 {
            let i = 8 * gi + m.trailing_zeros() as usize;
            m &= m - 1;
            let (mut t0, mut t1) = (q.tnear[i], q.t[i]);
            let mut inside = true;
            for a in 0..3 {
                let (o, inv) = (q.org[a][i], q.inv_dir[a][i]);
                if q.parallel[i] & (1 << a) != 0 {
                    inside &= o >= b.min[a] && o <= b.max[a];
                } else {
                    let ta = (b.min[a] - o) * inv;
                    let tb = (b.max[a] - o) * inv;
                    t0 = t0.max(ta.min(tb));
                    t1 = t1.min(ta.max(tb));
                }
            }
            if !inside || t0 > t1 {
                rays[gi] &= !(1 << (i % 8));
                continue;
            }
            let (o, d) = (q.org[k][i], q.dir[k][i]);
            start = start.min(sign * (o + d * t0));
            end = end.max(sign * (o + d * t1));
        }
    }
    if start > end {
        return true;
    }
    let kref = sign * start;
    let mut f = Frustum {
        k,
        axes,
        sign,
        kref,
        all: Bounds::EMPTY,
        groups: [Bounds::EMPTY; PACKET_MAX / 8],
    };
    for (gi, &mask) in rays.iter().enumerate() {
        let mut m = mask;
        while m != 0 {
            let i = 8 * gi + m.trailing_zeros() as usize;
            m &= m - 1;
            let back = (kref - q.org[k][i]) * q.inv_dir[k][i];
            for (j, &a) in axes.iter().enumerate() {
                let slope = q.dir[a][i] * q.inv_dir[k][i];
                let at = q.org[a][i] + back * q.dir[a][i];
                f.all.add(j, at, sign * slope);
                f.groups[gi].add(j, at, sign * slope);
            }
        }
    }
    // The slices, in cells along the major axis, from the rearmost start to the farthest end.
    let cell_of = |p: f32| cell_coord((p - s.lo[k]) * s.inv_cell[k], (s.dims[k] - 1) as f32) as i64;
    let (first_slice, last_slice) = (cell_of(kref), cell_of(sign * end));
    // Too wide a frustum (incoherent rays) visits more cells per slice than the rays would
    // alone: about one each.
    let cells = |w: f32| -> f32 {
        let e = f.all.extent(w, w);
        (0..2)
            .map(|j| (e[j].1 - e[j].0) * s.inv_cell[axes[j]] + 1.0)
            .product()
    };
    let count: u32 = rays.iter().map(|m| m.count_ones()).sum();
    if (cells(0.0) + cells(end - start)) * 0.5 > CELLS_PER_RAY_SLICE * count as f32 {
        return false;
    }
    // Each group's rays by axis permutation (the triangle kernel needs one per call).
    let mut classes = [[0u32; 6]; PACKET_MAX / 8];
    for (gi, &mask) in rays.iter().enumerate() {
        let mut m = mask;
        while m != 0 {
            let l = m.trailing_zeros() as usize;
            m &= m - 1;
            classes[gi][q.perm[8 * gi + l] as usize] |= 1 << l;
        }
    }
    let mut live = rays;
    let mut mail = [u32::MAX; MAILBOX];
    let mut block = Pending::new();
    let step: i64 = if positive { 1 } else { -1 };
    let mut slice = first_slice;
    loop {
        // The slice's planes in travel order, as travel distances past `kref`.
        let near = s.lo[k] + (slice + (!positive) as i64) as f32 * s.cell[k];
        let far = s.lo[k] + (slice + positive as i64) as f32 * s.cell[k];
        let w0 = (sign * (near - kref)).max(0.0);
        let w1 = (sign * (far - kref)).max(0.0);
        // The slice's overlap box covers the groups still searching only.
        let mut searching = Bounds::EMPTY;
        for (gi, &l) in live.iter().enumerate() {
            if l != 0 {
                searching = searching.union(&f.groups[gi]);
            }
        }
        let ext = searching.extent(w0, w1);
        let range = [0, 1].map(|j| {
            let a = axes[j];
            let top = (s.dims[a] - 1) as f32;
            (
                cell_coord((ext[j].0 - s.lo[a]) * s.inv_cell[a] - PAD, top),
                cell_coord((ext[j].1 - s.lo[a]) * s.inv_cell[a] + PAD, top),
            )
        });
        let mut c = [0u32; 3];
        c[k] = slice as u32;
        let mk = c[k] / MACRO;
        for mv in range[1].0 / MACRO..=range[1].1 / MACRO {
            for mu in range[0].0 / MACRO..=range[0].1 / MACRO {
                let mut m = [0u32; 3];
                m[k] = mk;
                m[axes[0]] = mu;
                m[axes[1]] = mv;
                if g.options.macrocells && !g.cells.macrocells.is_full(m) {
                    continue;
                }
                let v0 = range[1].0.max(mv * MACRO);
                let v1 = range[1].1.min(mv * MACRO + MACRO - 1);
                let u0 = range[0].0.max(mu * MACRO);
                let u1 = range[0].1.min(mu * MACRO + MACRO - 1);
                for cv in v0..=v1 {
                    for cu in u0..=u1 {
                        c[axes[0]] = cu;
                        c[axes[1]] = cv;
                        for &t in g.cell(s.index(c)) {
                            if g.options.mailbox {
                                let slot = &mut mail[t as usize % MAILBOX];
                                if *slot == t {
                                    continue;
                                }
                                *slot = t;
                            }
                            if block.push(t) {
                                test::<ANY>(q, g, &f, &mut block, &classes, &mut live);
                            }
                        }
                    }
                }
            }
        }
        if block.count > 0 {
            test::<ANY>(q, g, &f, &mut block, &classes, &mut live);
        }
        // Rays whose hit (or interval end) lies before the slice's far plane are done:
        // later slices lie beyond it, and the padding lists here what reaches back.
        let mut left = 0;
        for (gi, l) in live.iter_mut().enumerate() {
            let mut m = *l;
            while m != 0 {
                let lane = m.trailing_zeros() as usize;
                m &= m - 1;
                let i = 8 * gi + lane;
                let t_far = (far - q.org[k][i]) * q.inv_dir[k][i];
                if q.t[i] <= t_far {
                    *l &= !(1 << lane);
                }
            }
            left += l.count_ones();
        }
        if left == 0 || slice == last_slice {
            break;
        }
        slice += step;
    }
    true
}

/// Triangles gathered for one test against the packet, eight at a time.
struct Pending {
    ids: [u32; LANES],
    count: usize,
    block: TriBlock,
}

impl Pending {
    fn new() -> Self {
        Pending {
            ids: [0; LANES],
            count: 0,
            block: TriBlock::EMPTY,
        }
    }

    /// Adds triangle `t`; true when the block is full.
    #[inline(always)]
    fn push(&mut self, t: u32) -> bool {
        self.ids[self.count] = t;
        self.count += 1;
        self.count == LANES
    }
}

/// The lanes of `b` outside `bounds` (all three vertices beyond one of its four planes), as
/// a mask; `w` holds the vertices' travel distances past the frustum's reference plane.
#[inline(always)]
unsafe fn outside(b: &TriBlock, f: &Frustum, bounds: &Bounds, w: &[__m256; 3]) -> __m256 {
    let mut outside = _mm256_setzero_ps();
    for (j, &a) in f.axes.iter().enumerate() {
        let (lo_a, lo_s) = (
            _mm256_set1_ps(bounds.a_min[j]),
            _mm256_set1_ps(bounds.s_min[j]),
        );
        let (hi_a, hi_s) = (
            _mm256_set1_ps(bounds.a_max[j]),
            _mm256_set1_ps(bounds.s_max[j]),
        );
        let mut below = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
        let mut above = below;
        for (vi, wv) in w.iter().enumerate() {
            let u = _mm256_load_ps(b.v[vi][a].as_ptr());
            let lo = _mm256_add_ps(lo_a, _mm256_mul_ps(*wv, lo_s));
            let hi = _mm256_add_ps(hi_a, _mm256_mul_ps(*wv, hi_s));
            // A margin for the rounding of the planes and of the vertex.
            let abs = |x| _mm256_andnot_ps(_mm256_set1_ps(-0.0), x);
            let err = _mm256_mul_ps(
                _mm256_add_ps(abs(u), _mm256_max_ps(abs(lo), abs(hi))),
                _mm256_set1_ps(16.0 * f32::EPSILON),
            );
            below = _mm256_and_ps(
                below,
                _mm256_cmp_ps::<_CMP_LT_OQ>(u, _mm256_sub_ps(lo, err)),
            );
            above = _mm256_and_ps(
                above,
                _mm256_cmp_ps::<_CMP_GT_OQ>(u, _mm256_add_ps(hi, err)),
            );
        }
        outside = _mm256_or_ps(outside, _mm256_or_ps(below, above));
    }
    outside
}

/// Culls the pending triangles outside the packet's frustum, then per group of eight rays
/// those outside the group's, tests the rest against the group's live rays, and empties
/// the block.
#[target_feature(enable = "avx2")]
unsafe fn test<const ANY: bool>(
    q: &mut PacketQuery,
    g: &Grid,
    f: &Frustum,
    p: &mut Pending,
    classes: &[[u32; 6]; PACKET_MAX / 8],
    live: &mut [u32; PACKET_MAX / 8],
) {
    let count = p.count;
    p.count = 0;
    gather_avx2(&mut p.block, &g.tris, &p.ids[..count]);
    let b = &mut p.block;
    let kref = _mm256_set1_ps(f.kref);
    let sign = _mm256_set1_ps(f.sign);
    let w = [0, 1, 2].map(|vi| {
        _mm256_mul_ps(
            sign,
            _mm256_sub_ps(_mm256_load_ps(b.v[vi][f.k].as_ptr()), kref),
        )
    });
    // Lanes past `count` are culled with the rest.
    let unused = _mm256_castsi256_ps(_mm256_cmpgt_epi32(
        _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
        _mm256_set1_epi32(count as i32 - 1),
    ));
    let packet = _mm256_or_ps(unused, outside(b, f, &f.all, &w));
    if _mm256_movemask_ps(packet) == 0xFF {
        return;
    }
    let tv: Translated = [[L8([0.0; 8]), L8([0.0; 8]), L8([0.0; 8])]; 3];
    for gi in 0..live.len() {
        if live[gi] == 0 {
            continue;
        }
        let culled = _mm256_movemask_ps(_mm256_or_ps(packet, outside(b, f, &f.groups[gi], &w)));
        if culled == 0xFF {
            continue;
        }
        // The kernel skips lanes flagged degenerate: culled triangles take that flag.
        b.degenerate = culled as u8;
        for (perm, &class) in classes[gi].iter().enumerate() {
            let mask = class & live[gi];
            if mask == 0 {
                continue;
            }
            let k = PERM[perm].map(|a| a as usize);
            let hit = block_rays8::<ANY, false>(q, k, gi, mask, b, count, &tv);
            if ANY && hit != 0 {
                let mut m = hit;
                while m != 0 {
                    let i = 8 * gi + m.trailing_zeros() as usize;
                    m &= m - 1;
                    q.record(i, f32::NEG_INFINITY, 0.0, 0.0, 0);
                }
                live[gi] &= !hit;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::grid::tests::{all_options, build, BUILDERS};
    use crate::accel::isa::avx2_or_skip;
    use crate::accel::testing::{brute, random_mesh, room_mesh, Rng};
    use crate::accel::Accel;
    use crate::math::{Ray, Vec3};

    /// Packets of every coherence (one eye, narrow to wide cones, scattered origins), with
    /// parallel rays and rays against the major axis among them, find what brute force finds
    /// bit for bit, closest hits and occlusion, with every builder and option; coherent ones
    /// walk the frustum, scattered ones go ray by ray.
    #[test]
    fn packets_match_brute_force() {
        if !avx2_or_skip("packets_match_brute_force") {
            return;
        }
        let mut rng = Rng(5);
        for (label, mesh) in [("random", random_mesh(4000, 3)), ("room", room_mesh(10))] {
            for builder in BUILDERS {
                for options in all_options() {
                    let g = build(&mesh, builder, options);
                    let mut q = PacketQuery::new();
                    for (round, spread) in [0.0f32, 0.05, 0.4, 2.0].into_iter().enumerate() {
                        let eye = Vec3::new(-3.0, 2.0, 4.0);
                        let base = (Vec3::new(5.0, 5.0, 5.0) - eye).normalize();
                        let rays: Vec<Ray> = (0..200)
                            .map(|i| {
                                let mut d = base + (rng.vec() - 0.5) * spread;
                                if i % 37 == 0 {
                                    d.y = 0.0;
                                }
                                if i % 53 == 0 {
                                    d = -d;
                                }
                                let o = if round == 3 { rng.vec() * 10.0 } else { eye };
                                Ray::new(o, d)
                            })
                            .collect();
                        for any in [false, true] {
                            q.load(&rays);
                            q.precompute(0);
                            if any {
                                for i in 0..q.len {
                                    q.t[i] = 6.0 + (i % 5) as f32;
                                }
                                g.occluded_packet(&mesh, &mut q, 0);
                            } else {
                                g.intersect_packet(&mesh, &mut q, 0);
                            }
                            let s = std::mem::take(&mut q.stats);
                            if round <= 1 {
                                assert_eq!(
                                    (s.packets, s.fallback_packets),
                                    (1, 0),
                                    "{label} {s:?}"
                                );
                            }
                            for (i, r) in rays.iter().enumerate() {
                                let pre = q.ray(i);
                                let want = brute(&mesh, &pre);
                                let what = format!(
                                    "{label} {builder:?} {options:?} spread {spread} ray {i} {r:?}"
                                );
                                if any {
                                    let tfar = 6.0 + (i % 5) as f32;
                                    let hit = want.is_some_and(|w| w.0 < tfar);
                                    assert_eq!(q.t[i] == f32::NEG_INFINITY, hit, "any {what}");
                                } else {
                                    let t = want.map_or(f32::INFINITY, |w| w.0);
                                    assert_eq!(q.t[i].to_bits(), t.to_bits(), "{what}");
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}
