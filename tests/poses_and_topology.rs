//! Pose switching (`rta_set_instance_object`: an instance pointed at another prebuilt object,
//! reference 4.3) and topology changes (`rta_replace_triangles`: a dynamic object given a new
//! mesh), through the C ABI, against the brute-force reference on real meshes.

mod common;

use common::*;
use rtanim::ffi::*;
use rtanim::io::{load_md2, MeshData};

fn reference(mesh: &MeshData, m: &[f32; 12], inst: RtaInstanceId) -> Vec<RefTri> {
    world_triangles(mesh, m)
        .into_iter()
        .enumerate()
        .map(|(p, t)| (t, p as u32, inst))
        .collect()
}

fn shifted(x: f32) -> [f32; 12] {
    let mut m = IDENTITY;
    m[3] = x;
    m
}

fn world_bounds(tris: &[RefTri]) -> ([f32; 3], [f32; 3]) {
    let v: Vec<[f32; 3]> = tris
        .iter()
        .flat_map(|t| t.0.iter().map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]))
        .collect();
    bounds(&v)
}

/// A crowd of faeries whose instances switch among prebuilt keyframe poses each frame, on
/// every engine: each frame traces as the brute force over the poses the instances show.
#[test]
fn a_crowd_switching_poses_traces_the_poses_it_shows() {
    let md2 = load_md2(scene_path("faerie.md2")).expect("faerie.md2");
    let poses: Vec<MeshData> = (0..6).map(|k| md2.frame_mesh(k * 30)).collect();
    let (lo, hi) = bounds(&poses[0].vertices);
    let width = hi[0] - lo[0];
    for accel in [RTA_ACCEL_BVH, RTA_ACCEL_KDTREE, RTA_ACCEL_GRID] {
        let ctx = Ctx::new(2);
        let objects: Vec<RtaObjectId> = poses
            .iter()
            .map(|p| ctx.add_mesh(accel, RTA_MOTION_STATIC, p))
            .collect();
        let places: Vec<[f32; 12]> = (0..4).map(|i| shifted(i as f32 * 0.7 * width)).collect();
        let instances: Vec<RtaInstanceId> = places
            .iter()
            .map(|m| ctx.instantiate(objects[0], m))
            .collect();
        ctx.end_frame();
        for frame in 1..4 {
            let mut tris = Vec::new();
            for (i, (&inst, m)) in instances.iter().zip(&places).enumerate() {
                let pose = (frame * 2 + i) % poses.len();
                ctx.ok(
                    unsafe { rta_set_instance_object(ctx.0, inst, objects[pose]) },
                    "set_instance_object",
                );
                tris.extend(reference(&poses[pose], m, inst));
            }
            ctx.end_frame();
            let (wlo, whi) = world_bounds(&tris);
            let mut rays = random_rays(wlo, whi, 300, frame as u64);
            rays.extend(camera_rays(wlo, whi, 24, 24));
            check_all_paths(&format!("accel {accel} frame {frame}"), &ctx, &tris, &rays);
        }
    }
}

