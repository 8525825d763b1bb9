//! `rtanim bench --table4`: the reference's Table 4 on the shared meshes: build time of the
//! full sweep SAH, the BIH-style spatial median and the binned SAH builders (plus Morton,
//! which the reference does not have), and render speed relative to the sweep SAH tree.
//! Render = one primary ray per pixel and a shadow ray per hit, one thread.

use std::sync::Arc;
use std::time::Instant;

use glam::{Affine3A, Vec3};
use rtanim::{AccelKind, BuildKind, Motion};

use super::assets::{bounds, Assets};
use super::engines::{Config, ENGINES};
use super::options::Options;
use super::pipeline::Pipeline;
use super::rays::{self, HitRec};
use super::rtanim_pipe::RtanimPipe;
use super::scenario::{Edit, View};
use super::stats::median;

const BUILDS: [(BuildKind, &str); 4] = [
    (BuildKind::SweepSah, "sweep SAH"),
    (BuildKind::SpatialMedian, "spatial median (BIH-style)"),
    (BuildKind::BinnedSah, "binned SAH"),
    (BuildKind::Morton, "Morton (LBVH)"),
];

struct Cell {
    build_ms: f64,
    lib_ms: f64,
    sah: f64,
    trace_ms: f64,
}

fn pipe_err(e: super::pipeline::PipeError) -> String {
    e.to_string()
}

pub fn run(o: &Options, assets: &Assets) -> Result<(), String> {
    let bvh = ENGINES
        .iter()
        .find(|e| e.kind == AccelKind::Bvh)
        .expect("bvh engine");
    let reps = if o.quick { 1 } else { 3 };
    let (w, h) = if o.size_given {
        (o.width, o.height)
    } else if o.quick {
        (128, 128)
    } else {
        (512, 512)
    };
    let passes = o.passes.max(if o.quick { 3 } else { 9 });
    let meshes = ["bunny.off", "armadillo.off", "camel.off"];
    let mut table: Vec<(String, usize, Vec<Cell>)> = Vec::new();
    for file in meshes {
        eprintln!("rtanim bench --table4: {file}");
        let mesh = assets.mesh(file, 2.0)?;
        let (lo, hi) = bounds(&mesh.vertices);
        let view = View::of_mesh(lo, hi, Vec3::new(-0.6, 1.0, 0.5).normalize() * 3.0);
        let prim = rays::primary(&view, w, h);
        // Builds, alternating builders within each repetition; the last tree of each is kept.
        let mut build_ms = vec![Vec::new(); BUILDS.len()];
        let mut lib_ms = vec![Vec::new(); BUILDS.len()];
        let mut pipes: Vec<Option<RtanimPipe>> = (0..BUILDS.len()).map(|_| None).collect();
        for _ in 0..reps {
            for (k, (b, _)) in BUILDS.iter().enumerate() {
                let cfg = Config {
                    engine: bvh,
                    build: *b,
                    update: None,
                };
                pipes[k] = None;
                let mut p = RtanimPipe::new(cfg).map_err(pipe_err)?;
                let add = [Edit::AddObject {
                    key: 0,
                    motion: Motion::Static,
                    mesh: Arc::clone(&mesh),
                }];
                let t0 = Instant::now();
                p.apply(&add).map_err(pipe_err)?;
                build_ms[k].push(t0.elapsed().as_secs_f64() * 1e3);
                lib_ms[k].push(p.last_build_ms(0).unwrap_or(f64::NAN));
                p.apply(&[Edit::Instantiate {
                    key: 0,
                    object: 0,
                    transform: Affine3A::IDENTITY,
                }])
                .map_err(pipe_err)?;
                p.commit().map_err(pipe_err)?;
                pipes[k] = Some(p);
            }
        }
        let mut pipes: Vec<RtanimPipe> = pipes.into_iter().map(|p| p.expect("built")).collect();
        // The shadow rays come from the sweep SAH tree's hits: every tree traces the same rays.
        let mut hits = vec![HitRec::NONE; prim.len()];
        pipes[0].intersect(&prim, &mut hits);
        let (shadow, _) = rays::secondary(&view, &prim, &hits, 0);
        let mut occ = vec![false; shadow.len()];
        let mut times = vec![Vec::new(); BUILDS.len()];
        for _ in 0..passes {
            for (k, p) in pipes.iter_mut().enumerate() {
                let t0 = Instant::now();
                p.intersect(&prim, &mut hits);
                p.occluded(&shadow, &mut occ);
                times[k].push(t0.elapsed().as_secs_f64() * 1e3);
            }
        }
        let cells: Vec<Cell> = pipes
            .iter()
            .enumerate()
            .map(|(k, p)| Cell {
                build_ms: median(&build_ms[k]),
                lib_ms: median(&lib_ms[k]),
                sah: p.stats().unwrap_or_default().sah,
                trace_ms: median(&times[k]),
            })
            .collect();
        table.push((
            file.trim_end_matches(".off").to_string(),
            mesh.triangles.len(),
            cells,
        ));
    }
    println!("## Table 4 (after the reference): BVH builders on the shared meshes\n");
    println!(
        "rtanim {}, {} build threads; build: begin_object..end_object (median of {reps}); render: \
         {w}x{h} primary rays + one shadow ray per hit, one thread (median of {passes} passes, the \
         builders' trees traced in turn); render speed relative to the sweep SAH tree (> 1: faster).\n",
        env!("CARGO_PKG_VERSION"),
        super::rtanim_pipe::BUILD_THREADS
    );
    let head: Vec<&str> = BUILDS.iter().map(|(_, n)| *n).collect();
    println!("| build time (ms) | triangles | {} |", head.join(" | "));
    println!("| --- | ---: |{}", " ---: |".repeat(head.len()));
    for (name, tris, cells) in &table {
        let v: Vec<String> = cells
            .iter()
            .map(|c| format!("{:.1} ({:.1})", c.build_ms, c.lib_ms))
            .collect();
        println!("| {name} | {tris} | {} |", v.join(" | "));
    }
    println!("\n(in parentheses: the library's own build time, `object_stats().last_update_ms`)\n");
    println!("| render speed vs sweep SAH | {} |", head.join(" | "));
    println!("| --- |{}", " ---: |".repeat(head.len()));
    for (name, _, cells) in &table {
        let base = cells[0].trace_ms;
        let v: Vec<String> = cells
            .iter()
            .map(|c| format!("{:.2} ({:.1} ms)", base / c.trace_ms, c.trace_ms))
            .collect();
        println!("| {name} | {} |", v.join(" | "));
    }
    println!("\n| SAH cost | {} |", head.join(" | "));
    println!("| --- |{}", " ---: |".repeat(head.len()));
    for (name, _, cells) in &table {
        let v: Vec<String> = cells.iter().map(|c| format!("{:.2}", c.sah)).collect();
        println!("| {name} | {} |", v.join(" | "));
    }
    Ok(())
}
