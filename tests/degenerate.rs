//! Degenerate geometry and rays, through the C API: zero-area triangles, a fully coplanar
//! scene, many coincident triangles, huge and tiny coordinates, rays starting exactly on
//! surfaces, axis-parallel rays with `+0.0` and `-0.0` direction components, rays along
//! triangle edges and degenerate rays.
//!
//! Every test checks, for `rta_trace`, `rta_trace_packet`, `rta_occluded` and
//! `rta_occluded_packet`: statuses are OK, no field of any hit is NaN, hits lie inside
//! `(tnear, tfar)` with finite fields, misses are well-formed, occlusion answers are 0 or 1, and
//! zero-area triangles are never hit. Where the double-precision brute force of tests/common is
//! meaningful (finite, non-overflowing), results must agree with it under its tolerance rules.
//! Sizes are small; a test finishing at all is the check that nothing loops forever.
//!
//! The precision tests check the scene scales and direction lengths of docs/BAD_INPUT.md
//! ("Precision") at both ends: agreement with the reference inside, the documented behaviour
//! outside.

mod common;

use common::Rng;
use common::*;
use rtanim::ffi::RtaStatus::{self, *};
use rtanim::ffi::*;
use rtanim::io::MeshData;

// ----- scenes ----------------------------------------------------------------------------------

fn mesh(vertices: Vec<[f32; 3]>, triangles: Vec<[u32; 3]>) -> MeshData {
    MeshData {
        vertices,
        triangles,
    }
}

/// Exactly zero area (double precision; exact for the small dyadic coordinates used here).
fn zero_area(v: [[f32; 3]; 3]) -> bool {
    let d = |a: [f32; 3], b: [f32; 3]| [0, 1, 2].map(|k| b[k] as f64 - a[k] as f64);
    let (e1, e2) = (d(v[0], v[1]), d(v[0], v[2]));
    [
        e1[1] * e2[2] - e1[2] * e2[1],
        e1[2] * e2[0] - e1[0] * e2[2],
        e1[0] * e2[1] - e1[1] * e2[0],
    ] == [0.0; 3]
}

/// A committed frame and its reference: world triangles (zero-area ones left out: the library
/// must never hit them) and the (instance, prim) pairs of the zero-area ones.
struct Scene {
    ctx: Ctx,
    objs: Vec<RtaObjectId>,
    tris: Vec<RefTri>,
    zero: Vec<(u32, u32)>,
}

fn build(parts: &[(&MeshData, u32, [f32; 12])]) -> Scene {
    let ctx = Ctx::new(1);
    let mut tris = Vec::new();
    let mut zero = Vec::new();
    let mut objs = Vec::new();
    for (m, motion, place) in parts {
        let obj = ctx.add_mesh(RTA_ACCEL_BVH, *motion, m);
        objs.push(obj);
        let inst = ctx.instantiate(obj, place);
        for (p, t) in world_triangles(m, place).into_iter().enumerate() {
            let v = m.triangles[p].map(|k| m.vertices[k as usize]);
            if zero_area(v) {
                zero.push((inst, p as u32));
            } else {
                tris.push((t, p as u32, inst));
            }
        }
    }
    ctx.end_frame();
    Scene {
        ctx,
        objs,
        tris,
        zero,
    }
}

fn one(m: &MeshData) -> Scene {
    build(&[(m, RTA_MOTION_STATIC, IDENTITY)])
}

/// Straight down (-z) from height 5 through (x, y).
fn down(x: f32, y: f32) -> RtaRay {
    ray([x, y, 5.0], [0.0, 0.0, -1.0], 0.0, f32::INFINITY)
}

/// A ray from `o` through `p` (t = 1 at `p`).
fn through(o: [f32; 3], p: [f32; 3]) -> RtaRay {
    ray(
        o,
        [p[0] - o[0], p[1] - o[1], p[2] - o[2]],
        0.0,
        f32::INFINITY,
    )
}

