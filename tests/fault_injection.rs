//! Failure at each step of a commit, injected (an allocation failure or a panic): the call
//! fails with a readable status, the committed frame traces bit for bit as before, nothing the
//! caller gave is lost, and a retry makes exactly the frame a commit without the fault makes.
//! (`rtanim::fault` arms one step on the calling thread; the C calls run on it.)

mod common;

use common::{camera_rays, last_error, Ctx};
use rtanim::fault::{self, Fault, STEPS};
use rtanim::ffi::*;
use rtanim::geometry::shapes::{sphere, torus};
use rtanim::io::MeshData;

const IDENTITY: [f32; 12] = [1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0.];

fn at(x: f32, y: f32) -> [f32; 12] {
    [1., 0., 0., x, 0., 1., 0., y, 0., 0., 1., 0.]
}

/// Every answer of the current frame to a fixed set of rays, as bytes (bit for bit).
fn snapshot(c: &Ctx) -> Vec<u8> {
    let rays = camera_rays([-4.0, -4.0, -2.0], [4.0, 4.0, 2.0], 24, 24);
    let mut out = Vec::new();
    for h in c.trace(&rays).iter().chain(&c.trace_packets(&rays, 64)) {
        for x in [h.t, h.u, h.v, h.ng_x, h.ng_y, h.ng_z] {
            out.extend(x.to_bits().to_le_bytes());
        }
        for x in [h.prim_id, h.object_id, h.instance_id] {
            out.extend(x.to_le_bytes());
        }
    }
    out.extend(c.occluded(&rays));
    out
}

fn moved(m: &MeshData, dz: f32) -> Vec<[f32; 3]> {
    m.vertices.iter().map(|v| [v[0], v[1], v[2] + dz]).collect()
}

/// A committed scene with every kind of object, then edits of every kind pending for the next
/// `rta_end_frame`: vertex updates (refit, rebuild, asynchronous rebuild), a builder change, a
/// moved, a removed and a new instance.
fn scene_with_pending_edits() -> Ctx {
    let c = Ctx::new(2);
    let (t, s) = (torus(24, 12, 1.0, 0.3), sphere(24, 0.8));
    let still = c.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &s);
    let refit = c.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_DEFORMABLE, &t);
    let rebuild = c.add_mesh(RTA_ACCEL_AUTO, RTA_MOTION_DYNAMIC, &s);
    let background = c.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_DEFORMABLE, &t);
    unsafe {
        let s = rta_object_set_update(c.0, background, RTA_UPDATE_ASYNC_REBUILD);
        c.ok(s, "set_update");
    }
    c.instantiate(still, &at(-2.5, -2.5));
    let moving = c.instantiate(refit, &at(2.5, -2.5));
    let removed = c.instantiate(rebuild, &at(-2.5, 2.5));
    c.instantiate(background, &at(2.5, 2.5));
    c.end_frame();
    unsafe {
        for (id, m, dz) in [
            (refit, &t, 0.25),
            (rebuild, &s, -0.5),
            (background, &t, 0.5),
        ] {
            let v = moved(m, dz);
            let s = rta_update_vertices(c.0, id, v.as_ptr() as *const f32, v.len() as u32);
            c.ok(s, "update_vertices");
        }
        c.ok(
            rta_object_set_build(c.0, still, RTA_BUILD_MORTON),
            "set_build",
        );
        c.ok(
            rta_set_transform(c.0, moving, at(1.5, -1.5).as_ptr()),
            "move",
        );
        c.ok(rta_remove_instance(c.0, removed), "remove");
    }
    c.instantiate(rebuild, &IDENTITY);
    c
}

/// What the status of a call failing at an armed step must be.
fn status_of(f: Fault) -> RtaStatus {
    match f {
        Fault::OutOfMemory => RtaStatus::RTA_ERROR_OUT_OF_MEMORY,
        Fault::Panic => RtaStatus::RTA_ERROR_INTERNAL,
    }
}

#[test]
fn a_commit_failing_at_any_step_changes_nothing_and_a_retry_commits() {
    let want = {
        let c = scene_with_pending_edits();
        c.end_frame();
        snapshot(&c)
    };
    for &step in STEPS.iter().filter(|s| s.starts_with("end_frame")) {
        for f in [Fault::OutOfMemory, Fault::Panic] {
            let c = scene_with_pending_edits();
            let before = snapshot(&c);
            fault::arm(step, f);
            let s = unsafe { rta_end_frame(c.0) };
            assert!(!fault::disarm(), "{step}: never reached");
            assert_eq!(s, status_of(f), "{step} {f:?}: {}", last_error(c.0));
            assert!(
                last_error(c.0).contains(step),
                "{step}: {}",
                last_error(c.0)
            );
            assert!(
                before == snapshot(&c),
                "{step} {f:?}: the committed frame changed"
            );
            c.end_frame();
            assert!(
                want == snapshot(&c),
                "{step} {f:?}: the retry made another frame"
            );
        }
    }
}

