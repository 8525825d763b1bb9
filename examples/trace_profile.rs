//! Traces one mesh's primary (or shadow) rays repeatedly on one thread and prints the rate,
//! for profiling the traversal kernels (e.g. under `valgrind --tool=callgrind`, where the
//! instruction counts per ray repeat exactly).
//! `cargo run --release --example trace_profile -- MESH [MODE] [SIZE] [PACKET] [REPS] [ENGINE]`
//! (ENGINE `bvh`, `kdtree` or `grid`), MODE one
//! of `single`, `shadow`, `packet`, `shadow-packet` (arrays of rays), `packet-soa`,
//! `shadow-packet-soa` (`PacketRays`, the C API's layout); `diffuse-MODE` traces random rays
//! about the normals of the primary hits instead.
//! The camera is the one of `bench/embree_vs_rtanim.c`; packets are square tiles of PACKET rays.
//! `INSTANCES=N` traces N turned copies of the mesh in a cube instead of one.

use std::time::Instant;

use rtanim::math::Vec3;
use rtanim::{AccelKind, Hit, Motion, PacketHits, PacketRays, Ray, Scene};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .expect("usage: trace_profile MESH [MODE] [SIZE] [PACKET] [REPS]");
    let mut mode = args.get(2).map(String::as_str).unwrap_or("single");
    let w: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(512);
    let packet: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(256);
    let reps: usize = args.get(5).and_then(|s| s.parse().ok()).unwrap_or(1);
    let accel = match args.get(6).map(String::as_str) {
        Some("kdtree") => AccelKind::KdTree,
        Some("grid") => AccelKind::Grid,
        _ => AccelKind::Bvh,
    };
    let data = rtanim::io::load_mesh(path).expect("mesh");
    let mut scene = Scene::new(1).expect("scene");
    let id = scene.begin_object(accel, Motion::Static).expect("object");
    scene
        .push_triangles(&data.vertices, &data.triangles)
        .expect("triangles");
    // A grid's density, for exploring it: `GRID_DENSITY` cells per triangle.
    if let Some(d) = std::env::var("GRID_DENSITY")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        let options = rtanim::GridOptions {
            cells_per_triangle: d,
            ..Default::default()
        };
        scene.set_grid_options(id, options).expect("grid options");
    }
    scene.end_object().expect("end_object");
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for v in &data.vertices {
        lo = lo.min(Vec3::from(*v));
        hi = hi.max(Vec3::from(*v));
    }
    // `INSTANCES=N`: N turned copies in a cube of side N^(1/3) mesh sizes, for the top level.
    let copies: usize = std::env::var("INSTANCES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    if copies > 1 {
        let size = (hi - lo).max_element();
        let side = (copies as f32).cbrt().ceil() as usize;
        let mid = (lo + hi) * 0.5;
        let (mut wlo, mut whi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for i in 0..copies {
            let cell = Vec3::new(
                (i % side) as f32,
                (i / side % side) as f32,
                (i / side / side) as f32,
            );
            let at = cell * size * 0.9;
            let turn = glam::Quat::from_axis_angle(
                Vec3::new(0.3, 1.0, 0.1 * (i % 7) as f32).normalize(),
                0.37 * i as f32,
            );
            let m = glam::Affine3A::from_rotation_translation(turn, at)
                * glam::Affine3A::from_translation(-mid);
            let inst = scene.instantiate(id).expect("instance");
            scene.set_transform(inst, m).expect("transform");
            wlo = wlo.min(at - size * 0.87);
            whi = whi.max(at + size * 0.87);
        }
        (lo, hi) = (wlo, whi);
    } else {
        scene.instantiate(id).expect("instance");
    }
    let frame = scene.end_frame().expect("frame");

    let center = (lo + hi) * 0.5;
    let radius = 0.5 * (hi - lo).length();
    let fwd = Vec3::new(-0.3, -0.8, -1.0).normalize();
    let half = 20f32.to_radians();
    let eye = center - fwd * (radius / half.sin() * 0.72);
    let right = fwd.cross(Vec3::Y).normalize();
    let up = right.cross(fwd);
    let th = half.tan();
    // Square tiles of `packet` rays, row by row inside a tile.
    let side = (packet as f64).sqrt() as usize;
    let mut rays = Vec::with_capacity(w * w);
    for ty in (0..w).step_by(side) {
        for tx in (0..w).step_by(side) {
            for y in ty..(ty + side).min(w) {
                for x in tx..(tx + side).min(w) {
                    let sx = (2.0 * (x as f32 + 0.5) / w as f32 - 1.0) * th;
                    let sy = (1.0 - 2.0 * (y as f32 + 0.5) / w as f32) * th;
                    let d = (fwd + right * sx + up * sy).normalize();
                    rays.push(Ray::new(eye, d));
                }
            }
        }
    }
    if let Some(m) = mode.strip_prefix("diffuse-") {
        // Rays from the primary hits in random directions about the normal (incoherent).
        let mut seed = 0x9E37_79B9_7F4A_7C15u64;
        let mut rnd = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
        };
        rays = rays
            .iter()
            .filter_map(|r| {
                let h = frame.intersect(r);
                h.is_hit().then(|| {
                    let n = if h.normal.dot(r.dir) > 0.0 {
                        -h.normal
                    } else {
                        h.normal
                    };
                    let d = loop {
                        let v = Vec3::new(rnd(), rnd(), rnd());
                        if v.length_squared() <= 1.0 && v.length_squared() > 1e-4 {
                            break v.normalize();
                        }
                    };
                    let d = if d.dot(n) < 0.0 { -d } else { d };
                    let mut s = Ray::new(r.org + r.dir * h.t, d);
                    s.tnear = 1e-4 * radius;
                    s
                })
            })
            .collect();
        mode = m;
    }
    if mode.starts_with("shadow") {
        // Shadow rays from the primary hits towards a light above the mesh.
        let light = center + Vec3::new(0.3, 3.0, 0.5) * radius;
        rays = rays
            .iter()
            .filter_map(|r| {
                let h = frame.intersect(r);
                h.is_hit().then(|| {
                    let p = r.org + r.dir * h.t;
                    let to = light - p;
                    let mut s = Ray::new(p, to.normalize());
                    s.tnear = 1e-4 * radius;
                    s.tfar = to.length();
                    s
                })
            })
            .collect();
    }
    let mut hits = vec![Hit::MISS; packet];
    let mut occ = vec![false; packet];
    let mut soa: Vec<Box<PacketRays>> = rays
        .chunks(packet)
        .map(|c| {
            let mut p = PacketRays::new();
            p.count = c.len();
            for (i, r) in c.iter().enumerate() {
                p.set(i, r);
            }
            p
        })
        .collect();
    if !mode.ends_with("soa") {
        soa.clear();
    }
    let mut soa_hits = PacketHits::new();
    let mut times = Vec::new();
    let mut count = 0usize;
    for _ in 0..reps {
        count = 0;
        let t0 = Instant::now();
        match mode {
            "single" => {
                for r in &rays {
                    count += frame.intersect(r).is_hit() as usize;
                }
            }
            "shadow" => {
                for r in &rays {
                    count += frame.occluded(r) as usize;
                }
            }
            "packet" => {
                for p in rays.chunks(packet) {
                    frame
                        .intersect_packet(p, &mut hits[..p.len()])
                        .expect("packet");
                    count += hits[..p.len()].iter().filter(|h| h.is_hit()).count();
                }
            }
            "shadow-packet" => {
                for p in rays.chunks(packet) {
                    frame
                        .occluded_packet(p, &mut occ[..p.len()])
                        .expect("packet");
                    count += occ[..p.len()].iter().filter(|&&o| o).count();
                }
            }
            "packet-soa" => {
                for p in &soa {
                    frame
                        .intersect_packet_soa(p, &mut soa_hits)
                        .expect("packet");
                    count += (0..p.count).filter(|&i| soa_hits.get(i).is_hit()).count();
                }
            }
            "shadow-packet-soa" => {
                for p in &soa {
                    frame.occluded_packet_soa(p, &mut occ).expect("packet");
                    count += occ[..p.count].iter().filter(|&&o| o).count();
                }
            }
            m => panic!("unknown mode {m}"),
        }
        times.push(t0.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    let t = times[times.len() / 2];
    println!(
        "{mode}: {} rays, {count} hits, median {:.2} ms, {:.2} Mrays/s",
        rays.len(),
        t * 1e3,
        rays.len() as f64 / t / 1e6
    );
}
