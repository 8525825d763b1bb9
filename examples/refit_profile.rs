//! Updates one deformable mesh repeatedly (`update_vertices` + `end_frame`) and prints the
//! median frame commit time, for profiling refits (e.g. under `valgrind --tool=callgrind`)
//! and comparing them with the rebuilds of engines that have no refit.
//! `cargo run --release --example refit_profile -- MESH [FRAMES] [ENGINE]` (ENGINE `bvh`,
//! refitted, the default; `grid` or `kdtree`, rebuilt)

use std::time::Instant;

use rtanim::{AccelKind, Motion, Scene, UpdateKind};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).expect("usage: refit_profile MESH [FRAMES]");
    let frames: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(20);
    let (accel, update) = match args.get(3).map(String::as_str) {
        Some("grid") => (AccelKind::Grid, UpdateKind::Rebuild),
        Some("kdtree") => (AccelKind::KdTree, UpdateKind::Rebuild),
        _ => (AccelKind::Bvh, UpdateKind::Refit),
    };
    let threads = std::env::var("THREADS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2);
    let data = rtanim::io::load_mesh(path).expect("mesh");
    let mut scene = Scene::new(threads).expect("scene");
    let id = scene
        .begin_object(accel, Motion::Deformable)
        .expect("object");
    scene
        .push_triangles(&data.vertices, &data.triangles)
        .expect("triangles");
    scene.end_object().expect("end_object");
    scene.set_update(id, update).expect("update");
    scene.instantiate(id).expect("instance");
    scene.end_frame().expect("frame");
    let mut times = Vec::new();
    let mut v = data.vertices.clone();
    for f in 0..frames {
        // Every vertex moves a little (a full refit, as the benchmark's).
        let s = 1.0 + 0.001 * (f % 7) as f32;
        for (p, q) in v.iter_mut().zip(&data.vertices) {
            *p = [q[0] * s, q[1], q[2] * s];
        }
        scene.update_vertices(id, &v).expect("update");
        let t0 = Instant::now();
        scene.end_frame().expect("frame");
        times.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    println!(
        "{} tris, {frames} {accel:?} {update:?}: median {:.3} ms, min {:.3} ms",
        data.triangles.len(),
        times[times.len() / 2],
        times[0]
    );
}
