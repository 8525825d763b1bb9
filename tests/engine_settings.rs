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
    // Other engines' builders, and a value no engine has.
    for build in [RTA_BUILD_KD_EXACT_SAH, RTA_BUILD_GRID_BOUNDS, 34] {
        let s = unsafe { rta_object_set_build(c.0, id, build) };
        assert_eq!(s, RtaStatus::RTA_ERROR_INVALID_ARGUMENT, "build {build}");
    }
    assert!(
        last_error(c.0).contains("34 is not an RtaBuild value"),
        "{}",
        last_error(c.0)
    );
}

/// kd-trees have no refit: their moving objects rebuild by default, and every update but
/// rebuilding is refused by name, as are the BVH's builders.
#[test]
fn a_kd_tree_object_rebuilds_and_refuses_refits_and_bvh_builders() {
    rebuilds_only(
        RTA_ACCEL_KDTREE,
        [RTA_BUILD_KD_EXACT_SAH, RTA_BUILD_KD_BINNED_SAH],
        "RTA_BUILD_KD_EXACT_SAH",
    );
}

/// Grids likewise: rebuilt whenever they change, insertion by overlap for static objects
/// and by bounds for moving ones; BVH and kd-tree builders refused by name.
#[test]
fn a_grid_object_rebuilds_and_refuses_refits_and_other_builders() {
    rebuilds_only(
        RTA_ACCEL_GRID,
        [RTA_BUILD_GRID_OVERLAP, RTA_BUILD_GRID_BOUNDS],
        "RTA_BUILD_GRID_BOUNDS",
    );
    let c = Ctx::new(1);
    let grid = c.add_mesh(RTA_ACCEL_GRID, RTA_MOTION_STATIC, &quad());
    let s = unsafe { rta_object_set_build(c.0, grid, RTA_BUILD_KD_EXACT_SAH) };
    assert_eq!(s, RtaStatus::RTA_ERROR_INVALID_ARGUMENT);
    // Options apply to built grids at the next frame, which rebuilds them.
    c.ok(
        unsafe { rta_object_set_grid_options(c.0, grid, 8.0, 0) },
        "grid options",
    );
    c.instantiate(grid, &common::IDENTITY);
    c.end_frame();
    let (cells, _) = built_so_far(&c, grid);
    assert!(
        cells >= 8,
        "{cells} cells for two triangles at 8 per triangle"
    );
}

/// An engine with no refit: static objects get `builds[0]`, moving ones `builds[1]` (the
/// fastest, as they rebuild whenever they change); refits are refused with a message naming
/// what it supports, and so are BVH builders (the message names `named`).
fn rebuilds_only(accel: RtaAccel, builds: [RtaBuild; 2], named: &str) {
    let c = Ctx::new(1);
    let mesh = quad();
    let fixed = c.add_mesh(accel, RTA_MOTION_STATIC, &mesh);
    let deformable = c.add_mesh(accel, RTA_MOTION_DEFORMABLE, &mesh);
    let dynamic = c.add_mesh(accel, RTA_MOTION_DYNAMIC, &mesh);
    for (id, build, update) in [
        (fixed, builds[0], RTA_UPDATE_DEFAULT),
        (deformable, builds[1], RTA_UPDATE_REBUILD),
        (dynamic, builds[1], RTA_UPDATE_REBUILD),
    ] {
        let s = stats(&c, id);
        assert_eq!(
            (s.accel, s.build, s.update),
            (accel, build, update),
            "object {id}"
        );
    }
    let engine = if accel == RTA_ACCEL_GRID {
        "RTA_ACCEL_GRID"
    } else {
        "RTA_ACCEL_KDTREE"
    };
    for update in [
        RTA_UPDATE_REFIT,
        RTA_UPDATE_REFIT_OR_REBUILD,
        RTA_UPDATE_ASYNC_REBUILD,
    ] {
        let s = unsafe { rta_object_set_update(c.0, deformable, update) };
        assert_eq!(s, RtaStatus::RTA_ERROR_INVALID_ARGUMENT, "update {update}");
        let msg = last_error(c.0);
        assert!(
            msg.starts_with(&format!("{engine} objects do not support RTA_UPDATE_"))
                && msg.ends_with("they support RTA_UPDATE_DEFAULT, RTA_UPDATE_REBUILD"),
            "{msg}"
        );
    }
    c.ok(
        unsafe { rta_object_set_update(c.0, deformable, RTA_UPDATE_REBUILD) },
        "rebuild",
    );
    for build in [RTA_BUILD_SWEEP_SAH, RTA_BUILD_BINNED_SAH, RTA_BUILD_MORTON] {
        let s = unsafe { rta_object_set_build(c.0, fixed, build) };
        assert_eq!(s, RtaStatus::RTA_ERROR_INVALID_ARGUMENT, "build {build}");
        assert!(last_error(c.0).contains(named));
    }
    for build in builds {
        c.ok(
            unsafe { rta_object_set_build(c.0, fixed, build) },
            "own builder",
        );
    }
}

