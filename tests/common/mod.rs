//! Shared by the integration tests: locating the real meshes, a thin safe wrapper over the C
//! ABI, ray generators and an independent brute-force reference.
#![allow(dead_code)]

use std::ffi::CStr;
use std::path::PathBuf;

use rtanim::ffi::*;
use rtanim::io::{load_off, MeshData};

/// Directory of the shared meshes: `RTANIM_SCENES`, default `../shared/scenes`. A missing mesh
/// fails the test (never a silent skip): the README's test command fetches them.
pub fn scene_path(name: &str) -> PathBuf {
    let dir = std::env::var_os("RTANIM_SCENES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/scenes"));
    let p = dir.join(name);
    assert!(
        p.is_file(),
        "mesh {} not found: run the README's test command (`make test`), which fetches the shared meshes, \
         or set RTANIM_SCENES to a directory holding them",
        p.display()
    );
    p
}

pub fn load_mesh(name: &str) -> MeshData {
    load_off(scene_path(name)).unwrap_or_else(|e| panic!("{e}"))
}

#[allow(unused_imports)]
pub use rtanim::geometry::shapes::torus;

pub fn bounds(v: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in v {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// Deterministic generator (splitmix64).
pub struct Rng(pub u64);
impl Rng {
    pub fn u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn f32(&mut self) -> f32 {
        (self.u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f32()
    }
}

pub fn ray(o: [f32; 3], d: [f32; 3], tnear: f32, tfar: f32) -> RtaRay {
    RtaRay {
        org_x: o[0],
        org_y: o[1],
        org_z: o[2],
        tnear,
        dir_x: d[0],
        dir_y: d[1],
        dir_z: d[2],
        tfar,
    }
}

/// Random rays from a sphere around the box toward random points inside it, with unnormalized
/// directions of random length (t is in units of the direction as given).
pub fn random_rays(lo: [f32; 3], hi: [f32; 3], n: usize, seed: u64) -> Vec<RtaRay> {
    let mut rng = Rng(seed);
    let c: Vec<f32> = (0..3).map(|k| 0.5 * (lo[k] + hi[k])).collect();
    let r = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f32, f32::max) * 1.5;
    (0..n)
        .map(|_| {
            let (z, phi) = (rng.range(-1.0, 1.0), rng.range(0.0, std::f32::consts::TAU));
            let s = (1.0 - z * z).sqrt();
            let o = [
                c[0] + r * s * phi.cos(),
                c[1] + r * s * phi.sin(),
                c[2] + r * z,
            ];
            let target: Vec<f32> = (0..3).map(|k| rng.range(lo[k], hi[k])).collect();
            let len = rng.range(0.2, 3.0);
            let d = [
                (target[0] - o[0]) * len,
                (target[1] - o[1]) * len,
                (target[2] - o[2]) * len,
            ];
            ray(o, d, 0.0, f32::INFINITY)
        })
        .collect()
}

/// Rays the watertight test finds awkward, `n` of each kind, toward random points of the box:
/// directions with two or three components of equal magnitude (ties in its choice of axis),
/// along the box's diagonals as well; intervals starting before the origin (`tnear < 0`) and
/// lying wholly behind it, from origins placed past the target so the mesh is behind them;
/// and origins 1e4 box sizes away (the triangles a few ulps of their distance across).
pub fn awkward_rays(lo: [f32; 3], hi: [f32; 3], n: usize, seed: u64) -> Vec<RtaRay> {
    let mut rng = Rng(seed);
    let size = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f32, f32::max);
    let mut rays = Vec::with_capacity(4 * n);
    let point = |rng: &mut Rng| -> [f32; 3] { std::array::from_fn(|k| rng.range(lo[k], hi[k])) };
    for i in 0..n {
        // Tied: a target, a direction of equal magnitudes with signs from `i`, the origin
        // two box sizes back along it.
        let p = point(&mut rng);
        let m = rng.range(0.5, 2.0);
        let mut d = [m, m, m].map(|x| x * size);
        for (k, dk) in d.iter_mut().enumerate() {
            if (i >> k) & 1 == 1 {
                *dk = -*dk;
            }
        }
        if i % 4 == 3 {
            d[i % 3] *= rng.range(0.1, 0.9); // two tied, one smaller
        }
        let o: [f32; 3] = std::array::from_fn(|k| p[k] - 2.0 * d[k]);
        rays.push(ray(o, d, 0.0, f32::INFINITY));
        // Behind: from past the target, looking away, the interval before the origin; and
        // starting before it but running on.
        let p = point(&mut rng);
        let away: [f32; 3] = std::array::from_fn(|_| rng.range(-1.0, 1.0));
        let o: [f32; 3] = std::array::from_fn(|k| p[k] + 1.5 * size * away[k]);
        let d: [f32; 3] = std::array::from_fn(|k| o[k] - p[k]);
        rays.push(ray(o, d, -3.0, -0.01));
        rays.push(ray(o, d, f32::NEG_INFINITY, 0.5));
        // Far: 1e4 box sizes out, toward the target.
        let p = point(&mut rng);
        let dir: [f32; 3] = std::array::from_fn(|_| rng.range(-1.0, 1.0));
        let o: [f32; 3] = std::array::from_fn(|k| p[k] + 1e4 * size * dir[k]);
        let d: [f32; 3] = std::array::from_fn(|k| p[k] - o[k]);
        rays.push(ray(o, d, 0.0, f32::INFINITY));
    }
    rays
}

/// Pinhole camera rays (`w` x `h`) looking at the box centre from the front-right.
pub fn camera_rays(lo: [f32; 3], hi: [f32; 3], w: usize, h: usize) -> Vec<RtaRay> {
    let c = [
        0.5 * (lo[0] + hi[0]),
        0.5 * (lo[1] + hi[1]),
        0.5 * (lo[2] + hi[2]),
    ];
    let size = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f32, f32::max);
    let eye = [c[0] + 0.6 * size, c[1] + 0.3 * size, c[2] + 1.6 * size];
    let fwd = norm(sub(c, eye));
    let right = norm(cross(fwd, [0.0, 1.0, 0.0]));
    let up = cross(right, fwd);
    let mut rays = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let (sx, sy) = (
                (x as f32 + 0.5) / w as f32 - 0.5,
                0.5 - (y as f32 + 0.5) / h as f32,
            );
            let d: Vec<f32> = (0..3)
                .map(|k| fwd[k] + 0.8 * (sx * right[k] + sy * up[k]))
                .collect();
            rays.push(ray(eye, [d[0], d[1], d[2]], 0.0, f32::INFINITY));
        }
    }
    rays
}

