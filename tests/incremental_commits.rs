//! Commits that change part of a scene (a few instances moved, masks, poses, a deformed
//! object) update the last frame instead of building one from scratch: only the changed
//! instances' entries are made again and the top level is refitted, path by path or whole, or
//! rebuilt when the refit degraded it. Whatever path a commit takes, the frame must trace as
//! the brute force over the scene as edited, every way the C API traces, and frames held from
//! before must not change.

mod common;

use common::*;
use rtanim::ffi::*;
use rtanim::io::{load_md2, MeshData};

/// The scene as the test edited it: what the brute force traces.
struct Model {
    meshes: Vec<Option<MeshData>>,
    /// Per instance: its object, matrix and mask, or `None` once removed.
    instances: Vec<Option<(usize, [f32; 12], u32)>>,
}

impl Model {
    /// The triangles rays of mask `ray_mask` can see.
    fn triangles(&self, ray_mask: u32) -> Vec<RefTri> {
        let mut tris = Vec::new();
        for (id, inst) in self.instances.iter().enumerate() {
            let Some((obj, m, mask)) = inst else { continue };
            let Some(mesh) = &self.meshes[*obj] else {
                continue;
            };
            if mask & ray_mask == 0 {
                continue;
            }
            for (p, t) in world_triangles(mesh, m).into_iter().enumerate() {
                tris.push((t, p as u32, id as u32));
            }
        }
        tris
    }

    fn triangle_count(&self) -> u64 {
        let shown = |i: &Option<(usize, [f32; 12], u32)>| {
            let (obj, _, _) = (*i)?;
            Some(self.meshes[obj].as_ref()?.triangles.len() as u64)
        };
        self.instances.iter().filter_map(shown).sum()
    }
}

fn placed(x: f32, z: f32, turn: f32, scale: f32) -> [f32; 12] {
    let (s, c) = turn.sin_cos();
    [
        c * scale,
        0.0,
        s * scale,
        x,
        0.0,
        scale,
        0.0,
        0.0,
        -s * scale,
        0.0,
        c * scale,
        z,
    ]
}

fn frame_stats(ctx: &Ctx) -> RtaFrameStats {
    let mut s = std::mem::MaybeUninit::<RtaFrameStats>::zeroed();
    ctx.ok(
        unsafe { rta_frame_stats(ctx.0, s.as_mut_ptr()) },
        "frame_stats",
    );
    unsafe { s.assume_init() }
}

/// The faerie's keyframe `k`, moved so that frame 0's box is centred on the origin.
fn centred_pose(md2: &rtanim::io::Md2, k: usize) -> MeshData {
    let (lo, hi) = bounds(&md2.frame_mesh(0).vertices);
    let c: [f32; 3] = std::array::from_fn(|a| (lo[a] + hi[a]) / 2.0);
    let mut m = md2.frame_mesh(k);
    for v in &mut m.vertices {
        *v = std::array::from_fn(|a| v[a] - c[a]);
    }
    m
}

/// Rays from above the scene toward points near the instances at `centers` (most hit).
fn aimed_rays(centers: &[[f32; 3]], n: usize, seed: u64) -> Vec<RtaRay> {
    let mut rng = Rng(seed);
    (0..n)
        .map(|_| {
            let c = centers[rng.u64() as usize % centers.len()];
            let at = [
                c[0] + rng.range(-0.3, 0.3),
                c[1] + rng.range(-0.3, 0.3),
                c[2] + rng.range(-0.3, 0.3),
            ];
            let o = [
                at[0] + rng.range(-2.0, 2.0),
                4.0,
                at[2] + rng.range(-2.0, 2.0),
            ];
            ray(o, sub(at, o), 0.0, f32::INFINITY)
        })
        .collect()
}

