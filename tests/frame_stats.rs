//! `rta_frame_stats`: what each commit did with each object, counted as the commits happen.

mod common;

use std::time::{Duration, Instant};

use common::*;
use rtanim::ffi::*;
use rtanim::geometry::shapes;

fn stats(ctx: &Ctx) -> RtaFrameStats {
    let mut s: RtaFrameStats = unsafe { std::mem::zeroed() };
    ctx.ok(unsafe { rta_frame_stats(ctx.0, &mut s) }, "frame_stats");
    s
}

fn update(ctx: &Ctx, obj: RtaObjectId, v: &[[f32; 3]]) {
    ctx.ok(
        unsafe { rta_update_vertices(ctx.0, obj, v.as_ptr() as *const f32, v.len() as u32) },
        "update_vertices",
    );
}

#[test]
fn frame_stats_count_what_each_commit_did() {
    let ctx = Ctx::new(2);
    let s = stats(&ctx);
    assert_eq!((s.frame, s.objects, s.instances, s.triangles), (0, 0, 0, 0));
    let torus = shapes::torus(16, 8, 1.0, 0.3);
    let t = torus.triangles.len() as u64;
    let a = ctx.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &torus);
    let b = ctx.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_DEFORMABLE, &torus);
    let c = ctx.add_mesh(RTA_ACCEL_GRID, RTA_MOTION_DYNAMIC, &torus);
    for (obj, n) in [(a, 2), (b, 1), (c, 1)] {
        for k in 0..n {
            let mut m = IDENTITY;
            m[3] = 3.0 * (obj * 2 + k) as f32;
            ctx.instantiate(obj, &m);
        }
    }
    ctx.end_frame();
    let s = stats(&ctx);
    assert_eq!(s.frame, 1);
    assert_eq!((s.objects, s.built, s.rebuilt, s.refitted), (3, 3, 0, 0));
    assert_eq!((s.swapped, s.unchanged), (0, 0));
    assert_eq!((s.instances, s.triangles), (4, 4 * t));
    assert!(s.memory_bytes > 3 * t * 36, "{} bytes", s.memory_bytes);
    assert!(s.commit_ms >= s.update_ms && s.commit_ms >= s.top_level_ms && s.update_ms >= 0.0);

    let moved: Vec<[f32; 3]> = torus
        .vertices
        .iter()
        .map(|p| [p[0], p[1] + 0.1, p[2]])
        .collect();
    update(&ctx, b, &moved);
    update(&ctx, c, &moved);
    ctx.end_frame();
    let s = stats(&ctx);
    assert_eq!(s.frame, 2);
    assert_eq!((s.built, s.rebuilt, s.refitted, s.unchanged), (0, 1, 1, 1));

    // Nothing changed: the next frame, every object left alone.
    ctx.end_frame();
    let s = stats(&ctx);
    assert_eq!(s.frame, 3);
    assert_eq!((s.built, s.rebuilt, s.refitted, s.swapped), (0, 0, 0, 0));
    assert_eq!((s.objects, s.unchanged, s.instances), (3, 3, 4));

    // A deleted object and its instance leave the counts.
    ctx.ok(unsafe { rta_delete_object(ctx.0, c) }, "delete");
    ctx.end_frame();
    let s = stats(&ctx);
    assert_eq!((s.objects, s.instances, s.triangles), (2, 3, 3 * t));

    // An asynchronous rebuild, once finished, is counted as swapped in.
    ctx.ok(
        unsafe { rta_object_set_update(ctx.0, b, RTA_UPDATE_ASYNC_REBUILD) },
        "set_update",
    );
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut swapped = 0;
    let mut k = 0.0;
    while swapped == 0 && Instant::now() < deadline {
        k += 0.01;
        let v: Vec<[f32; 3]> = torus
            .vertices
            .iter()
            .map(|p| [p[0], p[1] + k, p[2]])
            .collect();
        update(&ctx, b, &v);
        ctx.end_frame();
        let s = stats(&ctx);
        swapped = s.swapped;
        assert_eq!(s.swapped + s.refitted + s.rebuilt, 1, "{s:?}");
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(
        swapped, 1,
        "no background rebuild was swapped in within a minute"
    );

    assert_eq!(
        unsafe { rta_frame_stats(ctx.0, std::ptr::null_mut()) },
        RtaStatus::RTA_ERROR_INVALID_ARGUMENT
    );
    assert!(last_error(ctx.0).contains("NULL"));
}
