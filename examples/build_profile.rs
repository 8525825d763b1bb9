//! Builds one mesh's BVH, kd-tree or grid repeatedly and prints build time and SAH cost, for
//! profiling builders (e.g. under `valgrind --tool=callgrind` with `THREADS=1`).
//! `cargo run --release --example build_profile -- MESH [binned|sweep|median|morton|kd-exact|kd-binned|
//! grid-bounds|grid-overlap]
//! [REPS]`

use rtanim::{AccelKind, BuildKind, Motion, Scene};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .expect("usage: build_profile MESH [BUILDER] [REPS]");
    let build = match args.get(2).map(String::as_str).unwrap_or("binned") {
        "sweep" => BuildKind::SweepSah,
        "median" => BuildKind::SpatialMedian,
        "morton" => BuildKind::Morton,
        "kd-exact" => BuildKind::KdExactSah,
        "kd-binned" => BuildKind::KdBinnedSah,
        "grid-bounds" => BuildKind::GridBounds,
        "grid-overlap" => BuildKind::GridOverlap,
        _ => BuildKind::BinnedSah,
    };
    let accel = match build {
        BuildKind::KdExactSah | BuildKind::KdBinnedSah => AccelKind::KdTree,
        BuildKind::GridBounds | BuildKind::GridOverlap => AccelKind::Grid,
        _ => AccelKind::Bvh,
    };
    let reps: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    let threads = std::env::var("THREADS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2);
    let data = rtanim::io::load_mesh(path).expect("mesh");
    let mut scene = Scene::new(threads).expect("scene");
    let mut times = Vec::new();
    let mut sah = 0.0;
    let (mut nodes, mut refs) = (0, 0);
    for _ in 0..reps {
        let id = scene.begin_object(accel, Motion::Static).expect("begin");
        scene.set_build(id, build).expect("builder");
        scene
            .push_triangles(&data.vertices, &data.triangles)
            .expect("triangles");
        scene.end_object().expect("build");
        // The build's own time, as the object records it (the copy of the triangles aside).
        let stats = scene.object_stats(id).expect("stats");
        times.push(stats.last_update_ms);
        sah = stats.sah_cost;
        (nodes, refs) = (stats.nodes_built, stats.triangle_refs_built);
        scene.delete_object(id).expect("delete");
    }
    times.sort_by(f64::total_cmp);
    println!(
        "{} tris, {:?}: median {:.2} ms, min {:.2} ms, SAH {:.4}, {nodes} nodes (cells), \
         {refs} triangle references",
        data.triangles.len(),
        build,
        times[times.len() / 2],
        times[0],
        sah
    );
}
