//! Per-engine settings through the C API: what an object's engine supports is accepted,
//! the rest is refused with a message naming the engine and what it supports, and
//! `rta_object_stats` reports the engine, builder and update actually in force.

mod common;

use common::{last_error, Ctx};
use rtanim::ffi::*;
use rtanim::io::MeshData;

fn quad() -> MeshData {
    MeshData {
        vertices: vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ],
        triangles: vec![[0, 1, 2], [0, 2, 3]],
    }
}

fn stats(c: &Ctx, id: RtaObjectId) -> RtaObjectStats {
    let mut s = std::mem::MaybeUninit::<RtaObjectStats>::zeroed();
    c.ok(
        unsafe { rta_object_stats(c.0, id, s.as_mut_ptr()) },
        "stats",
    );
    // SAFETY: written by the successful call.
    unsafe { s.assume_init() }
}

#[test]
fn stats_report_what_is_in_force() {
    let c = Ctx::new(1);
    let mesh = quad();
    let auto_static = c.add_mesh(RTA_ACCEL_AUTO, RTA_MOTION_STATIC, &mesh);
    let bvh_deformable = c.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_DEFORMABLE, &mesh);
    let auto_dynamic = c.add_mesh(RTA_ACCEL_AUTO, RTA_MOTION_DYNAMIC, &mesh);
    let morton = c.add_mesh_built(RTA_ACCEL_AUTO, RTA_MOTION_STATIC, RTA_BUILD_MORTON, &mesh);
    // AUTO reports the engine it chose; RTA_BUILD_DEFAULT the engine's default builder;
    // RTA_UPDATE_DEFAULT the motion's update, and itself for a static object.
    let want = [
        (auto_static, RTA_BUILD_BINNED_SAH, RTA_UPDATE_DEFAULT),
        (bvh_deformable, RTA_BUILD_BINNED_SAH, RTA_UPDATE_REFIT),
        (auto_dynamic, RTA_BUILD_BINNED_SAH, RTA_UPDATE_REBUILD),
        (morton, RTA_BUILD_MORTON, RTA_UPDATE_DEFAULT),
    ];
    for (id, build, update) in want {
        let s = stats(&c, id);
        assert_eq!(
            (s.accel, s.build, s.update),
            (RTA_ACCEL_BVH, build, update),
            "object {id}"
        );
    }
    // A new builder and update are reported once in force.
    unsafe {
        c.ok(
            rta_object_set_build(c.0, bvh_deformable, RTA_BUILD_SWEEP_SAH),
            "set_build",
        );
        c.ok(
            rta_object_set_update(c.0, bvh_deformable, RTA_UPDATE_REFIT_OR_REBUILD),
            "set_update",
        );
    }
    c.end_frame();
    let s = stats(&c, bvh_deformable);
    assert_eq!(
        (s.build, s.update),
        (RTA_BUILD_SWEEP_SAH, RTA_UPDATE_REFIT_OR_REBUILD)
    );
}

#[test]
fn a_static_object_refuses_every_update_but_the_default() {
    let c = Ctx::new(1);
    let id = c.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &quad());
    let before = stats(&c, id);
    for update in [
        RTA_UPDATE_REFIT,
        RTA_UPDATE_REBUILD,
        RTA_UPDATE_REFIT_OR_REBUILD,
        RTA_UPDATE_ASYNC_REBUILD,
    ] {
        let s = unsafe { rta_object_set_update(c.0, id, update) };
        assert_eq!(s, RtaStatus::RTA_ERROR_INVALID_ARGUMENT, "update {update}");
        let msg = last_error(c.0);
        assert!(
            msg.contains("static") && msg.contains("RTA_UPDATE_"),
            "update {update}: {msg}"
        );
        assert_eq!(stats(&c, id).update, before.update, "update {update}");
    }
    c.ok(
        unsafe { rta_object_set_update(c.0, id, RTA_UPDATE_DEFAULT) },
        "default update on a static object",
    );
}

