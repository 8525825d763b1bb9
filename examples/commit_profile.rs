//! What an `end_frame` costs by what changed: nothing, one instance moved, every instance
//! moved, on a scene of N instances of a small mesh (reference 4: a cheap top level per
//! frame). Medians of many commits, in microseconds.
//! `cargo run --release --example commit_profile -- [INSTANCES] [COMMITS] [one|all]`: with
//! `one` or `all`, only those commits (to profile them).

use std::time::Instant;

use glam::{Affine3A, Vec3};
use rtanim::geometry::shapes;
use rtanim::{AccelKind, Motion, Scene};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(100_000);
    let commits: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(200);
    let only = args.get(3).map(String::as_str);
    let mesh = shapes::torus(12, 8, 1.0, 0.3);
    let mut scene = Scene::new(0).expect("scene");
    let obj = scene
        .begin_object(AccelKind::Bvh, Motion::Static)
        .expect("begin");
    scene
        .push_triangles(&mesh.vertices, &mesh.triangles)
        .expect("push");
    scene.end_object().expect("end");
    let side = (n as f64).cbrt().ceil() as usize;
    let place = |i: usize, phase: f32| {
        let p = Vec3::new(
            (i % side) as f32,
            (i / side % side) as f32,
            (i / side / side) as f32,
        ) * 3.0;
        Affine3A::from_rotation_translation(glam::Quat::from_rotation_y(phase), p)
    };
    let mut ids = Vec::with_capacity(n);
    for i in 0..n {
        scene.matrices().load(place(i, 0.0)).expect("matrix");
        ids.push(scene.instantiate(obj).expect("instance"));
    }
    scene.end_frame().expect("first frame");
    let time = |scene: &mut Scene, edit: &mut dyn FnMut(&mut Scene, usize)| {
        let mut t = Vec::with_capacity(commits);
        for k in 0..commits {
            edit(scene, k);
            let s = Instant::now();
            scene.end_frame().expect("commit");
            t.push(s.elapsed().as_secs_f64() * 1e6);
        }
        median(t)
    };
    let empty = time(&mut scene, &mut |_, _| {});
    let mut one = || {
        time(&mut scene, &mut |s, k| {
            s.set_transform(ids[k % n], place(k % n, k as f32 * 0.1))
                .expect("move")
        })
    };
    if only == Some("one") {
        println!("{n} instances: one moved {:.1} us", one());
        return;
    }
    let one = if only == Some("all") { f64::NAN } else { one() };
    let reps = if only == Some("all") {
        commits
    } else {
        commits.min(20)
    };
    let mut all_t = Vec::new();
    for k in 0..reps {
        for (i, &id) in ids.iter().enumerate() {
            scene
                .set_transform(id, place(i, k as f32 * 0.1))
                .expect("move");
        }
        let s = Instant::now();
        scene.end_frame().expect("commit");
        all_t.push(s.elapsed().as_secs_f64() * 1e6);
    }
    let all = median(all_t);
    println!(
        "{n} instances: empty commit {empty:.1} us, one moved {one:.1} us, all moved {all:.1} us \
         (one/all {:.3})",
        one / all
    );
}