pub fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
pub fn norm(a: [f32; 3]) -> [f32; 3] {
    let l = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    [a[0] / l, a[1] / l, a[2] / l]
}

/// Applies a 3x4 row-major matrix to a point.
pub fn xform(m: &[f32; 12], p: [f32; 3]) -> [f32; 3] {
    let r = |i: usize| m[4 * i] * p[0] + m[4 * i + 1] * p[1] + m[4 * i + 2] * p[2] + m[4 * i + 3];
    [r(0), r(1), r(2)]
}

// ----- independent reference ----------------------------------------------------------------

/// Reference hit: Moller-Trumbore in double precision over every triangle.
#[derive(Clone, Copy, Debug)]
pub struct RefHit {
    pub t: f64,
    pub u: f64,
    pub v: f64,
    pub prim: u32,
    /// Smallest barycentric coordinate: how far inside its triangle the hit lies.
    pub margin: f64,
}

/// Moller-Trumbore without the inside test: `(t, u, v, margin)` where `margin` is the smallest
/// barycentric (negative outside the triangle), or None for a ray parallel to the plane.
fn mt(o: [f64; 3], d: [f64; 3], t: [[f64; 3]; 3]) -> Option<(f64, f64, f64, f64)> {
    let s3 = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let cr = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let (e1, e2) = (s3(t[1], t[0]), s3(t[2], t[0]));
    let p = cr(d, e2);
    let det = dot(e1, p);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv = 1.0 / det;
    let s = s3(o, t[0]);
    let u = dot(s, p) * inv;
    let q = cr(s, e1);
    let v = dot(d, q) * inv;
    Some((dot(e2, q) * inv, u, v, u.min(v).min(1.0 - u - v)))
}

/// World-space triangles (f64) of a mesh placed with a 3x4 matrix.
pub fn world_triangles(mesh: &MeshData, m: &[f32; 12]) -> Vec<[[f64; 3]; 3]> {
    let w = |p: [f32; 3]| {
        let q = [p[0] as f64, p[1] as f64, p[2] as f64];
        let r = |i: usize| {
            m[4 * i] as f64 * q[0]
                + m[4 * i + 1] as f64 * q[1]
                + m[4 * i + 2] as f64 * q[2]
                + m[4 * i + 3] as f64
        };
        [r(0), r(1), r(2)]
    };
    mesh.triangles
        .iter()
        .map(|t| {
            [
                w(mesh.vertices[t[0] as usize]),
                w(mesh.vertices[t[1] as usize]),
                w(mesh.vertices[t[2] as usize]),
            ]
        })
        .collect()
}