#[test]
fn an_object_failing_to_build_stays_open_with_its_triangles() {
    let mesh = torus(16, 8, 1.0, 0.25);
    let make = |c: &Ctx| -> RtaObjectId {
        let mut id = RTA_INVALID_ID;
        unsafe {
            let s = rta_begin_object(c.0, RTA_ACCEL_AUTO, RTA_MOTION_DEFORMABLE, &mut id);
            c.ok(s, "begin_object");
            let s = rta_push_triangles(
                c.0,
                mesh.vertices.as_ptr() as *const f32,
                mesh.vertices.len() as u32,
                mesh.triangles.as_ptr() as *const u32,
                mesh.triangles.len() as u32,
            );
            c.ok(s, "push_triangles");
        }
        id
    };
    let want = {
        let c = Ctx::new(1);
        let id = make(&c);
        c.ok(unsafe { rta_end_object(c.0) }, "end_object");
        c.instantiate(id, &IDENTITY);
        c.end_frame();
        snapshot(&c)
    };
    for &step in STEPS.iter().filter(|s| s.starts_with("end_object")) {
        for f in [Fault::OutOfMemory, Fault::Panic] {
            let c = Ctx::new(1);
            let id = make(&c);
            fault::arm(step, f);
            let s = unsafe { rta_end_object(c.0) };
            assert!(!fault::disarm(), "{step}: never reached");
            assert_eq!(s, status_of(f), "{step} {f:?}: {}", last_error(c.0));
            // Still open, with every triangle: the retry builds the same object.
            let mut stats = std::mem::MaybeUninit::<RtaObjectStats>::uninit();
            let s = unsafe { rta_object_stats(c.0, id, stats.as_mut_ptr()) };
            assert_eq!(
                s,
                RtaStatus::RTA_ERROR_INVALID_OPERATION,
                "{step}: not open"
            );
            c.ok(
                unsafe { rta_end_object(c.0) },
                "end_object after the failure",
            );
            c.instantiate(id, &IDENTITY);
            c.end_frame();
            assert!(
                want == snapshot(&c),
                "{step} {f:?}: the object lost triangles"
            );
        }
    }
}

/// The closest-hit distances of the probe rays, bit for bit (which triangle wins an exact tie
/// depends on the tree; the distance does not).
fn distances(c: &Ctx) -> Vec<u32> {
    let rays = camera_rays([-4.0, -4.0, -2.0], [4.0, 4.0, 2.0], 24, 24);
    c.trace(&rays).iter().map(|h| h.t.to_bits()).collect()
}

#[test]
fn a_failed_background_rebuild_is_reported_and_the_object_keeps_refitting() {
    let t = torus(24, 12, 1.0, 0.3);
    for f in [Fault::OutOfMemory, Fault::Panic] {
        let c = Ctx::new(1);
        let id = c.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_DEFORMABLE, &t);
        let mut failures = u64::MAX;
        let s = unsafe { rta_object_background_failures(c.0, id, &mut failures) };
        c.ok(s, "background_failures");
        assert_eq!(failures, 0, "{f:?}: a fresh object");
        unsafe {
            let s = rta_object_set_update(c.0, id, RTA_UPDATE_ASYNC_REBUILD);
            c.ok(s, "set_update");
        }
        c.instantiate(id, &IDENTITY);
        c.end_frame();
        let update = |dz: f32| {
            let v = moved(&t, dz);
            let s =
                unsafe { rta_update_vertices(c.0, id, v.as_ptr() as *const f32, v.len() as u32) };
            c.ok(s, "update_vertices");
        };
        // This commit starts the background rebuild, which fails on its thread.
        update(0.125);
        fault::arm("async_rebuild", f);
        c.end_frame();
        assert!(!fault::disarm(), "{f:?}: no rebuild started");
        // A later commit finds the failure: it succeeds, and says so.
        let mut dz = 0.125;
        let msg = loop {
            dz += 0.125;
            update(dz);
            c.end_frame();
            let msg = last_error(c.0);
            if !msg.is_empty() {
                break msg;
            }
            assert!(dz < 500.0, "{f:?}: the failure was never reported");
            std::thread::sleep(std::time::Duration::from_millis(2));
        };
        assert!(
            msg.contains("asynchronous rebuild of object") && msg.contains("async_rebuild"),
            "{f:?}: {msg}"
        );
        let mut failures = u64::MAX;
        let s = unsafe { rta_object_background_failures(c.0, id, &mut failures) };
        c.ok(s, "background_failures");
        assert_eq!(failures, 1, "{f:?}");
        // The object went on refitting: it traces as a fresh object with those vertices.
        let twin = Ctx::new(1);
        let m = MeshData {
            vertices: moved(&t, dz),
            triangles: t.triangles.clone(),
        };
        let tid = twin.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &m);
        twin.instantiate(tid, &IDENTITY);
        twin.end_frame();
        assert!(
            distances(&c) == distances(&twin),
            "{f:?}: wrong hits after the failure"
        );
    }
}