#[test]
fn pose_switching_refuses_unknown_ids_and_changes_nothing() {
    let ctx = Ctx::new(1);
    let mesh = load_mesh("camel.off");
    let a = ctx.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &mesh);
    let b = ctx.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &mesh);
    let inst = ctx.instantiate(a, &IDENTITY);
    ctx.end_frame();
    let cases = [
        (inst + 5, b, RtaStatus::RTA_ERROR_UNKNOWN_ID, "instance"),
        (inst, b + 5, RtaStatus::RTA_ERROR_UNKNOWN_ID, "object"),
        (
            inst,
            RTA_INVALID_ID,
            RtaStatus::RTA_ERROR_UNKNOWN_ID,
            "object",
        ),
    ];
    for (i, o, status, word) in cases {
        assert_eq!(unsafe { rta_set_instance_object(ctx.0, i, o) }, status);
        assert!(last_error(ctx.0).contains(word), "{}", last_error(ctx.0));
    }
    // The open object cannot be shown yet; a deleted one no more.
    let mut open = RTA_INVALID_ID;
    unsafe { rta_begin_object(ctx.0, RTA_ACCEL_BVH, RTA_MOTION_STATIC, &mut open) };
    assert_eq!(
        unsafe { rta_set_instance_object(ctx.0, inst, open) },
        RtaStatus::RTA_ERROR_INVALID_OPERATION
    );
    unsafe { rta_end_object(ctx.0) };
    ctx.ok(unsafe { rta_delete_object(ctx.0, b) }, "delete");
    assert_eq!(
        unsafe { rta_set_instance_object(ctx.0, inst, b) },
        RtaStatus::RTA_ERROR_UNKNOWN_ID
    );
    ctx.end_frame();
    let (lo, hi) = bounds(&mesh.vertices);
    let rays = camera_rays(lo, hi, 12, 12);
    let hits = ctx.trace(&rays);
    assert!(hits.iter().any(|h| h.object_id == a));
    assert!(hits
        .iter()
        .all(|h| h.instance_id == RTA_INVALID_ID || (h.object_id == a && h.instance_id == inst)));
    assert_eq!(
        unsafe { rta_set_instance_object(std::ptr::null_mut(), inst, a) },
        RtaStatus::RTA_ERROR_INVALID_ARGUMENT
    );
}

fn replace(ctx: &Ctx, obj: RtaObjectId, m: &MeshData) -> RtaStatus {
    unsafe {
        rta_replace_triangles(
            ctx.0,
            obj,
            m.vertices.as_ptr() as *const f32,
            m.vertices.len() as u32,
            m.triangles.as_ptr() as *const u32,
            m.triangles.len() as u32,
        )
    }
}

/// A dynamic object changes topology twice (a torus, then the camel, then the armadillo
/// moved by `update_vertices` in the same frame), on every engine, under two instances.
#[test]
fn a_dynamic_object_takes_a_new_mesh_at_the_next_frame() {
    let torus = rtanim::geometry::shapes::torus(24, 12, 1.0, 0.3);
    let camel = load_mesh("camel.off");
    let armadillo = load_mesh("armadillo.off");
    for accel in [RTA_ACCEL_BVH, RTA_ACCEL_KDTREE, RTA_ACCEL_GRID] {
        let ctx = Ctx::new(2);
        let obj = ctx.add_mesh(accel, RTA_MOTION_DYNAMIC, &torus);
        let (m0, m1) = (IDENTITY, shifted(1.5));
        let i0 = ctx.instantiate(obj, &m0);
        let i1 = ctx.instantiate(obj, &m1);
        ctx.end_frame();
        ctx.ok(replace(&ctx, obj, &camel), "replace with the camel");
        // Held until the commit: the frame still shows the torus.
        let (lo, hi) = bounds(&torus.vertices);
        let before = ctx.trace(&camera_rays(lo, hi, 8, 8));
        assert!(before.iter().any(|h| h.instance_id != RTA_INVALID_ID));
        ctx.end_frame();
        let mut tris = reference(&camel, &m0, i0);
        tris.extend(reference(&camel, &m1, i1));
        let (wlo, whi) = world_bounds(&tris);
        let mut rays = random_rays(wlo, whi, 150, 3);
        rays.extend(camera_rays(wlo, whi, 16, 16));
        check_all_paths(&format!("accel {accel} camel"), &ctx, &tris, &rays);

        // A new mesh and its vertices moved in the same frame: the moved ones count.
        ctx.ok(replace(&ctx, obj, &armadillo), "replace with the armadillo");
        let wrong = unsafe {
            rta_update_vertices(
                ctx.0,
                obj,
                camel.vertices.as_ptr() as *const f32,
                camel.vertices.len() as u32,
            )
        };
        assert_eq!(
            wrong,
            RtaStatus::RTA_ERROR_INVALID_ARGUMENT,
            "old vertex count"
        );
        let mut moved = armadillo.clone();
        for v in &mut moved.vertices {
            v[1] += 0.25;
        }
        ctx.ok(
            unsafe {
                rta_update_vertices(
                    ctx.0,
                    obj,
                    moved.vertices.as_ptr() as *const f32,
                    moved.vertices.len() as u32,
                )
            },
            "update_vertices of the new mesh",
        );
        ctx.end_frame();
        let mut tris = reference(&moved, &m0, i0);
        tris.extend(reference(&moved, &m1, i1));
        let (wlo, whi) = world_bounds(&tris);
        let mut rays = random_rays(wlo, whi, 150, 4);
        rays.extend(camera_rays(wlo, whi, 16, 16));
        check_all_paths(&format!("accel {accel} armadillo"), &ctx, &tris, &rays);
        let mut stats: RtaObjectStats = unsafe { std::mem::zeroed() };
        ctx.ok(unsafe { rta_object_stats(ctx.0, obj, &mut stats) }, "stats");
        assert_eq!(stats.triangles as usize, armadillo.triangles.len());
    }
}

