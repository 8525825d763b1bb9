//! Frame pipelining: threads trace while another thread edits and commits frames. Every call
//! must see exactly one committed frame (no torn frames), never an older frame than a previous
//! call on the same thread, and answers exactly as that frame's geometry dictates.

mod common;

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use common::*;
use rtanim::ffi::*;
use rtanim::io::MeshData;

/// A square of side 20 at z = 0 centred on (cx, 0), as an `n` x `n` grid.
fn grid(n: usize, cx: f32) -> MeshData {
    let mut m = MeshData::default();
    for j in 0..=n {
        for i in 0..=n {
            m.vertices.push([
                cx - 10.0 + 20.0 * i as f32 / n as f32,
                -10.0 + 20.0 * j as f32 / n as f32,
                0.0,
            ]);
        }
    }
    let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    for j in 0..n {
        for i in 0..n {
            m.triangles.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            m.triangles.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    m
}

fn translate_z(k: f32) -> [f32; 12] {
    [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, k]
}

/// Frame k places the rigid square at z = k (set_transform) and the deforming square at z = -k
/// (update_vertices + refit). Rays from z = -100 up to the first and from z = +100 down to the
/// second both hit at t = 100 + k, so each hit tells its frame. At most `MAX_FRAMES` frames keep
/// t small enough that rounding (a few ulps) stays far below the spacing of 1 between frames.
const MAX_FRAMES: u64 = 3000;

#[test]
fn tracing_while_committing_sees_whole_frames() {
    pipelined(RTA_ACCEL_BVH, false, 3, 16);
}

/// The same with lazy kd-trees: cells are built by whichever of four tracing threads reaches
/// them first (the deforming one's anew in every frame, its rebuild being lazy too), while
/// frames are committed.
#[test]
fn lazy_kdtree_tracing_while_committing_sees_whole_frames() {
    pipelined(RTA_ACCEL_KDTREE, true, 4, 32);
}

/// The same with grids, the deforming one rebuilt in every frame (flat meshes: the grid's
/// thin axis gets cells of finite size).
#[test]
fn grid_tracing_while_committing_sees_whole_frames() {
    pipelined(RTA_ACCEL_GRID, false, 3, 32);
}

/// `tracers` threads trace (every third one packets) while this one commits frames; the
/// deforming square is a `soft_n` x `soft_n` grid.
fn pipelined(accel: RtaAccel, lazy: bool, tracers: u64, soft_n: usize) {
    let ctx = Ctx::new(1);
    let (st, de) = (RTA_MOTION_STATIC, RTA_MOTION_DEFORMABLE);
    let rigid = ctx.add_mesh_with(accel, st, RTA_BUILD_DEFAULT, lazy, &grid(8, 0.0));
    let base = grid(soft_n, 30.0);
    let soft = ctx.add_mesh_with(accel, de, RTA_BUILD_DEFAULT, lazy, &base);
    let ri = ctx.instantiate(rigid, &translate_z(0.0));
    ctx.instantiate(soft, &IDENTITY);
    ctx.end_frame();

    let done = AtomicBool::new(false);
    let committed = AtomicU64::new(0);
    let calls = AtomicU64::new(0);
    let budget = Duration::from_millis(1500);
    std::thread::scope(|s| {
        for tid in 0..tracers {
            let (ctx, done, committed, calls) = (&ctx, &done, &committed, &calls);
            s.spawn(move || {
                let mut rng = Rng(tid + 1);
                let mut last_k = 0.0f32;
                while !done.load(Ordering::Acquire) {
                    let rays: Vec<RtaRay> = (0..64)
                        .map(|i| {
                            let (x, y) = (rng.range(-8.0, 8.0), rng.range(-8.0, 8.0));
                            if i % 2 == 0 {
                                ray([x, y, -100.0], [0.0, 0.0, 1.0], 0.0, f32::INFINITY)
                            } else {
                                ray([x + 30.0, y, 100.0], [0.0, 0.0, -1.0], 0.0, f32::INFINITY)
                            }
                        })
                        .collect();
                    let hits = if tid % 3 == 2 {
                        ctx.trace_packets(&rays, 64)
                    } else {
                        ctx.trace(&rays)
                    };
                    // Frames are 1 apart in t; the triangle test rounds to within an ulp or two.
                    let k = (hits[0].t - 100.0).round();
                    assert!(
                        hits.iter().all(|h| h.instance_id != RTA_INVALID_ID),
                        "a ray missed"
                    );
                    for h in &hits {
                        assert!(
                            (h.t - 100.0 - k).abs() <= 1e-5 * h.t,
                            "torn frame or wrong answer: t = {} in frame {k}",
                            h.t
                        );
                    }
                    assert!(k >= last_k, "went back from frame {last_k} to {k}");
                    assert!(
                        k as u64 <= committed.load(Ordering::Acquire),
                        "saw frame {k} before it was committed"
                    );
                    last_k = k;
                    calls.fetch_add(1, Ordering::Relaxed);
                }
            });
        }
        // The editing thread: commit frames for the time budget.
        let start = Instant::now();
        let mut k = 0u64;
        while start.elapsed() < budget && k < MAX_FRAMES {
            k += 1;
            let m = translate_z(k as f32);
            ctx.ok(
                unsafe { rta_set_transform(ctx.0, ri, m.as_ptr()) },
                "set_transform",
            );
            let v: Vec<[f32; 3]> = base
                .vertices
                .iter()
                .map(|p| [p[0], p[1], -(k as f32)])
                .collect();
            ctx.ok(
                unsafe {
                    rta_update_vertices(ctx.0, soft, v.as_ptr() as *const f32, v.len() as u32)
                },
                "update",
            );
            // Publish the number first: a tracer may see the frame as soon as it is committed.
            committed.store(k, Ordering::Release);
            ctx.end_frame();
        }
        done.store(true, Ordering::Release);
        assert!(k >= 20, "only {k} frames committed");
        eprintln!("{k} frames committed while {tracers} threads traced");
    });
    assert!(
        calls.load(Ordering::Relaxed) >= 30,
        "tracers made too few calls to test anything"
    );
}

/// Through the Rust API a frame can be held across commits: it keeps answering as it did.
#[test]
fn a_held_frame_is_immutable() {
    let mut scene = rtanim::Scene::new(1).unwrap();
    let m = grid(4, 0.0);
    let obj = scene
        .begin_object(rtanim::AccelKind::Bvh, rtanim::Motion::Deformable)
        .unwrap();
    let tris: Vec<[u32; 3]> = m.triangles.clone();
    scene.push_triangles(&m.vertices, &tris).unwrap();
    scene.end_object().unwrap();
    let inst = scene.instantiate(obj).unwrap();
    let held = scene.end_frame().unwrap();
    let r = rtanim::Ray::new(glam::Vec3::new(1.0, 1.0, -5.0), glam::Vec3::Z);
    let before = held.intersect(&r);
    assert_eq!(before.t, 5.0);
    let moved: Vec<[f32; 3]> = m.vertices.iter().map(|p| [p[0], p[1], 2.0]).collect();
    scene.update_vertices(obj, &moved).unwrap();
    scene
        .set_transform(
            inst,
            glam::Affine3A::from_translation(glam::Vec3::new(0.0, 0.0, 1.0)),
        )
        .unwrap();
    let next = scene.end_frame().unwrap();
    assert_eq!(next.intersect(&r).t, 8.0);
    assert_eq!(held.intersect(&r), before);
    assert_eq!(scene.frame().number(), held.number() + 1);
}

/// A commit with no edit since the last one publishes the next frame number with the same
/// content; the first edit after it is committed as usual (every kind of edit marks the scene
/// changed: the reference, masks, filters and misuse tests commit each kind).
#[test]
fn a_commit_without_edits_renumbers_the_frame_and_the_next_edit_still_lands() {
    let mut scene = rtanim::Scene::new(1).unwrap();
    let m = grid(4, 0.0);
    let obj = scene
        .begin_object(rtanim::AccelKind::Bvh, rtanim::Motion::Static)
        .unwrap();
    scene.push_triangles(&m.vertices, &m.triangles).unwrap();
    scene.end_object().unwrap();
    let inst = scene.instantiate(obj).unwrap();
    let first = scene.end_frame().unwrap();
    let r = rtanim::Ray::new(glam::Vec3::new(1.0, 1.0, -5.0), glam::Vec3::Z);
    let hit = first.intersect(&r);
    assert!(hit.is_hit());
    for k in 1..=3 {
        let again = scene.end_frame().unwrap();
        assert_eq!(again.number(), first.number() + k);
        assert_eq!(again.intersect(&r), hit);
        assert_eq!(again.instance_count(), first.instance_count());
    }
    scene
        .set_transform(
            inst,
            glam::Affine3A::from_translation(glam::Vec3::new(0.0, 0.0, 1.0)),
        )
        .unwrap();
    let moved = scene.end_frame().unwrap();
    assert_eq!(moved.intersect(&r).t, hit.t + 1.0);
    // A failed edit marks the scene too (harmlessly): the commit after it is the same frame.
    assert!(scene
        .set_transform(inst + 9, glam::Affine3A::IDENTITY)
        .is_err());
    let after_failure = scene.end_frame().unwrap();
    assert_eq!(after_failure.intersect(&r), moved.intersect(&r));
    scene.remove_instance(inst).unwrap();
    assert!(!scene.end_frame().unwrap().intersect(&r).is_hit());
}
