//! Lazy against eager kd-tree builds on a large object seen in part: copies of a mesh in a
//! grid in one object, and a camera that sees one copy. Prints, per mode, the first frame
//! (build plus trace) and a later frame (trace only), medians of the repetitions, and how much
//! of the tree the lazy frames built.
//! `cargo run --release --example lazy_profile -- MESH [COPIES] [SIZE] [REPS]`

use std::time::Instant;

use rtanim::math::Vec3;
use rtanim::{AccelKind, BuildKind, Motion, Ray, Scene};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .expect("usage: lazy_profile MESH [COPIES] [SIZE] [REPS]");
    let copies: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(14);
    let w: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(512);
    let reps: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(3);
    let threads = std::env::var("THREADS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2);
    let data = rtanim::io::load_mesh(path).expect("mesh");
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for v in &data.vertices {
        lo = lo.min(Vec3::from(*v));
        hi = hi.max(Vec3::from(*v));
    }
    let size = hi - lo;
    // The copies on a square grid in x and z, 20% apart, as one object.
    let side = (copies as f64).sqrt().ceil() as usize;
    let (mut vertices, mut triangles) = (Vec::new(), Vec::new());
    for c in 0..copies {
        let shift = Vec3::new(
            (c % side) as f32 * size.x * 1.2,
            0.0,
            (c / side) as f32 * size.z * 1.2,
        );
        let base = vertices.len() as u32;
        vertices.extend(
            data.vertices
                .iter()
                .map(|v| (Vec3::from(*v) + shift).to_array()),
        );
        triangles.extend(data.triangles.iter().map(|t| t.map(|i| i + base)));
    }
    // The camera frames the first copy only.
    let center = (lo + hi) * 0.5;
    let radius = 0.5 * size.length();
    let fwd = Vec3::new(-0.3, -0.8, -1.0).normalize();
    let half = 20f32.to_radians();
    let eye = center - fwd * (radius / half.sin() * 0.9);
    let right = fwd.cross(Vec3::Y).normalize();
    let up = right.cross(fwd);
    let th = half.tan();
    let rays: Vec<Ray> = (0..w * w)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let sx = (2.0 * (x as f32 + 0.5) / w as f32 - 1.0) * th;
            let sy = (1.0 - 2.0 * (y as f32 + 0.5) / w as f32) * th;
            Ray::new(eye, (fwd + right * sx + up * sy).normalize())
        })
        .collect();
    println!(
        "{} triangles ({copies} copies), {w}x{w} rays from one copy's camera, {threads} threads",
        triangles.len()
    );
    for lazy in [false, true] {
        let (mut first, mut later, mut built) = (Vec::new(), Vec::new(), (0, 0, 0));
        let mut builds = Vec::new();
        for _ in 0..reps {
            let mut scene = Scene::new(threads).expect("scene");
            let t0 = Instant::now();
            let id = scene
                .begin_object(AccelKind::KdTree, Motion::Static)
                .expect("object");
            scene
                .set_build(id, BuildKind::KdBinnedSah)
                .expect("builder");
            scene.set_lazy_build(id, lazy).expect("lazy");
            scene.push_triangles(&vertices, &triangles).expect("push");
            scene.end_object().expect("build");
            scene.instantiate(id).expect("instance");
            let frame = scene.end_frame().expect("frame");
            let trace = || {
                use rayon::prelude::*;
                rays.par_iter()
                    .filter(|r| frame.intersect(r).is_hit())
                    .count()
            };
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads as usize)
                .build()
                .expect("pool");
            let hits = pool.install(trace);
            first.push(t0.elapsed().as_secs_f64() * 1e3);
            let t1 = Instant::now();
            assert_eq!(pool.install(trace), hits);
            later.push(t1.elapsed().as_secs_f64() * 1e3);
            let s = scene.object_stats(id).expect("stats");
            built = (s.nodes_built, s.triangle_refs_built, hits);
            builds.push(s.last_update_ms);
        }
        println!(
            "{}: first frame {:.1} ms (the build at rta_end_object {:.1} ms), later frame {:.2} ms; \
             built {} nodes, {} triangle refs; {} hits",
            if lazy { "lazy " } else { "eager" },
            median(first),
            median(builds),
            median(later),
            built.0,
            built.1,
            built.2
        );
    }
}