#[test]
fn every_bvh_builder_and_update_is_accepted() {
    let c = Ctx::new(1);
    let id = c.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_DEFORMABLE, &quad());
    for build in [
        RTA_BUILD_DEFAULT,
        RTA_BUILD_SWEEP_SAH,
        RTA_BUILD_BINNED_SAH,
        RTA_BUILD_SPATIAL_MEDIAN,
        RTA_BUILD_MORTON,
    ] {
        c.ok(unsafe { rta_object_set_build(c.0, id, build) }, "set_build");
    }
    for update in [
        RTA_UPDATE_DEFAULT,
        RTA_UPDATE_REFIT,
        RTA_UPDATE_REBUILD,
        RTA_UPDATE_REFIT_OR_REBUILD,
        RTA_UPDATE_ASYNC_REBUILD,
    ] {
        c.ok(
            unsafe { rta_object_set_update(c.0, id, update) },
            "set_update",
        );
    }
    // Another engine's builder, and a value in the range kept for the grid's.
    for build in [RTA_BUILD_KD_EXACT_SAH, 32] {
        let s = unsafe { rta_object_set_build(c.0, id, build) };
        assert_eq!(s, RtaStatus::RTA_ERROR_INVALID_ARGUMENT, "build {build}");
    }
    assert!(
        last_error(c.0).contains("32 is not an RtaBuild value"),
        "{}",
        last_error(c.0)
    );
}

/// kd-trees have no refit: their moving objects rebuild by default, and every update but
/// rebuilding is refused by name, as are the BVH's builders.
#[test]
fn a_kd_tree_object_rebuilds_and_refuses_refits_and_bvh_builders() {
    let c = Ctx::new(1);
    let mesh = quad();
    let kd_static = c.add_mesh(RTA_ACCEL_KDTREE, RTA_MOTION_STATIC, &mesh);
    let kd_deformable = c.add_mesh(RTA_ACCEL_KDTREE, RTA_MOTION_DEFORMABLE, &mesh);
    let kd_dynamic = c.add_mesh(RTA_ACCEL_KDTREE, RTA_MOTION_DYNAMIC, &mesh);
    // Static objects get the exact build; moving ones, rebuilt whenever they change, the
    // fastest one.
    for (id, build, update) in [
        (kd_static, RTA_BUILD_KD_EXACT_SAH, RTA_UPDATE_DEFAULT),
        (kd_deformable, RTA_BUILD_KD_BINNED_SAH, RTA_UPDATE_REBUILD),
        (kd_dynamic, RTA_BUILD_KD_BINNED_SAH, RTA_UPDATE_REBUILD),
    ] {
        let s = stats(&c, id);
        assert_eq!(
            (s.accel, s.build, s.update),
            (RTA_ACCEL_KDTREE, build, update),
            "object {id}"
        );
    }
    for update in [
        RTA_UPDATE_REFIT,
        RTA_UPDATE_REFIT_OR_REBUILD,
        RTA_UPDATE_ASYNC_REBUILD,
    ] {
        let s = unsafe { rta_object_set_update(c.0, kd_deformable, update) };
        assert_eq!(s, RtaStatus::RTA_ERROR_INVALID_ARGUMENT, "update {update}");
        let msg = last_error(c.0);
        assert!(
            msg.starts_with("RTA_ACCEL_KDTREE objects do not support RTA_UPDATE_")
                && msg.ends_with("they support RTA_UPDATE_DEFAULT, RTA_UPDATE_REBUILD"),
            "{msg}"
        );
    }
    c.ok(
        unsafe { rta_object_set_update(c.0, kd_deformable, RTA_UPDATE_REBUILD) },
        "rebuild",
    );
    for build in [RTA_BUILD_SWEEP_SAH, RTA_BUILD_BINNED_SAH, RTA_BUILD_MORTON] {
        let s = unsafe { rta_object_set_build(c.0, kd_static, build) };
        assert_eq!(s, RtaStatus::RTA_ERROR_INVALID_ARGUMENT, "build {build}");
        assert!(last_error(c.0).contains("RTA_BUILD_KD_EXACT_SAH"));
    }
    for build in [RTA_BUILD_KD_BINNED_SAH, RTA_BUILD_KD_EXACT_SAH] {
        c.ok(
            unsafe { rta_object_set_build(c.0, kd_static, build) },
            "kd builder",
        );
    }
}