/// The unit cube [0, 1]^3 as 12 outward-facing triangles.
fn cube() -> MeshData {
    let v = (0..8)
        .map(|i| [(i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32])
        .collect();
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let t = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    mesh(v, t)
}

/// A flat `n` x `n` grid over [-2, 2]^2 at height `z`.
fn flat_grid(n: usize, z: f32) -> MeshData {
    let mut v = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            v.push([
                -2.0 + 4.0 * i as f32 / n as f32,
                -2.0 + 4.0 * j as f32 / n as f32,
                z,
            ]);
        }
    }
    let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    let mut t = Vec::new();
    for j in 0..n {
        for i in 0..n {
            t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    mesh(v, t)
}

// ----- checks ----------------------------------------------------------------------------------

struct Results {
    single: Vec<RtaHit>,
    packets: Vec<Vec<RtaHit>>,
    occ: Vec<u8>,
    occ_packets: Vec<Vec<u8>>,
}

fn trace_every_way(ctx: &Ctx, rays: &[RtaRay]) -> Results {
    let sizes = [RTA_PACKET_MAX, 3, 1];
    Results {
        single: ctx.trace(rays),
        packets: sizes.iter().map(|&s| ctx.trace_packets(rays, s)).collect(),
        occ: ctx.occluded(rays),
        occ_packets: sizes
            .iter()
            .map(|&s| ctx.occluded_packets(rays, s))
            .collect(),
    }
}

/// Well-formedness of every answer, and no hit on a zero-area triangle.
fn assert_clean(label: &str, sc: &Scene, rays: &[RtaRay], res: &Results) {
    let all = std::iter::once(("rta_trace", &res.single))
        .chain(res.packets.iter().map(|p| ("rta_trace_packet", p)));
    for (how, hits) in all {
        for (i, (r, h)) in rays.iter().zip(hits.iter()).enumerate() {
            let f = [h.t, h.u, h.v, h.ng_x, h.ng_y, h.ng_z];
            assert!(
                f.iter().all(|x| !x.is_nan()),
                "{label}: {how}: ray {i} {r:?}: NaN in {h:?}"
            );
            if h.instance_id == RTA_INVALID_ID {
                assert!(
                    h.t == f32::INFINITY
                        && h.prim_id == RTA_INVALID_ID
                        && h.object_id == RTA_INVALID_ID,
                    "{label}: {how}: ray {i}: malformed miss {h:?}"
                );
                continue;
            }
            assert!(
                f.iter().all(|x| x.is_finite()),
                "{label}: {how}: ray {i} {r:?}: non-finite field in {h:?}"
            );
            assert!(
                h.t > r.tnear && h.t < r.tfar,
                "{label}: {how}: ray {i} {r:?}: t = {} outside ({}, {})",
                h.t,
                r.tnear,
                r.tfar
            );
            assert!(
                !sc.zero.contains(&(h.instance_id, h.prim_id)),
                "{label}: {how}: ray {i} {r:?} hit zero-area triangle {} of instance {}: {h:?}",
                h.prim_id,
                h.instance_id
            );
            let n = (h.ng_x * h.ng_x + h.ng_y * h.ng_y + h.ng_z * h.ng_z).sqrt();
            assert!(
                (n - 1.0).abs() < 1e-3,
                "{label}: {how}: ray {i} {r:?}: normal of length {n}: {h:?}"
            );
        }
    }
    for occ in std::iter::once(&res.occ).chain(&res.occ_packets) {
        for (i, &o) in occ.iter().enumerate() {
            assert!(o <= 1, "{label}: ray {i}: occlusion value {o}");
        }
    }
}

/// Agreement with the brute force, one ray at a time (the rays here are aimed at edges and
/// vertices on purpose, so the 0.1% cap of `compare` on near-edge cases does not apply to
/// them as a set; each ray still gets its tolerance rules).
fn assert_matches_reference(label: &str, sc: &Scene, rays: &[RtaRay], res: &Results) {
    let all = std::iter::once(("rta_trace", &res.single))
        .chain(res.packets.iter().map(|p| ("rta_trace_packet", p)));
    for (how, hits) in all {
        for (i, (r, h)) in rays.iter().zip(hits.iter()).enumerate() {
            compare(
                &format!("{label}: {how}: ray {i} {r:?}"),
                &sc.tris,
                std::slice::from_ref(r),
                std::slice::from_ref(h),
            );
        }
    }
    for occ in std::iter::once(&res.occ).chain(&res.occ_packets) {
        for (i, (r, &o)) in rays.iter().zip(occ.iter()).enumerate() {
            compare_occlusion(
                &format!("{label}: occlusion: ray {i} {r:?}"),
                &sc.tris,
                std::slice::from_ref(r),
                &[o],
            );
        }
    }
}

/// Single rays, packets and occlusion must tell the same story for each ray: the same closest
/// distance bit for bit, or to `rel` where rays are aimed at vertices shared by several
/// triangles (their distances differ by ulps, and which one survives the box tests depends on
/// the traversal order).
fn assert_consistent(label: &str, rays: &[RtaRay], res: &Results, rel: f32) {
    for (k, p) in res.packets.iter().enumerate() {
        for (i, (s, q)) in res.single.iter().zip(p).enumerate() {
            if rel > 0.0 && s.t.is_finite() && (s.t - q.t).abs() <= rel * s.t.abs() {
                continue;
            }
            assert_eq!(
                s.t.to_bits(),
                q.t.to_bits(),
                "{label}: ray {i} {:?}: packet (variant {k}) t {} vs single t {}",
                rays[i],
                q.t,
                s.t
            );
        }
    }
    for (i, h) in res.single.iter().enumerate() {
        let hit = (h.instance_id != RTA_INVALID_ID) as u8;
        assert_eq!(
            res.occ[i], hit,
            "{label}: ray {i} {:?}: rta_occluded {} but rta_trace {h:?}",
            rays[i], res.occ[i]
        );
        for (k, o) in res.occ_packets.iter().enumerate() {
            assert_eq!(
                o[i], res.occ[i],
                "{label}: ray {i} {:?}: rta_occluded_packet (variant {k}) differs",
                rays[i]
            );
        }
    }
}

fn check(label: &str, sc: &Scene, rays: &[RtaRay]) -> Results {
    let res = trace_every_way(&sc.ctx, rays);
    assert_clean(label, sc, rays, &res);
    assert_matches_reference(label, sc, rays, &res);
    res
}

fn hits(res: &Results) -> usize {
    res.single
        .iter()
        .filter(|h| h.instance_id != RTA_INVALID_ID)
        .count()
}

/// Rays at every vertex, edge midpoint and centroid of the given triangles, from several
/// origins, plus random rays through their bounds.
fn probe_rays(m: &MeshData, seed: u64) -> Vec<RtaRay> {
    let mut pts: Vec<[f32; 3]> = m.vertices.clone();
    for t in &m.triangles {
        let v = t.map(|k| m.vertices[k as usize]);
        for (a, b) in [(0, 1), (1, 2), (2, 0)] {
            pts.push([0, 1, 2].map(|k| 0.5 * (v[a][k] + v[b][k])));
        }
        pts.push([0, 1, 2].map(|k| (v[0][k] + v[1][k] + v[2][k]) / 3.0));
    }
    let (lo, hi) = bounds(&m.vertices);
    let c = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
    let r = (0..3).map(|k| hi[k] - lo[k]).fold(1.0f32, f32::max) * 2.0;
    let origins = [
        [c[0] + 0.3 * r, c[1] - 0.2 * r, c[2] + r],
        [c[0] - 0.7 * r, c[1] + 0.1 * r, c[2] - 0.9 * r],
        [c[0] + r, c[1] + 0.4 * r, c[2] + 0.05 * r],
    ];
    let mut rays: Vec<RtaRay> = pts
        .iter()
        .flat_map(|&p| origins.iter().map(move |&o| through(o, p)))
        .collect();
    rays.extend(random_rays(lo, hi, 64, seed));
    rays
}

// ----- zero-area triangles -----------------------------------------------------------------------

/// A point, and triangles with two equal corners (each pair), next to an ordinary triangle.
fn zero_area_mesh() -> MeshData {
    let p = [0.5, 0.25, 0.0];
    let (a, b) = ([-1.0, -0.5, 0.25], [1.0, 0.75, -0.5]);
    let q = [0.25, -1.0, 1.0];
    mesh(
        vec![
            p,
            a,
            b,
            q,
            [2.0, 0.0, 0.0],
            [3.0, 0.0, 0.0],
            [2.0, 1.0, 0.5],
        ],
        vec![
            [0, 0, 0],
            [1, 1, 2],
            [1, 2, 1],
            [2, 1, 1],
            [3, 3, 0],
            [3, 0, 3],
            [4, 5, 6],
        ],
    )
}

#[test]
fn zero_area_triangles_are_never_hit() {
    let m = zero_area_mesh();
    let sc = one(&m);
    assert_eq!(sc.zero.len(), 6);
    let mut rays = probe_rays(&m, 1);
    // Along the segment a-b, across it, and through the point from many directions.
    let (a, b) = (m.vertices[1], m.vertices[2]);
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    rays.push(ray(
        [a[0] - d[0], a[1] - d[1], a[2] - d[2]],
        d,
        0.0,
        f32::INFINITY,
    ));
    rays.push(ray(b, [-d[0], -d[1], -d[2]], 0.0, f32::INFINITY));
    let mut rng = Rng(2);
    for _ in 0..200 {
        let o = [
            rng.range(-3.0, 3.0),
            rng.range(-3.0, 3.0),
            rng.range(-3.0, 3.0),
        ];
        let f = rng.range(0.0, 1.0);
        rays.push(through(o, m.vertices[0]));
        rays.push(through(o, [0, 1, 2].map(|k| a[k] + f * d[k])));
    }
    let res = check("zero-area triangles", &sc, &rays);
    assert!(hits(&res) > 0, "the ordinary triangle was never hit");
    assert_consistent("zero-area triangles", &rays, &res, 0.0);
}

#[test]
fn a_mesh_of_only_zero_area_triangles_traces_cleanly() {
    let m = mesh(
        vec![[0.0; 3], [0.0; 3], [1.0, 0.5, 0.25], [0.25, -0.5, 1.0]],
        vec![
            [0, 0, 0],
            [0, 1, 0],
            [1, 2, 1],
            [2, 2, 2],
            [3, 3, 1],
            [0, 1, 2],
        ],
    );
    for motion in [RTA_MOTION_STATIC, RTA_MOTION_DEFORMABLE, RTA_MOTION_DYNAMIC] {
        let sc = build(&[(&m, motion, IDENTITY)]);
        assert_eq!(sc.zero.len(), 6);
        let rays = probe_rays(&m, 3);
        let res = check("only zero-area triangles", &sc, &rays);
        assert_eq!(hits(&res), 0);
        assert!(res.occ.iter().all(|&o| o == 0));
    }
}

#[test]
fn refitting_to_a_point_and_back() {
    let m = flat_grid(3, 0.0);
    let sc = build(&[(&m, RTA_MOTION_DEFORMABLE, IDENTITY)]);
    let rays = probe_rays(&m, 4);
    let before = check("grid before", &sc, &rays);
    assert!(hits(&before) > 0);
    let update = |v: &[[f32; 3]]| {
        let s = unsafe {
            rta_update_vertices(
                sc.ctx.0,
                sc.objs[0],
                v.as_ptr() as *const f32,
                v.len() as u32,
            )
        };
        sc.ctx.ok(s, "update_vertices");
        sc.ctx.end_frame();
    };
    // Everything collapses onto one point: no triangle has area, nothing is hit.
    update(&vec![[0.25, -0.5, 0.0]; m.vertices.len()]);
    let collapsed = trace_every_way(&sc.ctx, &rays);
    let zero_sc = Scene {
        ctx: Ctx::new(1),
        objs: vec![],
        tris: vec![],
        zero: vec![],
    };
    assert_clean("grid collapsed", &zero_sc, &rays, &collapsed);
    assert_eq!(
        hits(&collapsed),
        0,
        "a collapsed (single point) mesh was hit"
    );
    assert!(collapsed.occ.iter().all(|&o| o == 0));
    // And back: the refitted structure finds everything again.
    update(&m.vertices);
    let after = check("grid restored", &sc, &rays);
    for (i, (a, b)) in before.single.iter().zip(&after.single).enumerate() {
        assert_eq!(
            a.t.to_bits(),
            b.t.to_bits(),
            "ray {i} before/after the round trip"
        );
    }
}

/// A zero-area triangle with three distinct, exactly collinear corners (the first plus 1 and
/// 2 times (0.375, -0.25, 0.5)) is never hit (README: "Degenerate triangles are accepted and
/// never hit"), by rays aimed at its corners or at points of its segment, nor is an
/// axis-aligned one. Its determinant is zero, while a ray through its segment makes every
/// edge function zero or within rounding of zero: such a ray must not count as inside.
#[test]
fn collinear_triangles_are_never_hit() {
    let m = mesh(
        vec![[-0.5, 0.5, -0.25], [-0.125, 0.25, 0.25], [0.25, 0.0, 0.75]],
        vec![[0, 1, 2]],
    );
    let sc = one(&m);
    assert_eq!(sc.zero.len(), 1);
    let mut rays = vec![ray(
        [-2.6525602, -2.375391, 4.0],
        [2.1525602, 2.875391, -4.25],
        0.0,
        f32::INFINITY,
    )];
    let mut rng = Rng(5);
    for _ in 0..100 {
        let o = [
            rng.range(-4.0, 4.0),
            rng.range(-4.0, 4.0),
            rng.range(-4.0, 4.0),
        ];
        let f = rng.range(0.0, 1.0);
        let (a, b) = (m.vertices[0], m.vertices[2]);
        rays.push(through(o, m.vertices[(rng.u64() % 3) as usize]));
        rays.push(through(o, [0, 1, 2].map(|k| a[k] + f * (b[k] - a[k]))));
    }
    // Axis-aligned collinear corners too.
    let res = trace_every_way(&sc.ctx, &rays);
    assert_clean("collinear triangle", &sc, &rays, &res);
    let axis = mesh(
        vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]],
        vec![[0, 1, 2]],
    );
    let sc = one(&axis);
    let rays: Vec<RtaRay> = (0..=20)
        .map(|i| through([0.3, -0.7, 2.0], [0.1 * i as f32, 0.0, 0.0]))
        .collect();
    let res = trace_every_way(&sc.ctx, &rays);
    assert_clean("axis-aligned collinear triangle", &sc, &rays, &res);
}