/// Reference triangles: world-space vertices, primitive id, instance id.
pub type RefTri = ([[f64; 3]; 3], u32, u32);

/// Closest reference hit among `tris` whose barycentric margin is at least `-slack`.
pub fn brute_closest_with(tris: &[RefTri], r: &RtaRay, slack: f64) -> Option<(RefHit, u32)> {
    brute_closest_by(tris, r, |_| slack)
}

/// Closest reference hit allowing each triangle its `edge_tolerance`.
pub fn brute_closest_tolerant(tris: &[RefTri], r: &RtaRay) -> Option<(RefHit, u32)> {
    brute_closest_by(tris, r, |t| edge_tolerance(t, r))
}

fn brute_closest_by(
    tris: &[RefTri],
    r: &RtaRay,
    slack: impl Fn([[f64; 3]; 3]) -> f64,
) -> Option<(RefHit, u32)> {
    let o = [r.org_x as f64, r.org_y as f64, r.org_z as f64];
    let d = [r.dir_x as f64, r.dir_y as f64, r.dir_z as f64];
    let mut best: Option<(RefHit, u32)> = None;
    for (tri, prim, inst) in tris {
        if let Some((t, u, v, margin)) = mt(o, d, *tri) {
            if t > r.tnear as f64
                && t < r.tfar as f64
                && best.is_none_or(|b| t < b.0.t)
                && margin >= -slack(*tri)
            {
                best = Some((
                    RefHit {
                        t,
                        u,
                        v,
                        prim: *prim,
                        margin,
                    },
                    *inst,
                ));
            }
        }
    }
    best
}

pub fn brute_closest(tris: &[RefTri], r: &RtaRay) -> Option<(RefHit, u32)> {
    brute_closest_with(tris, r, 0.0)
}

/// Barycentric margin of the ray on one triangle (negative outside).
pub fn margin_on(tri: [[f64; 3]; 3], r: &RtaRay) -> f64 {
    let o = [r.org_x as f64, r.org_y as f64, r.org_z as f64];
    let d = [r.dir_x as f64, r.dir_y as f64, r.dir_z as f64];
    mt(o, d, tri).map_or(f64::NEG_INFINITY, |x| x.3)
}

/// Outcome of comparing library hits with the reference.
#[derive(Debug, Default)]
pub struct Agreement {
    pub rays: usize,
    pub hits: usize,
    /// Same primitive, or equal distance (ties between triangles).
    pub exact: usize,
    /// Disagreements explained by a hit within `EDGE` (barycentric) of a triangle edge, where
    /// single and double precision may legitimately decide differently.
    pub edge: usize,
}

pub const EDGE: f64 = 1e-5;

/// How many times the first-order error estimate (`conditioning`) the tolerances allow. The
/// measured worst ratio of barycentric error to the estimate was about 0.9 over 8M rays on
/// jittered triangle soups (random directions, many grazing).
const PRECISION_FACTOR: f64 = 8.0;

/// First-order error of a single-precision hit on `tri`, in barycentrics. A float kernel
/// answers exactly for inputs moved by a few ulps of the largest coordinate S in play (ray
/// origin, vertices); such a move shifts the hit point within the plane by about eps*S/cos,
/// where cos is between the ray and the normal, which is eps*S/(h cos) in barycentrics, h
/// the triangle's smallest height. Grazing rays and slivers are ill-conditioned: no
/// single-precision kernel decides them more exactly, so a fixed tolerance fails on them
/// (rarely, but surely over long stress runs).
pub fn conditioning(tri: [[f64; 3]; 3], r: &RtaRay) -> f64 {
    let (h, n) = height_and_normal(tri);
    let d = [r.dir_x as f64, r.dir_y as f64, r.dir_z as f64];
    let cos = (n[0] * d[0] + n[1] * d[1] + n[2] * d[2]).abs() / (len(n) * len(d));
    f32::EPSILON as f64 * magnitude(tri, r) / (h * cos)
}

/// The largest coordinate in play: of the ray origin and the triangle's vertices.
fn magnitude(tri: [[f64; 3]; 3], r: &RtaRay) -> f64 {
    let o = [r.org_x as f64, r.org_y as f64, r.org_z as f64];
    tri.iter()
        .chain([&o])
        .flatten()
        .fold(0.0f64, |m, c| m.max(c.abs()))
}