fn built_so_far(c: &Ctx, id: RtaObjectId) -> (u64, u64) {
    let (mut nodes, mut refs) = (0u64, 0u64);
    c.ok(
        unsafe { rta_object_built_so_far(c.0, id, &mut nodes, &mut refs) },
        "built_so_far",
    );
    (nodes, refs)
}

/// A lazy kd-tree object builds what rays reach, which `rta_object_built_so_far` shows
/// growing; an eager one is built whole; the BVH refuses lazy builds by name.
#[test]
fn lazy_builds_grow_as_rays_reach_them() {
    let c = Ctx::new(2);
    let mesh = common::torus(200, 100, 2.0, 0.6);
    let eager = c.add_mesh(RTA_ACCEL_KDTREE, RTA_MOTION_STATIC, &mesh);
    let id = c.add_mesh_with(
        RTA_ACCEL_KDTREE,
        RTA_MOTION_STATIC,
        RTA_BUILD_DEFAULT,
        true,
        &mesh,
    );
    let (_, eager_refs) = built_so_far(&c, eager);
    assert!(eager_refs >= mesh.triangles.len() as u64);
    let (_, refs0) = built_so_far(&c, id);
    assert_eq!(
        refs0, 0,
        "nothing below the lazy top is built before a ray comes"
    );
    c.instantiate(id, &common::IDENTITY);
    c.end_frame();
    // One ray through the torus's tube builds the cells it crosses, not all of them.
    let ray = common::ray([2.0, -5.0, 0.0], [0.0, 1.0, 0.0], 0.0, f32::INFINITY);
    let hit = c.trace(&[ray]);
    assert!(hit[0].t.is_finite());
    let (nodes1, refs1) = built_so_far(&c, id);
    assert!(
        refs1 > 0 && refs1 < eager_refs / 2,
        "{refs1} of {eager_refs}"
    );
    assert!(nodes1 > 0);
    // A BVH object cannot be lazy; 0 is accepted by every engine.
    let bvh = c.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &quad());
    let s = unsafe { rta_object_set_lazy_build(c.0, bvh, 1) };
    assert_eq!(s, RtaStatus::RTA_ERROR_INVALID_ARGUMENT);
    assert!(last_error(c.0).contains("RTA_ACCEL_BVH objects are always built eagerly"));
    c.ok(
        unsafe { rta_object_set_lazy_build(c.0, bvh, 0) },
        "eager bvh",
    );
    // Turning laziness off rebuilds the object whole at the next frame.
    c.ok(
        unsafe { rta_object_set_lazy_build(c.0, id, 0) },
        "eager again",
    );
    c.end_frame();
    assert!(built_so_far(&c, id).1 >= mesh.triangles.len() as u64);
}