#[test]
fn topology_changes_refuse_bad_input_and_change_nothing() {
    let ctx = Ctx::new(1);
    let torus = rtanim::geometry::shapes::torus(12, 8, 1.0, 0.3);
    let fixed = ctx.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_DEFORMABLE, &torus);
    let dynamic = ctx.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_DYNAMIC, &torus);
    ctx.instantiate(dynamic, &IDENTITY);
    ctx.end_frame();
    let (lo, hi) = bounds(&torus.vertices);
    let rays = camera_rays(lo, hi, 16, 16);
    let before = ctx.trace(&rays);
    assert_eq!(
        replace(&ctx, fixed, &torus),
        RtaStatus::RTA_ERROR_INVALID_OPERATION
    );
    assert!(
        last_error(ctx.0).contains("dynamic"),
        "{}",
        last_error(ctx.0)
    );
    assert_eq!(
        replace(&ctx, dynamic + 9, &torus),
        RtaStatus::RTA_ERROR_UNKNOWN_ID
    );
    let mut bad = torus.clone();
    bad.triangles[3][1] = bad.vertices.len() as u32;
    assert_eq!(
        replace(&ctx, dynamic, &bad),
        RtaStatus::RTA_ERROR_INVALID_ARGUMENT
    );
    let mut nan = torus.clone();
    nan.vertices[2][0] = f32::NAN;
    assert_eq!(
        replace(&ctx, dynamic, &nan),
        RtaStatus::RTA_ERROR_INVALID_ARGUMENT
    );
    let null =
        unsafe { rta_replace_triangles(ctx.0, dynamic, std::ptr::null(), 3, std::ptr::null(), 1) };
    assert_eq!(null, RtaStatus::RTA_ERROR_INVALID_ARGUMENT);
    assert!(last_error(ctx.0).contains("NULL"), "{}", last_error(ctx.0));
    assert_eq!(
        unsafe {
            rta_replace_triangles(
                std::ptr::null_mut(),
                dynamic,
                std::ptr::null(),
                0,
                std::ptr::null(),
                0,
            )
        },
        RtaStatus::RTA_ERROR_INVALID_ARGUMENT
    );
    // Nothing changed: the next frame traces as the last.
    ctx.end_frame();
    let after = ctx.trace(&rays);
    for (a, b) in before.iter().zip(&after) {
        assert_eq!(a.t.to_bits(), b.t.to_bits());
        assert_eq!((a.prim_id, a.instance_id), (b.prim_id, b.instance_id));
    }
    // An empty mesh is a valid new topology: the object then shows nothing.
    let empty = MeshData::default();
    ctx.ok(replace(&ctx, dynamic, &empty), "replace with nothing");
    ctx.end_frame();
    assert!(ctx
        .trace(&rays)
        .iter()
        .all(|h| h.instance_id == RTA_INVALID_ID));
}