// ----- a coplanar scene ------------------------------------------------------------------------

/// Every triangle in the plane z = 0: a grid, with overlapping copies of some of its triangles
/// (reversed) and a separate flat quad far away in the same plane.
fn coplanar() -> MeshData {
    let mut m = flat_grid(6, 0.0);
    let extra: Vec<[u32; 3]> = m
        .triangles
        .iter()
        .step_by(5)
        .map(|t| [t[0], t[2], t[1]])
        .collect();
    m.triangles.extend(extra);
    let b = m.vertices.len() as u32;
    m.vertices.extend([
        [5.0, 5.0, 0.0],
        [7.0, 5.0, 0.0],
        [7.0, 7.0, 0.0],
        [5.0, 7.0, 0.0],
    ]);
    m.triangles.extend([[b, b + 1, b + 2], [b, b + 2, b + 3]]);
    m
}

#[test]
fn coplanar_scene_rays_across_the_plane() {
    let m = coplanar();
    let sc = one(&m);
    let mut rays = probe_rays(&m, 6);
    // Axis-parallel rays through every grid vertex and edge midpoint, both ways.
    for i in 0..=12 {
        for j in 0..=12 {
            let (x, y) = (-2.0 + i as f32 / 3.0, -2.0 + j as f32 / 3.0);
            rays.push(down(x, y));
            rays.push(ray([x, y, -5.0], [0.0, 0.0, 1.0], 0.0, f32::INFINITY));
        }
    }
    let res = check("coplanar, across", &sc, &rays);
    // Watertight: every vertical ray through a point of the grid strictly inside its border
    // hits (through vertices and edges shared by up to six triangles).
    for (i, r) in rays.iter().enumerate() {
        if r.dir_x == 0.0 && r.dir_y == 0.0 && r.org_x.abs() < 1.99 && r.org_y.abs() < 1.99 {
            assert!(
                res.single[i].instance_id != RTA_INVALID_ID,
                "ray {i} {r:?} slipped through the coplanar grid"
            );
        }
    }
    assert_consistent("coplanar, across", &rays, &res, 0.0);
}

#[test]
fn coplanar_scene_rays_in_and_near_the_plane() {
    let m = coplanar();
    let sc = one(&m);
    let mut rays = Vec::new();
    let mut rng = Rng(7);
    for k in 0..200 {
        let o = [rng.range(-4.0, 8.0), rng.range(-4.0, 8.0), 0.0];
        let a = rng.range(0.0, std::f32::consts::TAU);
        let z = [0.0, -0.0][k % 2];
        rays.push(ray(o, [a.cos(), a.sin(), z], 0.0, f32::INFINITY));
    }
    // Along grid lines, exactly on edges of the triangles, in the plane.
    for i in 0..=6 {
        let c = -2.0 + 4.0 * i as f32 / 6.0;
        rays.push(ray([c, -3.0, 0.0], [0.0, 1.0, 0.0], 0.0, f32::INFINITY));
        rays.push(ray([-3.0, c, 0.0], [1.0, 0.0, -0.0], 0.0, f32::INFINITY));
        rays.push(ray(
            [-3.0, -3.0 + c, 0.0],
            [1.0, 1.0, 0.0],
            0.0,
            f32::INFINITY,
        ));
    }
    let res = trace_every_way(&sc.ctx, &rays);
    assert_clean("coplanar, in the plane", &sc, &rays, &res);
    let in_plane = hits(&res);
    // Every in-plane ray is parallel to every triangle: the reference sees nothing, and the
    // library must agree (a hit would have to come from a zero determinant).
    assert_matches_reference("coplanar, in the plane", &sc, &rays, &res);
    assert_eq!(
        in_plane, 0,
        "rays lying in the plane of all triangles hit something"
    );
    // Just above or below the plane and parallel to it: nothing either.
    let off: Vec<RtaRay> = rays
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let mut r = *r;
            r.org_z = [1e-6, -1e-6, 1e-30, -1e-30][i % 4];
            r
        })
        .collect();
    let res = check("coplanar, parallel", &sc, &off);
    assert_eq!(hits(&res), 0);
}

// ----- coincident triangles ----------------------------------------------------------------------

#[test]
fn many_coincident_triangles() {
    // 150 copies of one triangle (a third of them reversed), 100 copies of a tilted quad, and
    // one triangle crossing them, so every leaf holds identical centroids.
    let mut v = vec![
        [-1.0, -1.0, 0.0],
        [1.0, -1.0, 0.0],
        [0.0, 1.0, 0.0],
        [-0.5, -0.5, 0.5],
        [0.5, -0.5, 0.75],
        [0.5, 0.5, 1.0],
        [-0.5, 0.5, 0.75],
    ];
    let mut t = Vec::new();
    for k in 0..150 {
        t.push(if k % 3 == 0 { [0, 2, 1] } else { [0, 1, 2] });
    }
    for _ in 0..50 {
        t.push([3, 4, 5]);
        t.push([3, 5, 6]);
    }
    v.extend([[0.0, -2.0, -1.0], [0.0, 2.0, -1.0], [0.0, 0.0, 2.0]]);
    t.push([7, 8, 9]);
    let m = mesh(v, t);
    for motion in [RTA_MOTION_STATIC, RTA_MOTION_DYNAMIC] {
        let sc = build(&[(&m, motion, IDENTITY), (&m, motion, IDENTITY)]);
        let rays = probe_rays(&m, 8);
        let res = check("coincident", &sc, &rays);
        assert!(hits(&res) > rays.len() / 4);
        // Whatever copy is reported, the distance is the same as the reference's, and of the
        // two identical instances the lower wins (README: exact ties go to the lowest instance).
        let lowest = sc.tris.iter().map(|t| t.2).min().unwrap();
        for (i, (r, h)) in rays.iter().zip(&res.single).enumerate() {
            assert!(
                h.instance_id == RTA_INVALID_ID || h.instance_id == lowest,
                "ray {i} {r:?}: tie went to instance {}",
                h.instance_id
            );
            if let Some((w, _)) = brute_closest(&sc.tris, r) {
                if h.instance_id != RTA_INVALID_ID && w.margin > 1e-4 {
                    let rel = (w.t - h.t as f64).abs() / w.t.abs();
                    assert!(rel < 1e-5, "ray {i}: t {} vs reference {}", h.t, w.t);
                }
            }
        }
    }
}

