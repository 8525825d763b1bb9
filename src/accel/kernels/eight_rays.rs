//! The watertight triangle test (`geometry::triangle`) of a block of triangles against eight
//! rays at once, SIMD over rays: the packet traversals' leaf test, for any engine whose leaves
//! hold `TriBlock`s. Per ray it performs the one-ray kernel's operations in the same order,
//! so packets and single rays give bit-identical hits.

use std::arch::x86_64::*;

use super::edge_bound::{beyond_range, uncertain_avx2};
use super::simd::{bits, lane8, L8};
use super::TriBlock;
use crate::accel::packet::PacketQuery;
use crate::geometry::intersect_exact;
use crate::math::Vec3;

/// A block's vertices minus a packet's common origin, in the permuted axes:
/// `[vertex][axis]`, eight triangles per entry.
pub(crate) type Translated = [[L8; 3]; 3];

/// Translates a block once for a packet with a common origin: the same subtraction each
/// lane of `block_rays8` would do, so the results are bit for bit the same.
#[inline(always)]
pub(crate) unsafe fn translate(k: [usize; 3], org: [f32; 3], b: &TriBlock, tv: &mut Translated) {
    for (vi, t) in tv.iter_mut().enumerate() {
        for (a, &ka) in k.iter().enumerate() {
            let o = _mm256_set1_ps(org[a]);
            let v = _mm256_sub_ps(_mm256_load_ps(b.v[vi][ka].as_ptr()), o);
            _mm256_store_ps(t[a].0.as_mut_ptr(), v);
        }
    }
}

/// Hits of the block's triangles for the rays `mask` of group `g`, as the watertight
/// test finds them (see `one_ray::woop8`, the same operations per lane). Closest
/// hits are written into `q`; for `ANY`, the mask of rays that hit something is returned
/// and their results are left to the caller.
#[inline(always)]
pub(crate) unsafe fn block_rays8<const ANY: bool, const CO: bool>(
    q: &mut PacketQuery,
    k: [usize; 3],
    g: usize,
    mask: u32,
    b: &TriBlock,
    count: usize,
    tv: &Translated,
) -> u32 {
    let [kx, ky, kz] = k;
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
        let inside_rays = _mm256_movemask_ps(inside) as u32 & !near_edge_rays;
        if inside_rays == 0 {
            continue;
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
        let tt = _mm256_mul_ps(_mm256_mul_ps(num, inv), sz);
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
        // Rays beyond single precision's range take the exact test here, after `ok` and
        // before the blend: only these rays' registers change.
        let too_big = beyond_range(inside_rays & !m, det_ok, num);
        if too_big != 0 {
            let tri = b.triangle(l);
            if ANY {
                any_hit |= exact_any(q, g, too_big, tri);
            } else {
                exact_closest(
                    q,
                    g,
                    too_big,
                    tri,
                    b.prim[l],
                    [&mut t, &mut u_out, &mut v_out],
                    &mut prim,
                );
            }
        }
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
