//! Packet traversal of the kd-tree, SIMD over eight rays (Wald, Slusallek, Benthin, Wagner
//! 2001; reference 5.1): the rays of a group walk the tree together, a child is entered when
//! one of them needs it, and leaves test a block against all eight at once
//! (`kernels::eight_rays`, bit for bit the single-ray kernel). The eight rays must agree on
//! which child of a split is nearer, so on the sign of each direction component, and the
//! triangle test needs one axis permutation: each such class of a group's rays is traced
//! as a group of its own, and rays of a class of fewer than three go ray by ray.

use std::arch::x86_64::*;
use std::mem::MaybeUninit;

use super::node::KdNode;
use super::traverse::{self, SPLIT_MARGIN};
use super::{lazy, KdTree, MAX_DEPTH};
use crate::accel::hit::ObjHit;
use crate::accel::kernels::eight_rays::{block_rays8, Translated};
use crate::accel::kernels::one_ray::Scalar;
use crate::accel::kernels::simd::{lane8, L8};
use crate::accel::kernels::LANES;
use crate::accel::packet::PacketQuery;
use crate::accel::packet_stats::PacketStats;
use crate::accel::widen::WIDEN_T;
use crate::geometry::TriangleMesh;
use crate::math::PERM;

/// Classes with fewer rays go ray by ray.
const GROUP_MIN: u32 = 3;

/// Closest hits of rays `first..q.len`.
///
/// # Safety
/// The CPU must support AVX2.
pub(super) unsafe fn closest(t: &KdTree, mesh: &TriangleMesh, q: &mut PacketQuery, first: usize) {
    run::<false>(t, mesh, q, first)
}

/// Occlusion of rays `first..q.len` (occluded rays get `t = -inf`).
///
/// # Safety
/// The CPU must support AVX2.
pub(super) unsafe fn any(t: &KdTree, mesh: &TriangleMesh, q: &mut PacketQuery, first: usize) {
    run::<true>(t, mesh, q, first)
}

/// A ray's class: its axis permutation and the signs of its direction; `None` for a ray
/// parallel to some axis (its planes are decided by the origin's side, ray by ray).
#[inline(always)]
fn class(q: &PacketQuery, i: usize) -> Option<u32> {
    if q.parallel[i] != 0 {
        return None;
    }
    let s = (q.inv_dir[0][i] < 0.0) as u32
        | ((q.inv_dir[1][i] < 0.0) as u32) << 1
        | ((q.inv_dir[2][i] < 0.0) as u32) << 2;
    Some((q.perm[i] as u32) << 3 | s)
}

#[target_feature(enable = "avx2")]
unsafe fn run<const ANY: bool>(t: &KdTree, mesh: &TriangleMesh, q: &mut PacketQuery, first: usize) {
    let mut stats = PacketStats::default();
    let groups = q.len.div_ceil(8);
    for g in first / 8..groups {
        let mut left = 0u32;
        for l in 0..8 {
            let i = 8 * g + l;
            if i >= first && i < q.len && q.active(i) {
                left |= 1 << l;
            }
        }
        while left != 0 {
            let lead = 8 * g + left.trailing_zeros() as usize;
            let Some(c) = class(q, lead) else {
                single::<ANY>(t, mesh, q, lead);
                left &= left - 1;
                continue;
            };
            let mut mask = 0u32;
            for l in 0..8 {
                if left & (1 << l) != 0 && class(q, 8 * g + l) == Some(c) {
                    mask |= 1 << l;
                }
            }
            left &= !mask;
            if mask.count_ones() < GROUP_MIN {
                stats.fallback_packets += 1;
                while mask != 0 {
                    single::<ANY>(t, mesh, q, 8 * g + mask.trailing_zeros() as usize);
                    mask &= mask - 1;
                }
                continue;
            }
            stats.packets += 1;
            let k = PERM[(c >> 3) as usize].map(|a| a as usize);
            group::<ANY>(t, mesh, q, g, mask, c & 7, k);
        }
    }
    q.stats.add(&stats);
}