// ----- huge and tiny coordinates -----------------------------------------------------------------

/// A triangle and a cube scaled by `s` (vertices multiplied; no transform), with rays scaled
/// to match: direction length `s` (so t stays near 1) and, for the second half, unit length.
fn scaled_scene(s: f32) -> (MeshData, Vec<RtaRay>) {
    let mut m = cube();
    let b = m.vertices.len() as u32;
    m.vertices
        .extend([[-2.0, -2.0, -1.0], [3.0, -2.0, -1.0], [0.5, 3.0, -1.0]]);
    m.triangles.push([b, b + 1, b + 2]);
    for p in m.vertices.iter_mut() {
        *p = p.map(|x| x * s);
    }
    let mut rays = Vec::new();
    let mut rng = Rng(s.to_bits() as u64);
    for k in 0..64 {
        // Origins within 2.5 s and directions within s, so that nothing overflows up to
        // s = 1e38.
        let o = [rng.range(-2.5, 2.5), rng.range(-2.5, 2.5), 2.5];
        let p = [
            rng.range(-0.5, 1.5),
            rng.range(-0.5, 1.5),
            rng.range(-1.0, 1.0),
        ];
        let d = [p[0] - o[0], p[1] - o[1], p[2] - o[2]].map(|x| x * 0.25);
        let (o, d) = if k % 2 == 0 {
            (o.map(|x| x * s), d.map(|x| x * s))
        } else {
            let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            (o.map(|x| x * s), d.map(|x| x / l))
        };
        rays.push(ray(o, d, 0.0, f32::INFINITY));
    }
    (m, rays)
}

/// Builds and traces the scaled scene: statuses OK, answers well-formed, and returns the
/// scene, rays and results for the caller's comparison.
fn scaled(s: f32) -> (Scene, Vec<RtaRay>, Results) {
    let (m, rays) = scaled_scene(s);
    let sc = one(&m);
    let res = trace_every_way(&sc.ctx, &rays);
    assert_clean(&format!("scale {s:e}"), &sc, &rays, &res);
    (sc, rays, res)
}

/// Every scale, inside the measured domain (docs/BAD_INPUT.md, "Precision") and outside it,
/// where distances are coarse (subnormal coordinates) or beyond `f32::MAX`: the answers are
/// well formed, which is all this test asserts. It prints what the library returns against
/// the reference (run with `--nocapture`).
#[test]
fn huge_and_tiny_scenes_build_and_trace_cleanly() {
    // Includes scales where f32 products of coordinates overflow (1e13 and beyond) or
    // underflow (1e-20 and below), subnormal coordinates (1e-40, 1e-45), and f32::MAX / 4
    // where box areas and centroids overflow.
    for s in [
        1e13f32,
        1e15,
        1e18,
        1e20,
        1e30,
        1e37,
        1e38,
        f32::MAX / 4.0,
        1e-20,
        1e-30,
        1e-38,
        1e-40,
        1e-45,
    ] {
        let (sc, rays, res) = scaled(s);
        let want = rays
            .iter()
            .filter(|r| brute_closest(&sc.tris, r).is_some())
            .count();
        eprintln!(
            "scale {s:e}: {} of {} rays hit ({want} for the reference), {} occluded",
            hits(&res),
            rays.len(),
            res.occ.iter().filter(|&&o| o == 1).count()
        );
    }
    // A single triangle, straight down through its middle.
    for s in [1e30f32, 1e-30] {
        let tri = mesh(
            vec![
                [-2.0 * s, -2.0 * s, -s],
                [3.0 * s, -2.0 * s, -s],
                [0.5 * s, 3.0 * s, -s],
            ],
            vec![[0, 1, 2]],
        );
        let sc = one(&tri);
        let r = [ray([0.0, 0.0, 4.0 * s], [0.0, 0.0, -s], 0.0, f32::INFINITY)];
        let res = trace_every_way(&sc.ctx, &r);
        assert_clean(&format!("{s:e} triangle"), &sc, &r, &res);
        eprintln!(
            "{s:e} triangle, ray {:?}: {:?}, occluded {}; reference t = {:?}",
            r[0],
            res.single[0],
            res.occ[0],
            brute_closest(&sc.tris, &r[0]).map(|w| w.0.t)
        );
    }
}

/// Results agree with the reference from scale 1e-12 to 1e12, for directions of length 1 as
/// well as of the scene's scale. The ends of the domain are tested below.
#[test]
fn moderate_scales_agree_with_the_reference() {
    for s in [1e-12f32, 1e-9, 1e-6, 1.0, 1e6, 1e9, 1e12] {
        let (sc, rays, res) = scaled(s);
        assert_matches_reference(&format!("scale {s:e}"), &sc, &rays, &res);
        assert!(hits(&res) > 8, "scale {s:e}: only {} hits", hits(&res));
    }
}

// ----- the ends of the precision domain (docs/BAD_INPUT.md, "Precision") ----------------------

/// `2^e` as a float (subnormal included; `f32::powi` underflows below 2^-126).
fn pow2(e: i32) -> f32 {
    2f64.powi(e) as f32
}

/// The scaled scene agrees with the reference, with enough hits to mean something.
fn assert_scale_agrees(s: f32) {
    let (sc, rays, res) = scaled(s);
    assert_matches_reference(&format!("scale {s:e}"), &sc, &rays, &res);
    assert!(hits(&res) > 8, "scale {s:e}: only {} hits", hits(&res));
}

/// `rays` with their directions scaled to length `l`.
fn with_length(rays: &[RtaRay], l: f64) -> Vec<RtaRay> {
    rays.iter()
        .map(|r| {
            let d = [r.dir_x, r.dir_y, r.dir_z].map(|x| x as f64);
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let d = d.map(|x| (x / n * l) as f32);
            ray([r.org_x, r.org_y, r.org_z], d, r.tnear, r.tfar)
        })
        .collect()
}

/// Where coordinates or distances are subnormal, so that `compare`'s relative tolerances do
/// not apply: a ray the reference finds well inside a triangle (barycentric margin above
/// 0.01) is hit by all four calls, on that triangle with `t` within `tol(ray, t)` of the
/// reference, or on another one it meets no farther than that (nearer, or tied at this
/// precision); a ray clear of every triangle by that margin is a
/// miss everywhere; answers in between need only be well formed (`assert_clean`). Returns how
/// many rays were held to a hit.
fn assert_coarsely_agrees(
    label: &str,
    sc: &Scene,
    rays: &[RtaRay],
    res: &Results,
    tol: impl Fn(&RtaRay, f64) -> f64,
) -> usize {
    assert_clean(label, sc, rays, res);
    let tri_of = |h: &RtaHit| {
        sc.tris
            .iter()
            .find(|t| t.1 == h.prim_id && t.2 == h.instance_id)
            .map(|t| t.0)
    };
    let mut held = 0;
    for (i, r) in rays.iter().enumerate() {
        let all = std::iter::once(&res.single).chain(&res.packets);
        let occ = std::iter::once(&res.occ).chain(&res.occ_packets);
        match brute_closest(&sc.tris, r) {
            Some((w, wi)) if w.margin > 0.01 => {
                held += 1;
                for h in all.map(|hits| &hits[i]) {
                    let ok = if (h.prim_id, h.instance_id) == (w.prim, wi) {
                        (h.t as f64 - w.t).abs() <= tol(r, w.t)
                    } else {
                        h.instance_id != RTA_INVALID_ID
                            && (h.t as f64) <= w.t + tol(r, w.t)
                            && tri_of(h).is_some_and(|t| margin_on(t, r) > -0.01)
                    };
                    assert!(ok, "{label}: ray {i} {r:?}: {h:?}, reference {w:?}");
                }
                assert!(occ.into_iter().all(|o| o[i] == 1), "{label}: ray {i} {r:?}");
            }
            _ if brute_closest_with(&sc.tris, r, 0.01).is_none() => {
                for h in all.map(|hits| &hits[i]) {
                    assert_eq!(h.instance_id, RTA_INVALID_ID, "{label}: ray {i} {r:?}");
                }
                assert!(occ.into_iter().all(|o| o[i] == 0), "{label}: ray {i} {r:?}");
            }
            _ => {}
        }
    }
    held
}