/// 260 instances (more than one chunk of the frame's instance list) of faerie poses on a
/// grid, edited frame after frame in every way that keeps the instance set (moves of one,
/// a few, many and all instances, small and large, masks, pose switches, a deforming object)
/// and in ways that change it (an instance switched to an empty object and back, removed,
/// added). Each frame is checked every way against the brute force, and a frame held from
/// the start still traces as it did.
#[test]
fn partial_commits_trace_as_the_scene_was_edited() {
    let md2 = load_md2(scene_path("faerie.md2")).expect("faerie.md2");
    let (lo, hi) = bounds(&md2.frame_mesh(0).vertices);
    let size = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f32, f32::max);
    let scale = 1.0 / size;
    let ctx = Ctx::new(2);
    let poses: Vec<MeshData> = [0, 40, 80].iter().map(|&k| centred_pose(&md2, k)).collect();
    let mut meshes: Vec<Option<MeshData>> = Vec::new();
    let mut objects = Vec::new();
    for (k, (pose, accel)) in poses
        .iter()
        .zip([RTA_ACCEL_BVH, RTA_ACCEL_KDTREE, RTA_ACCEL_GRID])
        .enumerate()
    {
        let motion = if k == 0 {
            RTA_MOTION_DEFORMABLE
        } else {
            RTA_MOTION_STATIC
        };
        objects.push(ctx.add_mesh(accel, motion, pose));
        meshes.push(Some(pose.clone()));
    }
    // An object without triangles: its instances show nothing and stay out of the frame.
    let mut empty = RTA_INVALID_ID;
    unsafe {
        ctx.ok(
            rta_begin_object(ctx.0, RTA_ACCEL_BVH, RTA_MOTION_STATIC, &mut empty),
            "begin_object",
        );
        ctx.ok(rta_end_object(ctx.0), "end_object");
    }
    objects.push(empty);
    meshes.push(None);
    let side = 20;
    let mut model = Model {
        meshes,
        instances: Vec::new(),
    };
    let mut rng = Rng(0x1C0FFEE);
    let mut ids = Vec::new();
    for i in 0..260usize {
        let obj = i % 3;
        let m = placed(
            (i % side) as f32 * 1.5,
            (i / side) as f32 * 1.5,
            rng.f32() * 6.0,
            scale,
        );
        ids.push(ctx.instantiate(objects[obj], &m));
        model.instances.push(Some((obj, m, u32::MAX)));
    }
    ctx.end_frame();
    let lo = [-1.0, -1.0, -1.0];
    let hi = [side as f32 * 1.5, 1.5, 260.0 / side as f32 * 1.5];
    let aim = |model: &Model, seed: u64| {
        let centers: Vec<[f32; 3]> = model
            .instances
            .iter()
            .flatten()
            .map(|(_, m, _)| [m[3], m[7], m[11]])
            .collect();
        aimed_rays(&centers, 48, seed)
    };
    let rays = aim(&model, 1);
    check_all_paths("frame 1", &ctx, &model.triangles(u32::MAX), &rays);

    let set_transform = |model: &mut Model, id: RtaInstanceId, m: [f32; 12]| {
        ctx.ok(
            unsafe { rta_set_transform(ctx.0, id, m.as_ptr()) },
            "set_transform",
        );
        model.instances[id as usize].as_mut().expect("live").1 = m;
    };
    for frame in 2..=11u32 {
        let live: Vec<usize> = (0..ids.len())
            .filter(|&i| model.instances[i].is_some())
            .collect();
        let pick = |rng: &mut Rng| live[rng.u64() as usize % live.len()];
        // Moves: one, a few (path refits), many, all (whole refits); the large jumps of some
        // frames degrade the refitted top level past its rebuild threshold.
        let moves = [1, 3, 30, live.len()][frame as usize % 4];
        let far = frame % 3 == 0;
        for _ in 0..moves {
            let i = pick(&mut rng);
            let (x, z) = if far {
                (rng.range(lo[0], hi[0]), rng.range(lo[2], hi[2]))
            } else {
                let m = model.instances[i].expect("live").1;
                (m[3] + rng.range(-0.2, 0.2), m[11] + rng.range(-0.2, 0.2))
            };
            set_transform(&mut model, ids[i], placed(x, z, rng.f32() * 6.0, scale));
        }
        // Masks and pose switches on a few instances.
        for _ in 0..3 {
            let i = pick(&mut rng);
            let mask = [u32::MAX, 1, 2][rng.u64() as usize % 3];
            ctx.ok(
                unsafe { rta_set_instance_mask(ctx.0, ids[i], mask) },
                "set_instance_mask",
            );
            model.instances[i].as_mut().expect("live").2 = mask;
            let obj = rng.u64() as usize % 3;
            ctx.ok(
                unsafe { rta_set_instance_object(ctx.0, ids[i], objects[obj]) },
                "set_instance_object",
            );
            model.instances[i].as_mut().expect("live").0 = obj;
        }
        // The deformable pose moves on the frames of many moves: all its instances change.
        if frame % 4 >= 2 {
            let pose = centred_pose(&md2, frame as usize * 7);
            ctx.ok(
                unsafe {
                    rta_update_vertices(
                        ctx.0,
                        objects[0],
                        pose.vertices.as_ptr() as *const f32,
                        pose.vertices.len() as u32,
                    )
                },
                "update_vertices",
            );
            model.meshes[0].as_mut().expect("mesh").vertices = pose.vertices;
        }
        // Changes of the instance set: to the empty object and back, removal, addition.
        match frame {
            6 => {
                let i = pick(&mut rng);
                ctx.ok(
                    unsafe { rta_set_instance_object(ctx.0, ids[i], empty) },
                    "set_instance_object",
                );
                model.instances[i].as_mut().expect("live").0 = 3;
            }
            7 => {
                let i = (0..ids.len())
                    .find(|&i| model.instances[i].is_some_and(|s| s.0 == 3))
                    .expect("the instance of frame 6");
                ctx.ok(
                    unsafe { rta_set_instance_object(ctx.0, ids[i], objects[1]) },
                    "set_instance_object",
                );
                model.instances[i].as_mut().expect("live").0 = 1;
            }
            10 => {
                let i = pick(&mut rng);
                ctx.ok(
                    unsafe { rta_remove_instance(ctx.0, ids[i]) },
                    "remove_instance",
                );
                model.instances[i] = None;
            }
            11 => {
                let m = placed(3.0, 3.0, 1.0, scale);
                ids.push(ctx.instantiate(objects[2], &m));
                model.instances.push(Some((2, m, u32::MAX)));
            }
            _ => {}
        }
        ctx.end_frame();
        let label = format!("frame {frame} ({moves} moved)");
        let rays = aim(&model, frame as u64);
        // Every way of tracing on some frames; single rays and packets (which walk the top
        // level their own way) on all.
        let tris = model.triangles(u32::MAX);
        if frame % 4 == 0 {
            check_all_paths(&label, &ctx, &tris, &rays);
        } else {
            let single = ctx.trace(&rays);
            assert!(compare(&label, &tris, &rays, &single).hits * 10 >= rays.len());
            let packets = ctx.trace_packets_masked(&rays, 64, None);
            compare(&format!("{label}: packets"), &tris, &rays, &packets);
        }
        if frame % 4 == 3 {
            check_all_paths_masked(&label, &ctx, &model.triangles(2), &rays, Some(2));
        }
        let stats = frame_stats(&ctx);
        assert_eq!(
            stats.triangles,
            model.triangle_count(),
            "{label}: triangles"
        );
        let shown = model
            .instances
            .iter()
            .filter(|i| i.is_some_and(|(o, _, _)| model.meshes[o].is_some()))
            .count();
        assert_eq!(stats.instances, shown as u64, "{label}: instances");
    }
}