/// Ray `i` alone, with the single-ray traversal.
#[inline(always)]
unsafe fn single<const ANY: bool>(t: &KdTree, mesh: &TriangleMesh, q: &mut PacketQuery, i: usize) {
    if ANY {
        q.occluded_alone(i, |r, tnear, tfar| traverse::any(t, mesh, r, tnear, tfar));
    } else {
        q.closest_alone(i, |r, tnear, h| traverse::closest(t, mesh, r, tnear, h));
    }
}

/// A far cell waiting on the group's stack: the rays that need it and their intervals.
#[derive(Clone, Copy)]
struct Entry {
    node: u32,
    mask: u32,
    tmin: __m256,
    tmax: __m256,
}

/// `x` widened by `m` of its magnitude: its lower and upper bounds.
#[inline(always)]
unsafe fn widened(x: __m256, m: __m256) -> (__m256, __m256) {
    let e = _mm256_mul_ps(_mm256_andnot_ps(_mm256_set1_ps(-0.0), x), m);
    (_mm256_sub_ps(x, e), _mm256_add_ps(x, e))
}

/// What a group's walk needs besides the tree: the group's rays and their class.
struct Group {
    g: usize,
    signs: u32,
    k: [usize; 3],
    org: [__m256; 3],
    inv: [__m256; 3],
}

/// The rays `mask` of group `g`, all of direction signs `signs` (bit per axis) and axis
/// permutation `k`, through the tree.
#[inline(always)]
unsafe fn group<const ANY: bool>(
    t: &KdTree,
    mesh: &TriangleMesh,
    q: &mut PacketQuery,
    g: usize,
    mask: u32,
    signs: u32,
    k: [usize; 3],
) {
    let gr = Group {
        g,
        signs,
        k,
        org: [0, 1, 2].map(|a| lane8(&q.org[a], g)),
        inv: [0, 1, 2].map(|a| lane8(&q.inv_dir[a], g)),
    };
    let margin = _mm256_set1_ps(SPLIT_MARGIN);
    // The root box, as the single-ray `enter` computes it lane by lane.
    let mut tmin = _mm256_loadu_ps(q.tnear.as_ptr().add(8 * g));
    let mut tmax = limit(q, g);
    let b = t.bounds;
    for a in 0..3 {
        let lo = _mm256_mul_ps(
            _mm256_sub_ps(_mm256_set1_ps(b.min[a]), gr.org[a]),
            gr.inv[a],
        );
        let hi = _mm256_mul_ps(
            _mm256_sub_ps(_mm256_set1_ps(b.max[a]), gr.org[a]),
            gr.inv[a],
        );
        let (near, far) = (_mm256_min_ps(lo, hi), _mm256_max_ps(lo, hi));
        // Operands in this order keep the interval where a margin is NaN (an overflow).
        tmin = _mm256_max_ps(widened(near, margin).0, tmin);
        tmax = _mm256_min_ps(widened(far, margin).1, tmax);
    }
    let active = mask & _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(tmin, tmax)) as u32;
    if active == 0 {
        return;
    }
    if t.lazy.is_empty() {
        walk::<ANY, false>(t, mesh, q, &gr, active, tmin, tmax);
    } else {
        walk::<ANY, true>(t, mesh, q, &gr, active, tmin, tmax);
    }
}

/// The group's far limit as box tests use it (`widen_t` lane by lane).
#[inline(always)]
unsafe fn limit(q: &PacketQuery, g: usize) -> __m256 {
    let tt = _mm256_loadu_ps(q.t.as_ptr().add(8 * g));
    _mm256_max_ps(
        _mm256_mul_ps(tt, _mm256_set1_ps(WIDEN_T)),
        _mm256_mul_ps(tt, _mm256_set1_ps(2.0 - WIDEN_T)),
    )
}