/// The small end: scenes agree with the reference at every scale down to the smallest normal
/// coordinate, `f32::MIN_POSITIVE` (2^-126). A triangle with an edge function below 2^-80
/// (about 1e-12 across, seen from the ray origin) is decided, and its distance computed, in
/// double precision (`EDGE_FLOOR` in src/geometry/triangle.rs); above it, the single-precision
/// distance numerator (an edge function times a distance) cannot lose a significant digit to
/// underflow. Checked on the 1e-15 triangle straight down, whose single-precision numerator
/// would be about 1e-45, and at scales 2^-46 to 2^-51, where it would be subnormal for most
/// rays.
#[test]
fn tiny_scenes_agree_with_the_reference_down_to_the_smallest_normal_coordinate() {
    let s = 1e-15f32;
    let tri = mesh(
        vec![
            [-2.0 * s, -2.0 * s, -s],
            [3.0 * s, -2.0 * s, -s],
            [0.5 * s, 3.0 * s, -s],
        ],
        vec![[0, 1, 2]],
    );
    let sc = one(&tri);
    let rays = [
        ray([0.0, 0.0, 2.5 * s], [0.0, 0.0, -3.0], 0.0, f32::INFINITY),
        ray([0.0, 0.0, 2.5 * s], [0.0, 0.0, -1.0], 0.0, f32::INFINITY),
    ];
    let res = check("1e-15 triangle", &sc, &rays);
    for (h, want) in res.single.iter().zip([3.5e-15 / 3.0, 3.5e-15f64]) {
        let rel = (h.t as f64 - want).abs() / want;
        assert!(rel < 1e-6, "1e-15 triangle: t {} for {want:e}", h.t);
    }
    for s in [
        1e-15,
        pow2(-46),
        pow2(-48),
        pow2(-51),
        1e-20,
        1e-30,
        pow2(-126),
    ] {
        assert_scale_agrees(s);
    }
}

/// Below the domain, subnormal coordinates (down to the smallest, 2^-149) carry fewer digits
/// and round absolutely: hits are still found where the reference finds them well inside a
/// triangle, with `t` accurate to a few subnormal ulps (2^-149) divided by the direction's
/// length, but not to `compare`'s relative tolerance (2^-140 with directions of the scene's
/// length is a percent off).
#[test]
fn subnormal_scenes_find_their_hits_with_distances_to_a_few_subnormal_ulps() {
    for e in [-130, -140, -145, -149] {
        let (sc, rays, res) = scaled(pow2(e));
        let ulp = pow2(-149) as f64;
        let held = assert_coarsely_agrees(&format!("scale 2^{e}"), &sc, &rays, &res, |r, t| {
            let d = [r.dir_x, r.dir_y, r.dir_z].map(|x| x as f64);
            1e-4 * t + 4.0 * ulp / (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
        });
        assert!(
            held > 8,
            "scale 2^{e}: only {held} rays well inside a triangle"
        );
    }
}

/// The large end. The single-precision distance's numerator is an edge function (about a
/// triangle's area) times a distance: it overflows for triangles about 1e13 across at their own
/// distance, whatever the direction's length, and such triangles take the double-precision
/// test, as do those whose edge functions' error bound overflows (sheared coordinates summing
/// to 2^64). Here the determinant is 2^82 (a triangle 2^41 across) and the numerator
/// overflows between the planes 1.9 * 2^45 and 2^46 below the origin: both sides agree.
#[test]
fn large_triangles_are_hit_on_both_sides_of_the_numerator_overflow() {
    let l = pow2(40);
    let o = [0.125 * l, -0.25 * l, 0.0];
    let dirs = [
        [0.0, 0.0, -1.0],
        [0.0, 0.0, -pow2(46)],
        [0.001, 0.002, -1.0],
        [0.001 * l, 0.002 * l, -l],
    ];
    for z in [-pow2(40), -1.9 * pow2(45), -pow2(46), -1.5 * pow2(46)] {
        let tri = mesh(vec![[-l, -l, z], [l, -l, z], [0.0, l, z]], vec![[0, 1, 2]]);
        let sc = one(&tri);
        let rays: Vec<RtaRay> = dirs
            .iter()
            .map(|&d| ray(o, d, 0.0, f32::INFINITY))
            .collect();
        let label = format!("plane {z:e}");
        let res = trace_every_way(&sc.ctx, &rays);
        assert_clean(&label, &sc, &rays, &res);
        assert_matches_reference(&label, &sc, &rays, &res);
        assert_eq!(hits(&res), rays.len(), "{label}: {:?}", res.single);
    }
}

/// Scenes agree with the reference at every scale up to 2^125 (4.3e37): in single precision
/// while it holds the test, in double precision past it (above).
#[test]
fn large_and_huge_scenes_agree_with_the_reference() {
    for s in [
        pow2(40),
        pow2(44),
        pow2(48),
        pow2(56),
        pow2(63),
        pow2(64),
        1e25,
        1e30,
        pow2(125),
    ] {
        assert_scale_agrees(s);
    }
}

/// Direction lengths: a direction of any length finds what it meets (`Ray::range_scale`
/// traces directions outside [2^-32, 2^32] scaled by a power of two), while the hit's `t` (its
/// distance over the direction's length) lies below `f32::MAX`: a farther hit is no hit, for
/// every call alike. A `t` below `f32::MIN_POSITIVE` is subnormal, accurate to a few ulps of
/// 2^-149.
#[test]
fn direction_lengths_agree_with_the_reference_while_t_is_finite() {
    let (m, base) = scaled_scene(1.0);
    let sc = one(&m);
    // Distances of 1 to 6 from the origins: t at most about 6 / |d|.
    for e in [-125, -100, -33, 0, 33, 100, 127] {
        let rays = with_length(&base, 2f64.powi(e));
        let res = check(&format!("length 2^{e}"), &sc, &rays);
        assert!(hits(&res) > 8, "length 2^{e}: only {} hits", hits(&res));
    }
    // Farther than f32::MAX: no hit; nearer (some rays at 2^-127): as the reference.
    for e in [-127, -140, -149] {
        let rays = with_length(&base, 2f64.powi(e));
        let t = |r: &RtaRay| brute_closest(&sc.tris, r).map_or(0.0, |w| w.0.t);
        let near: Vec<RtaRay> = rays
            .iter()
            .filter(|r| t(r) < 0.999 * f32::MAX as f64)
            .copied()
            .collect();
        let far: Vec<RtaRay> = rays
            .iter()
            .filter(|r| t(r) > 1.001 * f32::MAX as f64)
            .copied()
            .collect();
        let label = format!("length 2^{e}");
        check(&label, &sc, &near);
        let res = trace_every_way(&sc.ctx, &far);
        assert_clean(&label, &sc, &far, &res);
        assert!(
            far.len() > 8 && hits(&res) == 0,
            "{label}: {:?}",
            res.single
        );
        assert!(res
            .occ
            .iter()
            .chain(res.occ_packets.iter().flatten())
            .all(|&o| o == 0));
    }
    // Tiny directions in a tiny scene, huge ones in a large scene: t in range.
    for (s, e) in [(-100, -140), (20, 127)] {
        let (m, base) = scaled_scene(pow2(s));
        let sc = one(&m);
        let rays = with_length(&base, 2f64.powi(e));
        let res = check(&format!("scale 2^{s}, length 2^{e}"), &sc, &rays);
        assert!(
            hits(&res) > 8,
            "scale 2^{s}, length 2^{e}: {} hits",
            hits(&res)
        );
    }
    // t subnormal (scale 2^-10, length 2^127: t about 2^-137).
    let (m, base) = scaled_scene(pow2(-10));
    let sc = one(&m);
    let rays = with_length(&base, 2f64.powi(127));
    let res = trace_every_way(&sc.ctx, &rays);
    let ulp = pow2(-149) as f64;
    let held = assert_coarsely_agrees("subnormal t", &sc, &rays, &res, |_, t| 1e-4 * t + 4.0 * ulp);
    assert!(
        held > 8,
        "subnormal t: only {held} rays well inside a triangle"
    );
}

/// Hits on very large and very small triangles have unit normals (the normal must not be
/// normalized from a cross product whose squared length overflows or underflows).
#[test]
fn normals_of_large_and_small_triangles_are_unit() {
    for s in [1e10f32, 1e15, 1e-12, 1e-15] {
        let tri = mesh(
            vec![[0.0; 3], [s, 0.0, 0.0], [0.0, s, 0.0]],
            vec![[0, 1, 2]],
        );
        let sc = one(&tri);
        let r = [ray(
            [0.1 * s, 0.1 * s, 1.0],
            [0.0, 0.0, -1.0],
            0.0,
            f32::INFINITY,
        )];
        let res = trace_every_way(&sc.ctx, &r);
        let h = res.single[0];
        assert_eq!(
            (h.prim_id, h.t),
            (0, 1.0),
            "scale {s:e}: the hit itself: {h:?}"
        );
        assert_clean(&format!("scale {s:e}"), &sc, &r, &res);
        assert_eq!([h.ng_x, h.ng_y, h.ng_z], [0.0, 0.0, 1.0], "scale {s:e}");
    }
}

/// A 1e30-scale scene made by transforms instead of vertices: the matrix stack and
/// `rta_set_transform` must either accept it or fail cleanly (a status and a message), and
/// whatever is committed must trace without panics or NaNs.
#[test]
fn scale_1e30_by_transform_is_accepted_or_cleanly_refused() {
    let m = cube();
    let ctx = Ctx::new(1);
    let obj = ctx.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &m);
    let report = |what: &str, s: RtaStatus| {
        let msg = last_error(ctx.0);
        eprintln!("{what}: {s:?} {msg:?}");
        assert!(
            s == RTA_OK || s == RTA_ERROR_INVALID_ARGUMENT,
            "{what}: unexpected status {s:?} ({msg})"
        );
        if s != RTA_OK {
            assert!(!msg.trim().is_empty(), "{what}: failed without a message");
        }
        s
    };
    let mut inst = RTA_INVALID_ID;
    unsafe {
        ctx.ok(rta_load_identity(ctx.0), "load_identity");
        report("rta_scale(1e30)", rta_scale(ctx.0, 1e30, 1e30, 1e30));
        report("rta_translate(1e30)", rta_translate(ctx.0, 1e30, 0.0, 0.0));
        ctx.ok(rta_instantiate(ctx.0, obj, &mut inst), "instantiate");
        let mut big = IDENTITY;
        for k in [0, 5, 10] {
            big[k] = 1e30;
        }
        report(
            "rta_set_transform(scale 1e30)",
            rta_set_transform(ctx.0, inst, big.as_ptr()),
        );
        report(
            "rta_load_matrix(scale 1e30)",
            rta_load_matrix(ctx.0, big.as_ptr()),
        );
        let mut tiny = IDENTITY;
        for k in [0, 5, 10] {
            tiny[k] = 1e-30;
        }
        report(
            "rta_set_transform(scale 1e-30)",
            rta_set_transform(ctx.0, inst, tiny.as_ptr()),
        );
    }
    ctx.end_frame();
    let rays: Vec<RtaRay> = (0..32)
        .map(|i| {
            let f = i as f32 / 31.0;
            ray(
                [0.5e30 * f, 0.5e30, 4e30],
                [0.0, 0.0, -1.0],
                0.0,
                f32::INFINITY,
            )
        })
        .chain((0..32).map(|i| down(0.03 * i as f32, 0.5)))
        .collect();
    let res = trace_every_way(&ctx, &rays);
    let sc = Scene {
        ctx,
        objs: vec![obj],
        tris: vec![],
        zero: vec![],
    };
    assert_clean("1e30 by transform", &sc, &rays, &res);
}

