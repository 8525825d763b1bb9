//! Builds one mesh's BVH repeatedly and prints build time and SAH cost, for profiling
//! builders (e.g. under `valgrind --tool=callgrind` with `THREADS=1`).
//! `cargo run --release --example build_profile -- MESH [binned|sweep|median|morton] [REPS]`

use std::sync::Arc;
use std::time::Instant;

use rtanim::accel::bvh::Bvh;
use rtanim::accel::{Accel, BuildCtx};
use rtanim::geometry::TriangleMesh;
use rtanim::math::Vec3;
use rtanim::BuildKind;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .expect("usage: build_profile MESH [BUILDER] [REPS]");
    let build = match args.get(2).map(String::as_str).unwrap_or("binned") {
        "sweep" => BuildKind::SweepSah,
        "median" => BuildKind::SpatialMedian,
        "morton" => BuildKind::Morton,
        _ => BuildKind::BinnedSah,
    };
    let reps: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    let threads = std::env::var("THREADS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2);
    let data = rtanim::io::load_mesh(path).expect("mesh");
    let verts = data.vertices.iter().map(|&v| Vec3::from(v)).collect();
    let mesh = TriangleMesh::new(verts, Arc::new(data.triangles));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool");
    let ctx = BuildCtx { pool: &pool, build };
    let mut times = Vec::new();
    let mut sah = 0.0;
    for _ in 0..reps {
        let t0 = Instant::now();
        let b = Bvh::build(&mesh, &ctx).expect("build");
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        sah = b.sah_cost();
    }
    times.sort_by(f64::total_cmp);
    println!(
        "{} tris, {:?}: median {:.2} ms, min {:.2} ms, SAH {:.4}",
        mesh.len(),
        build,
        times[times.len() / 2],
        times[0],
        sah
    );
}