/// The group's rays `active`, with intervals `[tmin, tmax]` in the root cell of `t`,
/// through `t`; returns the rays found occluded (`ANY`). `LAZY`: `t` has lazy cells, whose
/// subtrees are walked the same way once built.
#[inline(always)]
unsafe fn walk<const ANY: bool, const LAZY: bool>(
    t: &KdTree,
    mesh: &TriangleMesh,
    q: &mut PacketQuery,
    gr: &Group,
    mut active: u32,
    mut tmin: __m256,
    mut tmax: __m256,
) -> u32 {
    let (g, signs, k) = (gr.g, gr.signs, gr.k);
    let margin = _mm256_set1_ps(SPLIT_MARGIN);
    let mask = active;
    let mut stack = [const { MaybeUninit::<Entry>::uninit() }; MAX_DEPTH];
    let mut sp = 0usize;
    let mut node = 0usize;
    let dummy = [[L8([0.0; 8]); 3]; 3] as Translated;
    // Rays done for good (occluded).
    let mut done = 0u32;
    loop {
        // Down to the nearest leaf any active ray reaches.
        let mut n = t.node(node);
        while !n.is_leaf() {
            let a = n.axis() & 3;
            let (o, i) = match a {
                0 => (gr.org[0], gr.inv[0]),
                1 => (gr.org[1], gr.inv[1]),
                _ => (gr.org[2], gr.inv[2]),
            };
            let ts = _mm256_mul_ps(_mm256_sub_ps(_mm256_set1_ps(n.split()), o), i);
            let (lo, hi) = widened(ts, margin);
            // NaN distances (overflow) need both children, as in the single-ray descent;
            // empty children are never needed.
            let side = ((signs >> a) & 1) as usize;
            let (near, far) = (n.below() + side, n.below() + 1 - side);
            let empty = n.empty_children();
            let full = |child: usize| 0u32.wrapping_sub(((empty >> child) & 1) ^ 1);
            let needs_near = active
                & full(side)
                & !(_mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(tmin, hi)) as u32);
            let needs_far = active
                & full(side ^ 1)
                & !(_mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(lo, tmax)) as u32);
            if needs_near == 0 {
                if needs_far == 0 {
                    n = KdNode::EMPTY;
                    break;
                }
                node = far;
                tmin = _mm256_max_ps(lo, tmin);
                active = needs_far;
            } else {
                if needs_far != 0 {
                    debug_assert!(sp < MAX_DEPTH);
                    // SAFETY: one push per level, and trees are at most `MAX_DEPTH` deep.
                    stack.get_unchecked_mut(sp).write(Entry {
                        node: far as u32,
                        mask: needs_far,
                        tmin: _mm256_max_ps(lo, tmin),
                        tmax,
                    });
                    sp += 1;
                }
                node = near;
                tmax = _mm256_min_ps(hi, tmax);
                active = needs_near;
            }
            n = t.node(node);
        }
        let mut hit = 0;
        if LAZY && n.is_lazy() {
            hit = match t.cell_tree(n.cell(), mesh) {
                Some(sub) => walk::<ANY, false>(sub, mesh, q, gr, active, tmin, tmax),
                None => {
                    // The cell's build failed: its triangles one by one, ray by ray.
                    let mut occluded = 0;
                    let mut m = active;
                    while m != 0 {
                        let l = m.trailing_zeros() as usize;
                        m &= m - 1;
                        let (i, ray) = (8 * g + l, q.ray(8 * g + l));
                        if ANY {
                            if lazy::cell_any(
                                t,
                                n.cell(),
                                mesh,
                                &ray,
                                q.tnear[i],
                                q.t[i],
                                &mut Scalar,
                            ) {
                                occluded |= 1 << l;
                            }
                        } else {
                            let mut h = ObjHit::miss(q.t[i]);
                            if lazy::cell_closest(
                                t,
                                n.cell(),
                                mesh,
                                &ray,
                                q.tnear[i],
                                &mut h,
                                &mut Scalar,
                            ) {
                                q.record(i, h.t, h.u, h.v, h.prim);
                            }
                        }
                    }
                    occluded
                }
            };
        } else {
            let mut count = n.triangles();
            for block in t.leaf_blocks(n) {
                let c = count.min(LANES);
                hit |= block_rays8::<ANY, false>(q, k, g, active & !hit, block, c, &dummy);
                count = count.saturating_sub(LANES);
                if ANY && active & !hit == 0 {
                    break;
                }
            }
        }
        if ANY && hit != 0 {
            done |= hit;
            for l in 0..8 {
                if hit & (1 << l) != 0 {
                    q.record(8 * g + l, f32::NEG_INFINITY, 0.0, 0.0, 0);
                }
            }
            if done == mask {
                return done;
            }
        }
        // The next cell some ray still needs: its entry before that ray's closest hit.
        let lim = limit(q, g);
        loop {
            if sp == 0 {
                return done;
            }
            sp -= 1;
            // SAFETY: entries below `sp` were written above.
            let e = stack.get_unchecked(sp).assume_init();
            let before = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(e.tmin, lim)) as u32;
            active = e.mask & !done & if ANY { 0xff } else { before };
            if active != 0 {
                node = e.node as usize;
                tmin = e.tmin;
                tmax = if ANY {
                    e.tmax
                } else {
                    _mm256_min_ps(e.tmax, lim)
                };
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::isa::avx2_or_skip;
    use crate::accel::kdtree::tests::{build_with, BUILDERS};
    use crate::accel::testing::{random_mesh, Rng};
    use crate::accel::Accel;
    use crate::math::{Ray, Vec3};

    /// Packets of every coherence, mixed signs and parallel rays included, agree with the
    /// single-ray traversal on every hit bit for bit, for closest hits and occlusion, on
    /// eager and lazy trees (cells first reached by a packet).
    #[test]
    fn packets_agree_with_single_rays() {
        if !avx2_or_skip("packets_agree_with_single_rays") {
            return;
        }
        let mesh = random_mesh(4000, 3);
        let mut rng = Rng(5);
        for (builder, lazy) in BUILDERS
            .map(|b| (b, false))
            .into_iter()
            .chain([(BUILDERS[1], true)])
        {
            let kd = build_with(&mesh, builder, lazy);
            let mut q = PacketQuery::new();
            for (round, spread) in [0.0f32, 0.02, 0.3, 2.0].into_iter().enumerate() {
                let eye = Vec3::new(-3.0, 2.0, 4.0);
                let base = (Vec3::new(5.0, 5.0, 5.0) - eye).normalize();
                let rays: Vec<Ray> = (0..200)
                    .map(|i| {
                        let mut d = base + (rng.vec() - 0.5) * spread;
                        if i % 37 == 0 {
                            d.y = 0.0;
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
                            q.t[i] = 6.0;
                        }
                        kd.occluded_packet(&mesh, &mut q, 0);
                    } else {
                        kd.intersect_packet(&mesh, &mut q, 0);
                    }
                    // Coherent rays from one eye go as groups (the one parallel ray aside).
                    let s = std::mem::take(&mut q.stats);
                    if round == 0 {
                        assert!(s.packets >= 24 && s.fallback_packets <= 6, "{s:?}");
                    }
                    for i in 0..rays.len() {
                        let pre = q.ray(i);
                        if any {
                            let hit = kd.occluded(&mesh, &pre, 0.0, 6.0);
                            assert_eq!(q.t[i] == f32::NEG_INFINITY, hit, "any ray {i}");
                        } else {
                            let mut h = ObjHit::miss(f32::INFINITY);
                            kd.intersect(&mesh, &pre, 0.0, &mut h);
                            assert_eq!(q.t[i].to_bits(), h.t.to_bits(), "ray {i} spread {spread}");
                            assert!(q.t[i] == f32::INFINITY || q.prim[i] == h.prim);
                        }
                    }
                }
            }
        }
    }
}