// ----- rays starting on surfaces ----------------------------------------------------------------

#[test]
fn rays_starting_exactly_on_axis_aligned_surfaces() {
    // Two parallel squares, z = 0 and z = -1, and rays starting exactly on the upper one (at
    // interior points, on its diagonal, on its border and at its corners), going down or up.
    let top = flat_grid(2, 0.0);
    let bottom = flat_grid(1, -1.0);
    let sc = build(&[
        (&top, RTA_MOTION_STATIC, IDENTITY),
        (&bottom, RTA_MOTION_STATIC, IDENTITY),
    ]);
    let mut rays = Vec::new();
    for &(x, y) in &[
        (0.3, 0.7),
        (0.5, 0.5),
        (1.0, 1.0),
        (0.0, 0.0),
        (2.0, 0.3),
        (-2.0, -2.0),
    ] {
        for tnear in [0.0, 1e-3] {
            for dz in [-1.0f32, 1.0, -0.25] {
                rays.push(ray([x, y, 0.0], [0.0, 0.0, dz], tnear, f32::INFINITY));
                rays.push(ray([x, y, 0.0], [0.1, -0.2, dz], tnear, f32::INFINITY));
            }
        }
    }
    let res = check("starting on z = 0", &sc, &rays);
    for (i, (r, h)) in rays.iter().zip(&res.single).enumerate() {
        // t = 0 exactly is outside the open interval: never the surface the ray starts on.
        assert!(
            !(h.instance_id == 0 && h.t.abs() < 1e-6),
            "ray {i} {r:?} hit the surface it starts on: {h:?}"
        );
        if r.dir_z < 0.0 && r.org_x.abs() < 1.9 && r.org_y.abs() < 1.9 {
            assert!(
                h.instance_id == 1 && (h.t + 1.0 / r.dir_z).abs() < 1e-5,
                "ray {i} {r:?} must hit the lower square at t = {}: {h:?}",
                -1.0 / r.dir_z
            );
        }
    }
}

#[test]
fn rays_starting_on_tilted_surfaces() {
    // A closed cube rotated so no face is axis-aligned; rays start at points computed on its
    // faces, edges and corners (so only within rounding of the surface) and go inward.
    let m = cube();
    let place = {
        let (s, c) = (0.6f32.sin(), 0.6f32.cos());
        let (s2, c2) = (0.35f32.sin(), 0.35f32.cos());
        // Rotation about z by 0.6 rad, then about x by 0.35 rad.
        [
            c,
            -s,
            0.0,
            0.1,
            c2 * s,
            c2 * c,
            -s2,
            -0.2,
            s2 * s,
            s2 * c,
            c2,
            0.3,
        ]
    };
    let sc = build(&[(&m, RTA_MOTION_STATIC, place)]);
    let w = |p: [f32; 3]| xform(&place, p);
    let centre = w([0.5, 0.5, 0.5]);
    let mut starts = Vec::new();
    for t in &m.triangles {
        let v = t.map(|k| m.vertices[k as usize]);
        starts.push([0, 1, 2].map(|k| (v[0][k] + v[1][k] + v[2][k]) / 3.0));
        starts.push([0, 1, 2].map(|k| 0.5 * (v[0][k] + v[1][k])));
        starts.push(v[0]);
    }
    let mut rays = Vec::new();
    for p in starts {
        let o = w(p);
        let d = [centre[0] - o[0], centre[1] - o[1], centre[2] - o[2]];
        for tnear in [0.0, 1e-4] {
            rays.push(ray(o, d, tnear, f32::INFINITY));
        }
    }
    let res = trace_every_way(&sc.ctx, &rays);
    assert_clean("starting on a tilted cube", &sc, &rays, &res);
    for (i, (r, h)) in rays.iter().zip(&res.single).enumerate() {
        assert!(
            h.instance_id != RTA_INVALID_ID,
            "ray {i} {r:?} left a closed cube"
        );
        if r.tnear > 0.0 {
            // Past the start's rounding, the first surface is the far side: t ~ 2 (the centre
            // is at t = 1 and the cube is convex) or more for rays from edges and corners.
            assert!(
                h.t > 1.0 + 1e-3,
                "ray {i} {r:?} with tnear = {} hit at t = {} instead of the far side",
                r.tnear,
                h.t
            );
            compare(
                &format!("tilted cube, ray {i}"),
                &sc.tris,
                std::slice::from_ref(r),
                std::slice::from_ref(h),
            );
        } else {
            // With tnear = 0 the start itself may count (t within rounding of 0), or not.
            assert!(h.t < 1e-5 || h.t > 1.0 + 1e-3, "ray {i} {r:?}: {h:?}");
        }
    }
    assert_consistent("starting on a tilted cube", &rays, &res, 1e-6);
}