/// Smallest height of a triangle (twice its area over its longest edge) and its normal.
fn height_and_normal(tri: [[f64; 3]; 3]) -> (f64, [f64; 3]) {
    let sub = |a: [f64; 3], b: [f64; 3]| [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let (e1, e2, e3) = (
        sub(tri[0], tri[1]),
        sub(tri[0], tri[2]),
        sub(tri[1], tri[2]),
    );
    let n = [
        e1[1] * e2[2] - e1[2] * e2[1],
        e1[2] * e2[0] - e1[0] * e2[2],
        e1[0] * e2[1] - e1[1] * e2[0],
    ];
    (len(n) / len(e1).max(len(e2)).max(len(e3)), n)
}

fn len(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// The most `edge_tolerance` allows, whatever the conditioning: a quarter of the triangle's
/// height. Uncapped, a grazing ray or a sliver (conditioning without bound) would let
/// `compare` accept any answer: a miss of a ray through the middle of the triangle, a hit
/// anywhere in its plane, any barycentrics. Below a third (the margin of the centroid) a miss
/// of the middle third still fails. Rays whose tolerance this caps (`beyond_tolerance_cap`)
/// may be decided by rounding beyond what `compare` accepts: a test that traces such rays
/// leaves them out of the comparison explicitly.
pub const MAX_EDGE_TOLERANCE: f64 = 0.25;

/// The most `compare` lets a hit's `t` be off beyond its relative 1e-4, as a distance along
/// the ray: this fraction of the largest coordinate in play.
pub const MAX_T_SHIFT: f64 = 1e-3;

/// Barycentric tolerance at an edge of `tri`: `EDGE`, or more for ill-conditioned cases, up to
/// `MAX_EDGE_TOLERANCE`.
pub fn edge_tolerance(tri: [[f64; 3]; 3], r: &RtaRay) -> f64 {
    EDGE.max((PRECISION_FACTOR * conditioning(tri, r)).min(MAX_EDGE_TOLERANCE))
}

/// Whether `r` meets a triangle of `tris` within its interval, or passes within that
/// triangle's conditioning-based tolerance of it, where that tolerance exceeds
/// `MAX_EDGE_TOLERANCE`: rounding may then decide beyond what `compare` accepts (a triangle a
/// few ulps of the coordinates across, met through a single-precision instance transform, say).
pub fn beyond_tolerance_cap(tris: &[RefTri], r: &RtaRay) -> bool {
    let o = [r.org_x as f64, r.org_y as f64, r.org_z as f64];
    let d = [r.dir_x as f64, r.dir_y as f64, r.dir_z as f64];
    tris.iter().any(|(tri, _, _)| {
        let tol = PRECISION_FACTOR * conditioning(*tri, r);
        tol > MAX_EDGE_TOLERANCE
            && mt(o, d, *tri).is_some_and(|(t, _, _, margin)| {
                t > r.tnear as f64 && t < r.tfar as f64 && margin > -tol
            })
    })
}

/// Compares `hits` with the brute force over `tris`: same primitive (then also the same `t`,
/// barycentrics and normal), or the same `t` to 1e-4 relative where triangles tie. Any other
/// disagreement must sit within `edge_tolerance` of a triangle edge (`EDGE`, more for
/// ill-conditioned rays, never more than `MAX_EDGE_TOLERANCE`), where single and double
/// precision may decide differently, and such cases may not exceed 0.1% of the rays. On the
/// same primitive, barycentrics may be off by that tolerance (at least 1e-3), and `t` by 1e-4
/// relative or by the tolerance's distance in the plane, taken along the ray, up to
/// `MAX_T_SHIFT` of the coordinates.
pub fn compare(label: &str, tris: &[RefTri], rays: &[RtaRay], hits: &[RtaHit]) -> Agreement {
    let mut a = Agreement {
        rays: rays.len(),
        ..Default::default()
    };
    let tri_of = |prim: u32, inst: u32| {
        tris.iter()
            .find(|t| t.1 == prim && t.2 == inst)
            .map(|t| t.0)
    };
    for (i, (r, h)) in rays.iter().zip(hits).enumerate() {
        let want = brute_closest(tris, r);
        let got = (h.instance_id != RTA_INVALID_ID).then_some(h);
        if let Some(g) = got {
            a.hits += 1;
            let n = (g.ng_x * g.ng_x + g.ng_y * g.ng_y + g.ng_z * g.ng_z).sqrt();
            assert!(
                (n - 1.0).abs() < 1e-3,
                "{label}: ray {i} normal not unit ({n})"
            );
            assert!(
                g.t > r.tnear && g.t < r.tfar,
                "{label}: ray {i} hit outside its interval"
            );
        } else {
            assert!(
                h.t == f32::INFINITY
                    && h.prim_id == RTA_INVALID_ID
                    && h.object_id == RTA_INVALID_ID,
                "{label}: ray {i} miss record"
            );
        }
        match (want, got) {
            (None, None) => a.exact += 1,
            (Some((w, wi)), Some(g)) => {
                let rel = (w.t - g.t as f64).abs() / w.t.abs().max(1e-30);
                let wtri = tri_of(w.prim, wi).expect("reference triangle");
                let tol = edge_tolerance(wtri, r);
                if w.prim == g.prim_id && wi == g.instance_id {
                    // In t: 1e-4 relative, or the in-plane error (barycentric error x height)
                    // as a distance along the ray, up to `MAX_T_SHIFT` of the coordinates.
                    let d = len([r.dir_x as f64, r.dir_y as f64, r.dir_z as f64]);
                    let shift =
                        (tol * height_and_normal(wtri).0).min(MAX_T_SHIFT * magnitude(wtri, r));
                    assert!(
                        (w.t - g.t as f64).abs() <= (1e-4 * w.t.abs()).max(shift / d),
                        "{label}: ray {i} same prim but t {} vs reference {}",
                        g.t,
                        w.t
                    );
                    assert!(
                        (w.u - g.u as f64).abs() < 1e-3f64.max(tol)
                            && (w.v - g.v as f64).abs() < 1e-3f64.max(tol),
                        "{label}: ray {i} barycentrics ({}, {}) vs reference ({}, {})",
                        g.u,
                        g.v,
                        w.u,
                        w.v
                    );
                    let t = tri_of(g.prim_id, g.instance_id).unwrap();
                    let e1 = [t[1][0] - t[0][0], t[1][1] - t[0][1], t[1][2] - t[0][2]];
                    let e2 = [t[2][0] - t[0][0], t[2][1] - t[0][1], t[2][2] - t[0][2]];
                    let nr = [
                        e1[1] * e2[2] - e1[2] * e2[1],
                        e1[2] * e2[0] - e1[0] * e2[2],
                        e1[0] * e2[1] - e1[1] * e2[0],
                    ];
                    let len = (nr[0] * nr[0] + nr[1] * nr[1] + nr[2] * nr[2]).sqrt();
                    let dot =
                        (nr[0] * g.ng_x as f64 + nr[1] * g.ng_y as f64 + nr[2] * g.ng_z as f64)
                            / len;
                    assert!(
                        dot > 0.999,
                        "{label}: ray {i} normal off the reference by acos({dot})"
                    );
                    a.exact += 1;
                } else if rel <= 1e-4 {
                    a.exact += 1;
                } else {
                    let gtri = tri_of(g.prim_id, g.instance_id);
                    let g_margin = gtri.map_or(f64::NEG_INFINITY, |t| margin_on(t, r));
                    let g_tol = gtri.map_or(EDGE, |t| edge_tolerance(t, r));
                    assert!(
                        w.margin < tol || g_margin.abs() < g_tol,
                        "{label}: ray {i} hit prim {} inst {} at t={} but reference says prim {} inst {wi} at t={}",
                        g.prim_id,
                        g.instance_id,
                        g.t,
                        w.prim,
                        w.t
                    );
                    a.edge += 1;
                }
            }
            (Some((w, wi)), None) => {
                let tol = tri_of(w.prim, wi).map_or(EDGE, |t| edge_tolerance(t, r));
                assert!(
                    w.margin < tol,
                    "{label}: ray {i} missed; reference hits prim {} inst {wi} at t={} (margin {})",
                    w.prim,
                    w.t,
                    w.margin
                );
                a.edge += 1;
            }
            (None, Some(g)) => {
                let gtri = tri_of(g.prim_id, g.instance_id);
                let m = gtri.map_or(f64::NEG_INFINITY, |t| margin_on(t, r));
                let tol = gtri.map_or(EDGE, |t| edge_tolerance(t, r));
                assert!(
                    m > -tol,
                    "{label}: ray {i} hit prim {} inst {} at t={} but reference misses (margin {m}, tolerance {tol})",
                    g.prim_id,
                    g.instance_id,
                    g.t
                );
                a.edge += 1;
            }
        }
    }
    assert!(
        a.edge * 1000 <= a.rays.max(1000),
        "{label}: {} near-edge disagreements in {} rays exceed 0.1%",
        a.edge,
        a.rays
    );
    a
}

/// Checks occlusion answers against the reference: a ray the reference finds blocked well
/// inside a triangle must be occluded; a ray reported occluded must have a reference hit at
/// least within `EDGE` of a triangle.
pub fn compare_occlusion(label: &str, tris: &[RefTri], rays: &[RtaRay], occ: &[u8]) -> usize {
    let mut edge = 0;
    for (i, (r, &o)) in rays.iter().zip(occ).enumerate() {
        assert!(o <= 1, "{label}: ray {i} occlusion value {o}");
        let strict = brute_closest(tris, r);
        match (strict.is_some(), o == 1) {
            (true, true) | (false, false) => {}
            (true, false) => {
                let (w, wi) = strict.unwrap();
                let tri = tris.iter().find(|t| t.1 == w.prim && t.2 == wi).unwrap().0;
                assert!(
                    w.margin < edge_tolerance(tri, r),
                    "{label}: ray {i} not occluded, but prim {} blocks it at t={}",
                    w.prim,
                    w.t
                );
                edge += 1;
            }
            (false, true) => {
                assert!(
                    brute_closest_tolerant(tris, r).is_some(),
                    "{label}: ray {i} occluded by nothing the reference sees"
                );
                edge += 1;
            }
        }
    }
    assert!(
        edge * 1000 <= rays.len().max(1000),
        "{label}: {edge} near-edge occlusion disagreements"
    );
    edge
}

// ----- a thin safe wrapper over the C ABI ---------------------------------------------------

/// Owns a context, as a C host would: through the raw pointer the entry points take.
pub struct Ctx(pub *mut RtaContext);

// A raw pointer is never `Send` or `Sync` by itself, whatever it points to, so the wrapper
// needs these to be shared with tracing threads. They claim no more than the library checks
// at compile time for the context itself (asserted again here, so they cannot outlive it):
// every entry point may be called from any thread.
unsafe impl Send for Ctx {}
unsafe impl Sync for Ctx {}
const _: fn() = || {
    fn check<T: Send + Sync>() {}
    check::<RtaContext>();
};

pub fn last_error(ctx: *const RtaContext) -> String {
    unsafe { CStr::from_ptr(rta_last_error(ctx)) }
        .to_string_lossy()
        .into_owned()
}

impl Ctx {
    pub fn new(threads: u32) -> Self {
        let c = rta_context_new(threads);
        assert!(
            !c.is_null(),
            "rta_context_new: {}",
            last_error(std::ptr::null())
        );
        Ctx(c)
    }

    pub fn ok(&self, s: RtaStatus, what: &str) {
        assert_eq!(s, RtaStatus::RTA_OK, "{what}: {}", last_error(self.0));
    }

    pub fn add_mesh(&self, accel: RtaAccel, motion: RtaMotion, mesh: &MeshData) -> RtaObjectId {
        self.add_mesh_built(accel, motion, RTA_BUILD_DEFAULT, mesh)
    }

    /// As `add_mesh`, with the builder chosen while the object is open.
    pub fn add_mesh_built(
        &self,
        accel: RtaAccel,
        motion: RtaMotion,
        build: RtaBuild,
        mesh: &MeshData,
    ) -> RtaObjectId {
        self.add_mesh_with(accel, motion, build, false, mesh)
    }

    /// As `add_mesh_built`, built lazily when `lazy`.
    pub fn add_mesh_with(
        &self,
        accel: RtaAccel,
        motion: RtaMotion,
        build: RtaBuild,
        lazy: bool,
        mesh: &MeshData,
    ) -> RtaObjectId {
        let mut id = RTA_INVALID_ID;
        unsafe {
            self.ok(
                rta_begin_object(self.0, accel, motion, &mut id),
                "begin_object",
            );
            self.ok(rta_object_set_build(self.0, id, build), "object_set_build");
            self.ok(
                rta_object_set_lazy_build(self.0, id, lazy as u32),
                "object_set_lazy_build",
            );
            self.ok(
                rta_push_triangles(
                    self.0,
                    mesh.vertices.as_ptr() as *const f32,
                    mesh.vertices.len() as u32,
                    mesh.triangles.as_ptr() as *const u32,
                    mesh.triangles.len() as u32,
                ),
                "push_triangles",
            );
            self.ok(rta_end_object(self.0), "end_object");
        }
        id
    }

    pub fn instantiate(&self, obj: RtaObjectId, m: &[f32; 12]) -> RtaInstanceId {
        let mut id = RTA_INVALID_ID;
        unsafe {
            self.ok(rta_load_matrix(self.0, m.as_ptr()), "load_matrix");
            self.ok(rta_instantiate(self.0, obj, &mut id), "instantiate");
        }
        id
    }

    pub fn end_frame(&self) {
        self.ok(unsafe { rta_end_frame(self.0) }, "end_frame");
    }

    pub fn trace(&self, rays: &[RtaRay]) -> Vec<RtaHit> {
        self.trace_with(rays, 0)
    }

    /// `rta_trace` with `flags` (e.g. `RTA_TRACE_COHERENT`).
    pub fn trace_with(&self, rays: &[RtaRay], flags: u32) -> Vec<RtaHit> {
        self.trace_masked(rays, flags, None)
    }

    /// `rta_trace_masked` with `mask`, or `rta_trace` for `None`.
    pub fn trace_masked(&self, rays: &[RtaRay], flags: u32, mask: Option<u32>) -> Vec<RtaHit> {
        let mut hits = vec![miss_hit(); rays.len()];
        let (r, h, n) = (rays.as_ptr(), hits.as_mut_ptr(), rays.len());
        self.ok(
            unsafe {
                match mask {
                    None => rta_trace(self.0, r, h, n, flags),
                    Some(m) => rta_trace_masked(self.0, r, h, n, flags, m),
                }
            },
            "trace",
        );
        hits
    }

    pub fn occluded(&self, rays: &[RtaRay]) -> Vec<u8> {
        self.occluded_with(rays, 0)
    }

    pub fn occluded_with(&self, rays: &[RtaRay], flags: u32) -> Vec<u8> {
        self.occluded_masked(rays, flags, None)
    }

    /// `rta_occluded_masked` with `mask`, or `rta_occluded` for `None`.
    pub fn occluded_masked(&self, rays: &[RtaRay], flags: u32, mask: Option<u32>) -> Vec<u8> {
        let mut out = vec![2u8; rays.len()];
        let (r, o, n) = (rays.as_ptr(), out.as_mut_ptr(), rays.len());
        self.ok(
            unsafe {
                match mask {
                    None => rta_occluded(self.0, r, o, n, flags),
                    Some(m) => rta_occluded_masked(self.0, r, o, n, flags, m),
                }
            },
            "occluded",
        );
        out
    }

    /// Traces `rays` in packets of `size` through `rta_trace_packet`.
    pub fn trace_packets(&self, rays: &[RtaRay], size: usize) -> Vec<RtaHit> {
        self.trace_packets_masked(rays, size, None)
    }

    /// `trace_packets` through `rta_trace_packet_masked` with `mask` (`None`: the plain call).
    pub fn trace_packets_masked(
        &self,
        rays: &[RtaRay],
        size: usize,
        mask: Option<u32>,
    ) -> Vec<RtaHit> {
        let mut out = Vec::with_capacity(rays.len());
        for chunk in rays.chunks(size) {
            let p = packet(chunk);
            let mut ph: Box<RtaPacketHit> = Box::new(unsafe { std::mem::zeroed() });
            self.ok(
                unsafe {
                    match mask {
                        None => rta_trace_packet(self.0, &*p, &mut *ph),
                        Some(m) => rta_trace_packet_masked(self.0, &*p, &mut *ph, m),
                    }
                },
                "trace_packet",
            );
            for i in 0..chunk.len() {
                out.push(RtaHit {
                    t: ph.t[i],
                    u: ph.u[i],
                    v: ph.v[i],
                    ng_x: ph.ng_x[i],
                    ng_y: ph.ng_y[i],
                    ng_z: ph.ng_z[i],
                    prim_id: ph.prim_id[i],
                    object_id: ph.object_id[i],
                    instance_id: ph.instance_id[i],
                });
            }
        }
        out
    }

    pub fn occluded_packets(&self, rays: &[RtaRay], size: usize) -> Vec<u8> {
        self.occluded_packets_masked(rays, size, None)
    }

    /// `occluded_packets` through `rta_occluded_packet_masked` with `mask` (`None`: plain).
    pub fn occluded_packets_masked(
        &self,
        rays: &[RtaRay],
        size: usize,
        mask: Option<u32>,
    ) -> Vec<u8> {
        let mut out = Vec::with_capacity(rays.len());
        for chunk in rays.chunks(size) {
            let p = packet(chunk);
            let mut occ = [2u8; RTA_PACKET_MAX];
            self.ok(
                unsafe {
                    match mask {
                        None => rta_occluded_packet(self.0, &*p, occ.as_mut_ptr()),
                        Some(m) => rta_occluded_packet_masked(self.0, &*p, occ.as_mut_ptr(), m),
                    }
                },
                "occluded_packet",
            );
            out.extend_from_slice(&occ[..chunk.len()]);
        }
        out
    }
}

impl Drop for Ctx {
    fn drop(&mut self) {
        unsafe { rta_context_free(self.0) };
    }
}

pub fn miss_hit() -> RtaHit {
    RtaHit {
        t: -1.0,
        u: -1.0,
        v: -1.0,
        ng_x: 0.0,
        ng_y: 0.0,
        ng_z: 0.0,
        prim_id: 0,
        object_id: 0,
        instance_id: 0,
    }
}

pub fn packet(rays: &[RtaRay]) -> Box<RtaPacket> {
    assert!(!rays.is_empty() && rays.len() <= RTA_PACKET_MAX);
    let mut p: Box<RtaPacket> = Box::new(unsafe { std::mem::zeroed() });
    fill_packet(&mut p, rays);
    p
}

/// Writes `rays` (at most `RTA_PACKET_MAX`) into `p` and sets its count; allocates nothing.
pub fn fill_packet(p: &mut RtaPacket, rays: &[RtaRay]) {
    p.count = rays.len() as u32;
    for (i, r) in rays.iter().enumerate() {
        p.org_x[i] = r.org_x;
        p.org_y[i] = r.org_y;
        p.org_z[i] = r.org_z;
        p.dir_x[i] = r.dir_x;
        p.dir_y[i] = r.dir_y;
        p.dir_z[i] = r.dir_z;
        p.tnear[i] = r.tnear;
        p.tfar[i] = r.tfar;
    }
}

pub const IDENTITY: [f32; 12] = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0];

// ----- every way of tracing, against the reference ---------------------------------------

/// Traces `rays` every way the C API offers and checks each against the reference.
pub fn check_all_paths(label: &str, ctx: &Ctx, tris: &[RefTri], rays: &[RtaRay]) {
    check_all_paths_masked(label, ctx, tris, rays, None);
}

/// `check_all_paths` for rays of mask `mask` (through the `_masked` calls; `None`: the plain
/// ones); `tris` holds the triangles such rays can see.
pub fn check_all_paths_masked(
    label: &str,
    ctx: &Ctx,
    tris: &[RefTri],
    rays: &[RtaRay],
    mask: Option<u32>,
) {
    let single = ctx.trace_masked(rays, 0, mask);
    let a = compare(&format!("{label}: rta_trace"), tris, rays, &single);
    assert!(
        a.hits * 10 >= rays.len(),
        "{label}: only {} of {} rays hit; the test would mean little",
        a.hits,
        rays.len()
    );
    let coherent = ctx.trace_masked(rays, RTA_TRACE_COHERENT, mask);
    let grouped = [
        (64, ctx.trace_packets_masked(rays, 64, mask)),
        (256, ctx.trace_packets_masked(rays, 256, mask)),
    ];
    for (size, packed) in grouped.into_iter().chain([(0, coherent)]) {
        let what = if size == 0 {
            "rta_trace with RTA_TRACE_COHERENT".to_string()
        } else {
            format!("rta_trace_packet x{size}")
        };
        compare(&format!("{label}: {what}"), tris, rays, &packed);
        // The closest distance is the minimum over all triangles the ray hits, whatever the
        // traversal order, so it must agree bit for bit (the primitive only differs on exact ties).
        for (i, (s, p)) in single.iter().zip(&packed).enumerate() {
            assert_eq!(
                s.t.to_bits(),
                p.t.to_bits(),
                "{label}: ray {i} packet t {} vs single {}",
                p.t,
                s.t
            );
            assert!(s.prim_id == p.prim_id || s.t == p.t);
        }
    }
    // Shadow rays: cut each ray before or after its closest hit.
    let cut: Vec<RtaRay> = rays
        .iter()
        .zip(&single)
        .enumerate()
        .map(|(i, (r, h))| {
            let mut r = *r;
            if h.t.is_finite() {
                r.tfar = h.t * [0.5, 0.9, 1.1, 2.0][i % 4];
            }
            r
        })
        .collect();
    let occ = ctx.occluded_masked(&cut, 0, mask);
    compare_occlusion(&format!("{label}: rta_occluded"), tris, &cut, &occ);
    for size in [64, 256] {
        let occ_p = ctx.occluded_packets_masked(&cut, size, mask);
        assert_eq!(
            occ, occ_p,
            "{label}: rta_occluded_packet x{size} differs from rta_occluded"
        );
    }
    assert_eq!(
        occ,
        ctx.occluded_masked(&cut, RTA_TRACE_COHERENT, mask),
        "{label}: rta_occluded with RTA_TRACE_COHERENT differs from rta_occluded"
    );
    let blocked = occ.iter().filter(|&&o| o == 1).count();
    assert!(
        blocked > 0 && blocked < cut.len(),
        "{label}: occlusion cases must include both answers"
    );
}
