//! Watertightness through the whole pipeline: from inside a closed mesh every ray must hit,
//! including rays aimed exactly at shared vertices and edges, where a non-watertight test
//! lets rays slip between the triangles.

mod common;

use common::*;
use rtanim::ffi::*;

/// Rays from points on the torus's core circle (inside the tube) toward every vertex and
/// every edge midpoint of the mesh.
fn inside_rays(n: usize, m: usize, big: f32, mesh: &rtanim::io::MeshData) -> Vec<RtaRay> {
    let mut rays = Vec::new();
    for i in 0..n {
        let a = (i as f32 + 0.5) / n as f32 * std::f32::consts::TAU;
        let o = [big * a.cos(), 0.0, big * a.sin()];
        // Targets on the ring of the tube nearest to this origin: vertices and edge midpoints.
        for t in &mesh.triangles {
            let vs = [
                mesh.vertices[t[0] as usize],
                mesh.vertices[t[1] as usize],
                mesh.vertices[t[2] as usize],
            ];
            let near = vs.iter().all(|p| {
                (p[0] - o[0]).powi(2) + (p[2] - o[2]).powi(2)
                    < (2.5 * big * std::f32::consts::PI / n as f32).powi(2) + 1.0
            });
            if !near {
                continue;
            }
            for k in 0..3 {
                let (p, q) = (vs[k], vs[(k + 1) % 3]);
                rays.push(ray(o, sub(p, o), 0.0, f32::INFINITY));
                let mid = [
                    0.5 * (p[0] + q[0]),
                    0.5 * (p[1] + q[1]),
                    0.5 * (p[2] + q[2]),
                ];
                rays.push(ray(o, sub(mid, o), 0.0, f32::INFINITY));
            }
        }
    }
    let _ = m;
    rays
}

fn all_hit(ctx: &Ctx, rays: &[RtaRay], what: &str) {
    let hits = ctx.trace(rays);
    let missed = hits
        .iter()
        .filter(|h| h.instance_id == RTA_INVALID_ID)
        .count();
    assert_eq!(
        missed,
        0,
        "{what}: {missed} of {} rays from inside the closed mesh slipped through",
        rays.len()
    );
    let packed = ctx.trace_packets(rays, 64);
    let missed = packed
        .iter()
        .filter(|h| h.instance_id == RTA_INVALID_ID)
        .count();
    assert_eq!(missed, 0, "{what} (packets): {missed} rays slipped through");
    let occ = ctx.occluded(rays);
    assert!(
        occ.iter().all(|&o| o == 1),
        "{what}: an inside ray was not occluded"
    );
}

#[test]
fn no_ray_slips_through_shared_vertices_and_edges() {
    let (n, m, big) = (48, 24, 2.0);
    let mesh = torus(n, m, big, 0.6);
    let rays = inside_rays(n, m, big, &mesh);
    assert!(rays.len() > 10_000);
    let ctx = Ctx::new(1);
    let obj = ctx.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &mesh);
    ctx.instantiate(obj, &IDENTITY);
    ctx.end_frame();
    all_hit(&ctx, &rays, "identity instance");

    // The same rays through a rotated, scaled instance: rays are transformed into object space,
    // where they no longer pass exactly through the vertices, but still must not leak.
    let m4 = [0.0, -2.0, 0.0, 1.0, 2.0, 0.0, 0.0, -3.0, 0.0, 0.0, 2.0, 0.5];
    let ctx2 = Ctx::new(1);
    let obj2 = ctx2.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &mesh);
    ctx2.instantiate(obj2, &m4);
    ctx2.end_frame();
    let moved: Vec<RtaRay> = rays
        .iter()
        .map(|r| {
            let o = xform(&m4, [r.org_x, r.org_y, r.org_z]);
            let e = xform(
                &m4,
                [r.org_x + r.dir_x, r.org_y + r.dir_y, r.org_z + r.dir_z],
            );
            ray(o, sub(e, o), 0.0, f32::INFINITY)
        })
        .collect();
    all_hit(&ctx2, &moved, "rotated scaled instance");
}

#[test]
fn axis_aligned_closed_box_has_no_cracks() {
    // A cube split into 2 triangles per face, rays from the centre to vertices, edge midpoints
    // and along the axes: axis-parallel directions with zero components.
    let v: Vec<[f32; 3]> = (0..8)
        .map(|i| [(i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32])
        .collect();
    let quads = [
        [0, 1, 3, 2],
        [4, 6, 7, 5],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 5, 7, 3],
    ];
    let mut mesh = rtanim::io::MeshData {
        vertices: v.clone(),
        triangles: Vec::new(),
    };
    for q in quads {
        mesh.triangles.push([q[0], q[1], q[2]]);
        mesh.triangles.push([q[0], q[2], q[3]]);
    }
    let ctx = Ctx::new(1);
    let obj = ctx.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &mesh);
    ctx.instantiate(obj, &IDENTITY);
    ctx.end_frame();
    let c = [0.5, 0.5, 0.5];
    let mut rays = Vec::new();
    for p in &v {
        rays.push(ray(c, sub(*p, c), 0.0, f32::INFINITY));
        for q in &v {
            let mid = [
                0.5 * (p[0] + q[0]),
                0.5 * (p[1] + q[1]),
                0.5 * (p[2] + q[2]),
            ];
            if mid != c {
                rays.push(ray(c, sub(mid, c), 0.0, f32::INFINITY));
            }
        }
    }
    for d in [
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ] {
        rays.push(ray(c, d, 0.0, f32::INFINITY));
        // From a corner of the box along an edge direction: inside the box's face planes.
        rays.push(ray([0.5, 0.0, 0.0], d, 0.0, f32::INFINITY));
    }
    let hits = ctx.trace(&rays);
    for (i, h) in hits.iter().enumerate() {
        // Rays along the box's edges lie in the faces' planes: hit or miss, never NaN.
        assert!(
            !h.t.is_nan() && !h.u.is_nan() && !h.ng_x.is_nan(),
            "ray {i}: {h:?}"
        );
    }
    let from_centre = rays
        .iter()
        .zip(&hits)
        .filter(|(r, _)| [r.org_x, r.org_y, r.org_z] == c);
    for (r, h) in from_centre {
        assert_ne!(
            h.instance_id,
            RTA_INVALID_ID,
            "ray from the centre toward {:?} slipped through",
            [r.dir_x, r.dir_y, r.dir_z]
        );
    }
}