/// With `tnear < 0` (an interval starting behind the origin, which `Ray::is_traceable`
/// accepts), a flat axis-aligned triangle behind the origin is found at its negative `t`, also
/// with `tnear = -inf` and with an interval wholly behind the origin. Its box has zero
/// thickness, so entry and exit are equal: the box test must widen the exit toward +inf
/// whatever its sign (multiplying a negative exit by 1 + 2 gamma(3) would move it before the
/// entry and cull the box).
#[test]
fn negative_tnear_finds_flat_triangles_behind_the_origin() {
    let tri = mesh(
        vec![[-2.0, -2.0, 0.0], [2.0, -2.0, 0.0], [2.0, 2.0, 0.0]],
        vec![[0, 1, 2]],
    );
    let sc = one(&tri);
    let rays = [
        ray([1.0, 0.0, 1.0], [0.0, 0.0, 1.0], -2.0, f32::INFINITY),
        ray(
            [1.0, 0.0, 1.0],
            [0.1, 0.2, 1.0],
            f32::NEG_INFINITY,
            f32::INFINITY,
        ),
        ray([1.0, 0.0, 1.0], [0.0, 0.0, 1.0], -5.0, -0.5),
    ];
    let res = trace_every_way(&sc.ctx, &rays);
    assert_clean("behind the origin", &sc, &rays, &res);
    assert_matches_reference("behind the origin", &sc, &rays, &res);
    assert_eq!(hits(&res), 3);
}

/// A ray with `tnear = -inf` and a direction whose three components are all negative traces
/// with `RTA_OK` and agrees with the reference. Empty lanes of a wide node sit at +inf on both
/// sides, so for such a ray every axis gives entry = exit = -inf: the box test must still
/// count them as missed (the traversal clamps its limits to finite values), or the empty
/// child's index would be followed.
#[test]
fn tnear_minus_infinity_traces_cleanly() {
    let m = mesh(
        vec![
            [0.25, 1.0, 0.5],
            [1.0, -0.75, -0.5],
            [1.0, 1.0, -1.0],
            [1.0, -0.75, -0.25],
            [0.25, -0.5, 1.75],
            [-1.25, -1.25, -0.5],
        ],
        vec![[0, 1, 2], [3, 4, 5]],
    );
    let sc = one(&m);
    let r = ray(
        [0.0; 3],
        [-0.25, -0.5, -1.0],
        f32::NEG_INFINITY,
        f32::INFINITY,
    );
    let mut h = miss_hit();
    let s = unsafe { rta_trace(sc.ctx.0, &r, &mut h, 1, 0) };
    assert_eq!(s, RTA_OK, "rta_trace: {}", last_error(sc.ctx.0));
    let rays = [r];
    let res = trace_every_way(&sc.ctx, &rays);
    assert_clean("tnear = -inf", &sc, &rays, &res);
    assert_matches_reference("tnear = -inf", &sc, &rays, &res);
}

// ----- axis-parallel rays, +0.0 and -0.0 -----------------------------------------------------------

#[test]
fn axis_parallel_rays_with_signed_zero_components() {
    // A cube and a flat quad; axis-parallel rays in all six directions with every combination
    // of +0.0 / -0.0 in the other components, from origins inside, outside, and on the planes
    // of box faces strictly inside the geometry (not on its outer border).
    let cube_m = cube();
    let quad = flat_grid(2, 2.0);
    let sc = build(&[
        (&cube_m, RTA_MOTION_STATIC, IDENTITY),
        (&quad, RTA_MOTION_STATIC, IDENTITY),
    ]);
    let mut rays = Vec::new();
    let coords = [0.25f32, 0.5, 0.75, 0.0, 1.0];
    for axis in 0..3 {
        for sign in [1.0f32, -1.0] {
            for zeros in 0..4 {
                for &a in &coords {
                    for &b in &coords[..3] {
                        for start in [-3.0f32, 0.5, 4.0] {
                            let mut o = [a, b, a];
                            o[axis] = start;
                            o[(axis + 1) % 3] = a;
                            o[(axis + 2) % 3] = b;
                            let mut d = [0.0f32; 3];
                            d[(axis + 1) % 3] = if zeros & 1 == 0 { 0.0 } else { -0.0 };
                            d[(axis + 2) % 3] = if zeros & 2 == 0 { 0.0 } else { -0.0 };
                            d[axis] = sign * [1.0, 0.5, 3.0][zeros % 3];
                            rays.push(ray(o, d, 0.0, f32::INFINITY));
                        }
                    }
                }
            }
        }
    }
    // Origins exactly on the cube's face planes (x = 0, say) but on its boundary edges are
    // excluded above (coordinates 0 and 1 appear only as `a`, i.e. on one axis).
    let res = check("axis-parallel", &sc, &rays);
    assert!(hits(&res) > rays.len() / 3);
    // Inside the cube every axis-parallel ray hits a face.
    for (i, (r, h)) in rays.iter().zip(&res.single).enumerate() {
        let o = [r.org_x, r.org_y, r.org_z];
        if o.iter().all(|&c| c > 0.0 && c < 1.0) {
            assert!(
                h.instance_id == 0,
                "ray {i} {r:?} from inside the cube: {h:?}"
            );
        }
    }
}

/// A ray lying exactly in the plane of a box face (an axis-parallel ray whose origin coordinate
/// equals the face's) must get the same answer whatever the sign of its zero direction
/// components, from single rays and packets alike. (With a huge finite reciprocal for zero
/// components, `(box.max - org) * rcp` is `+-0`, and a naive slab test closes the slab by the
/// sign of that zero; found while writing this test, fixed meanwhile.) The rays go straight
/// down onto the border of a flat square, where the reference hits on the edge.
#[test]
fn ray_in_a_box_face_plane_does_not_depend_on_the_sign_of_zero() {
    let m = flat_grid(1, 0.0);
    let sc = one(&m);
    let mut rays = Vec::new();
    for (x, y) in [(2.0f32, 0.0f32), (-2.0, 0.5), (0.5, 2.0), (-0.5, -2.0)] {
        for z in [0.0f32, -0.0] {
            rays.push(ray([x, y, 1.875], [z, z, -0.375], 0.0, f32::INFINITY));
        }
    }
    let res = trace_every_way(&sc.ctx, &rays);
    assert_clean("face plane", &sc, &rays, &res);
    assert_consistent("face plane", &rays, &res, 0.0);
    for pair in res.single.chunks(2) {
        assert_eq!(
            pair[0].t.to_bits(),
            pair[1].t.to_bits(),
            "+0.0 and -0.0 differ: {pair:?}"
        );
    }
    assert_matches_reference("face plane", &sc, &rays, &res);
    // The border belongs to the square (edges are inclusive): every ray hits it at t = 5.
    for (i, h) in res.single.iter().enumerate() {
        assert_eq!(h.t, 5.0, "ray {i} {:?}: {h:?}", rays[i]);
    }
}

// ----- rays along triangle edges ------------------------------------------------------------------