/// Frames held by a tracer while the next ones are committed stay as they were, whatever
/// path those commits take (one instance moved, some, all; a pose switched; a rebuild): each
/// commit copies what it changes. Through the Rust API, which hands out frames to hold.
#[test]
fn held_frames_do_not_change_under_partial_commits() {
    use rtanim::{AccelKind, Motion, Ray, Scene};
    let md2 = load_md2(scene_path("faerie.md2")).expect("faerie.md2");
    let mut scene = Scene::new(2).expect("scene");
    let mut objects = Vec::new();
    for k in [0, 60] {
        let pose = centred_pose(&md2, k);
        objects.push(
            scene
                .begin_object(AccelKind::Bvh, Motion::Static)
                .expect("begin"),
        );
        scene
            .push_triangles(&pose.vertices, &pose.triangles)
            .expect("push");
        scene.end_object().expect("end");
    }
    let (lo, hi) = bounds(&md2.frame_mesh(0).vertices);
    let size = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f32, f32::max);
    let at = |i: usize, shift: f32| {
        glam::Affine3A::from_scale_rotation_translation(
            glam::Vec3::splat(1.0 / size),
            glam::Quat::from_rotation_y(i as f32 + shift),
            glam::Vec3::new((i % 16) as f32 * 1.5 + shift, 0.0, (i / 16) as f32 * 1.5),
        )
    };
    let ids: Vec<_> = (0..400)
        .map(|i| {
            scene.matrices().load(at(i, 0.0)).expect("matrix");
            scene.instantiate(objects[i % 2]).expect("instance")
        })
        .collect();
    scene.end_frame().expect("frame");
    let centers: Vec<[f32; 3]> = (0..400).map(|i| at(i, 0.0).translation.into()).collect();
    let rays: Vec<Ray> = aimed_rays(&centers, 400, 11)
        .iter()
        .map(|r| {
            let mut ray = Ray::new(
                glam::Vec3::new(r.org_x, r.org_y, r.org_z),
                glam::Vec3::new(r.dir_x, r.dir_y, r.dir_z),
            );
            (ray.tnear, ray.tfar) = (r.tnear, r.tfar);
            ray
        })
        .collect();
    let trace = |f: &rtanim::Frame| -> Vec<(u32, u32, u32)> {
        rays.iter()
            .map(|r| {
                let h = f.intersect(r);
                (h.t.to_bits(), h.prim_id, h.instance_id)
            })
            .collect()
    };
    let mut held = vec![(scene.frame(), trace(&scene.frame()))];
    type Edit<'a> = &'a dyn Fn(&mut Scene, usize);
    let edits: [Edit; 5] = [
        &|s, k| s.set_transform(ids[k], at(k, 0.3)).expect("move one"),
        &|s, k| {
            for i in (k..ids.len()).step_by(37) {
                s.set_transform(ids[i], at(i, 0.5)).expect("move some");
            }
        },
        &|s, _| {
            for (i, &id) in ids.iter().enumerate() {
                s.set_transform(id, at(i, 0.1)).expect("move all");
            }
        },
        &|s, k| {
            s.set_instance_object(ids[k], objects[(k + 1) % 2])
                .expect("switch")
        },
        &|s, _| {
            for (i, &id) in ids.iter().enumerate() {
                s.set_transform(id, at((i * 7) % 400, 3.0))
                    .expect("scatter");
            }
        },
    ];
    for (k, edit) in edits.iter().enumerate() {
        edit(&mut scene, k * 41 % ids.len());
        scene.end_frame().expect("frame");
        let f = scene.frame();
        let hits = trace(&f);
        assert!(hits.iter().filter(|h| h.1 != u32::MAX).count() * 5 > hits.len());
        held.push((f, hits));
    }
    for (n, (frame, hits)) in held.iter().enumerate() {
        assert!(
            &trace(frame) == hits,
            "frame {n} changed after later commits"
        );
    }
    // The edits changed what the rays see (else the check above would mean little).
    assert!(
        held[0].1 != held[held.len() - 1].1,
        "the edits changed nothing"
    );
}