#[test]
fn rays_along_triangle_edges() {
    // A tilted triangle fan and a cube. Rays run exactly along edges (in the triangles'
    // planes), and cross edges exactly (perpendicular-ish, through shared edges).
    let fan = mesh(
        vec![
            [0.0, 0.0, 0.5],
            [2.0, 0.0, 0.0],
            [1.0, 2.0, 1.0],
            [-1.0, 1.5, 0.75],
            [-1.5, -1.0, 0.25],
        ],
        vec![[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]],
    );
    let cube_m = cube();
    let off = [1.0, 0.0, 0.0, 4.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    let sc = build(&[
        (&fan, RTA_MOTION_STATIC, IDENTITY),
        (&cube_m, RTA_MOTION_STATIC, off),
    ]);
    let mut along = Vec::new();
    let mut across = Vec::new();
    for (m, place) in [(&fan, IDENTITY), (&cube_m, off)] {
        for t in &m.triangles {
            let v = t.map(|k| xform(&place, m.vertices[k as usize]));
            for (a, b) in [(0, 1), (1, 2), (2, 0)] {
                let d = [0, 1, 2].map(|k| v[b][k] - v[a][k]);
                // From before the edge's start, along it; and from its start.
                along.push(ray(
                    [0, 1, 2].map(|k| v[a][k] - d[k]),
                    d,
                    0.0,
                    f32::INFINITY,
                ));
                along.push(ray(v[a], d, 0.0, f32::INFINITY));
                let mid = [0, 1, 2].map(|k| 0.5 * (v[a][k] + v[b][k]));
                if place == off {
                    // Through the edge's midpoint toward the cube's centre: the ray enters the
                    // cube exactly at the edge.
                    let c = [4.5, 0.5, 0.5];
                    let o = [0, 1, 2].map(|k| mid[k] + 2.0 * (mid[k] - c[k]));
                    across.push(through(o, mid));
                } else {
                    across.push(through([mid[0] + 0.31, mid[1] - 0.17, mid[2] + 3.0], mid));
                    across.push(through([mid[0] - 0.2, mid[1] + 0.45, mid[2] - 3.0], mid));
                }
            }
        }
    }
    let res = trace_every_way(&sc.ctx, &along);
    assert_clean("along edges", &sc, &along, &res);
    eprintln!("rays along edges: {} of {} hit", hits(&res), along.len());
    let res = check("across edges", &sc, &across);
    // The cube is closed: every ray entering it through the middle of an edge hits it there.
    for (i, (r, h)) in across.iter().zip(&res.single).enumerate() {
        if r.org_x > 3.0 {
            assert!(
                h.instance_id == 1 && h.t <= 1.0 + 1e-5,
                "ray {i} {r:?} slipped through the cube's edge: {h:?}"
            );
        }
    }
}

// ----- degenerate rays ---------------------------------------------------------------------------

#[test]
fn degenerate_rays_miss_cleanly() {
    let m = cube();
    let sc = one(&m);
    let (nan, inf) = (f32::NAN, f32::INFINITY);
    let o = [0.5, 0.5, 3.0];
    let d = [0.0, 0.0, -1.0];
    let rays = vec![
        ray(o, [0.0, 0.0, 0.0], 0.0, inf),
        ray(o, [-0.0, -0.0, -0.0], 0.0, inf),
        ray(o, [nan, 0.0, -1.0], 0.0, inf),
        ray(o, [0.0, 0.0, -inf], 0.0, inf),
        ray(o, [1e-45, 0.0, -1e-45], 0.0, inf),
        ray([nan, 0.5, 3.0], d, 0.0, inf),
        ray([0.5, inf, 3.0], d, 0.0, inf),
        ray([0.5, 0.5, -inf], [0.0, 0.0, 1.0], 0.0, inf),
        ray(o, d, 2.5, 2.5),
        ray(o, d, 3.0, 1.0),
        ray(o, d, nan, inf),
        ray(o, d, 0.0, nan),
        ray(o, d, inf, inf),
        ray(o, d, -inf, -inf),
        ray(o, d, 0.0, 0.0),
        ray(o, d, 0.0, -1.0),
    ];
    let res = trace_every_way(&sc.ctx, &rays);
    assert_clean("degenerate rays", &sc, &rays, &res);
    for (i, r) in rays.iter().enumerate() {
        if i == 4 {
            // A subnormal but non-zero direction is an ordinary ray: compare it.
            continue;
        }
        assert!(
            res.single[i].instance_id == RTA_INVALID_ID && res.occ[i] == 0,
            "degenerate ray {i} {r:?}: {:?} occluded {}",
            res.single[i],
            res.occ[i]
        );
    }
    assert_consistent("degenerate rays", &rays, &res, 0.0);
}

// ----- a deep tree -----------------------------------------------------------------------------------

#[test]
fn exponentially_spaced_triangles_make_a_deep_tree() {
    // Triangles at x = 1.5^i (i < 45, up to ~1e8) of width proportional to their position:
    // binned SAH peels them off one at a time, the deepest possible chain.
    let mut v = Vec::new();
    let mut t = Vec::new();
    for i in 0..45 {
        let x = 1.5f32.powi(i);
        let w = 0.25 * x;
        let b = v.len() as u32;
        v.extend([[x, -w, -1.0], [x + w, -w, 1.0], [x, w, 0.0]]);
        t.push([b, b + 1, b + 2]);
    }
    let m = mesh(v, t);
    let sc = one(&m);
    let mut rays = Vec::new();
    for i in (0..45).step_by(2) {
        let x = 1.5f32.powi(i);
        rays.push(ray(
            [x + 0.05 * x, 0.0, 10.0 * x],
            [0.0, 0.0, -x],
            0.0,
            f32::INFINITY,
        ));
        rays.push(ray([-1.0, 0.01, 0.0], [1.0, 0.0, 0.0], 0.0, f32::INFINITY));
        rays.push(ray([1e30, 0.0, 0.0], [-1.0, 0.0, 0.01], 0.0, f32::INFINITY));
    }
    let res = check("deep chain", &sc, &rays);
    assert!(hits(&res) >= 20);
}

// ----- instance boxes --------------------------------------------------------------------------

/// A ray through a corner vertex of a transformed instance gets the same answer from
/// `rta_trace` alone as from `rta_trace_packet` next to a ray that enters the instance
/// (README: single rays and packets agree), and agrees with the reference. The instance's
/// world box is the object box's corners transformed in single precision, so it need not
/// contain the vertex where the ray, transformed into object space, meets it; the top level
/// pads it by a few ulps so as not to cull the instance. The scene: the flat 7 x 1 grid over [-2, 2]^2 at
/// z = 0, placed with `PLACE`; ray R aims at the world position of the corner (2, -2, 0), R0
/// from the same origin at that of (0, 0, 0).
#[test]
fn ray_through_an_instance_corner_is_hit_alike_by_single_rays_and_packets() {
    const PLACE: [f32; 12] = [
        0.14597225,
        -0.58707297,
        -0.45901015,
        1.8743019,
        1.4522164,
        0.10812188,
        0.03174197,
        -2.9433484,
        -0.0739165,
        0.96487236,
        -0.28283998,
        -1.4827995,
    ];
    let mut v = Vec::new();
    for y in [-2.0f32, 2.0] {
        for i in 0..8 {
            v.push([-2.0 + 4.0 * i as f32 / 7.0, y, 0.0]);
        }
    }
    let mut t = Vec::new();
    for i in 0..7u32 {
        t.push([i, i + 1, i + 9]);
        t.push([i, i + 9, i + 8]);
    }
    let m = mesh(v, t);
    let sc = build(&[(&m, RTA_MOTION_STATIC, PLACE)]);
    let o = [0.5350518f32, 2.1155877, -3.8378792];
    let r = ray(o, [2.8053405, -2.370747, 0.27750182], 0.0, f32::INFINITY);
    let c = xform(&PLACE, [0.0; 3]);
    let r0 = ray(
        o,
        [c[0] - o[0], c[1] - o[1], c[2] - o[2]],
        0.0,
        f32::INFINITY,
    );
    let rays = [r0, r];
    let res = trace_every_way(&sc.ctx, &rays);
    assert_clean("instance corner", &sc, &rays, &res);
    assert_matches_reference("instance corner", &sc, &rays, &res);
    let single = sc.ctx.trace(&[r])[0];
    let packed = sc.ctx.trace_packets(&rays, 2)[1];
    assert_eq!(
        single.t.to_bits(),
        packed.t.to_bits(),
        "rta_trace {single:?} vs rta_trace_packet {packed:?}"
    );
    assert_consistent("instance corner", &rays, &res, 0.0);
}
