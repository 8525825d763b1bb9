//! `rtanim bench --table4`: the reference's Table 4 (section 6.4.2) on the shared meshes: build
//! time of the full sweep SAH, the BIH-style spatial median and the binned SAH builders (plus
//! Morton, which the reference does not have), and render speed relative to the sweep SAH
//! tree, with the reference's figures beside them. As in the reference, the builds run on one
//! thread and the render speed is that of DynBVH packets of 8x8 rays; here a render is one
//! primary ray per pixel and one shadow ray per hit, traced on one thread.

use std::sync::Arc;
use std::time::Instant;

use glam::{Affine3A, Vec3};
use rtanim::{AccelKind, BuildKind, Hit, Motion};

use super::assets::{bounds, Assets};
use super::engines::{Config, ENGINES};
use super::options::Options;
use super::pipeline::Pipeline;
use super::progress::{cpu_model, note, progress};
use super::rays::{self, HitRec};
use super::rtanim_pipe::RtanimPipe;
use super::scenario::{Edit, View};
use super::stats::median;
use super::table3::{shadow_of, trace, Packets};

const BUILDS: [(BuildKind, &str); 4] = [
    (BuildKind::SweepSah, "sweep SAH"),
    (BuildKind::SpatialMedian, "spatial median (BIH-style)"),
    (BuildKind::BinnedSah, "binned SAH"),
    (BuildKind::Morton, "Morton (LBVH)"),
];

/// The reference's builds, as the reference states them: one thread.
const BUILD_THREADS: u32 = 1;
/// The reference's packets: 8x8 rays.
const TILE: usize = 8;

/// The reference's Table 4 (Wald et al. 2007; one thread of a 2.6 GHz Xeon 5355, render
/// speed of the DynBVH system with 8x8-ray packets).
const REFERENCE: [RefRow; 4] = [
    RefRow {
        scene: "fairy",
        printed: "174K",
        triangles: 174_000,
        build_ms: [893.0, 33.0, 100.0],
        render: [0.80, 0.97],
    },
    RefRow {
        scene: "conf",
        printed: "282K",
        triangles: 282_000,
        build_ms: [1_400.0, 60.0, 172.0],
        render: [0.66, 0.90],
    },
    RefRow {
        scene: "buddha",
        printed: "1.08M",
        triangles: 1_080_000,
        build_ms: [6_500.0, 255.0, 469.0],
        render: [0.79, 0.88],
    },
    RefRow {
        scene: "thai statue",
        printed: "10M",
        triangles: 10_000_000,
        build_ms: [85_000.0, 3_300.0, 6_000.0],
        render: [0.84, 1.02],
    },
];

/// One scene of the reference's Table 4.
struct RefRow {
    scene: &'static str,
    /// The triangle count as the reference prints it.
    printed: &'static str,
    triangles: usize,
    /// Sweep SAH, BIH-style, binned SAH.
    build_ms: [f64; 3],
    /// BIH-style and binned SAH, relative to sweep SAH.
    render: [f64; 2],
}

struct Cell {
    build_ms: f64,
    lib_ms: f64,
    sah: f64,
    /// Median ms of one render with 8x8 packets (the reference's traversal).
    packet_ms: f64,
    /// Median ms of the same rays one at a time (the library's 8-wide single-ray traversal).
    single_ms: f64,
}

struct Row {
    name: String,
    triangles: usize,
    cells: Vec<Cell>,
}

fn pipe_err(e: super::pipeline::PipeError) -> String {
    e.to_string()
}

/// `ms` with a precision that suits its size.
fn ms(v: f64) -> String {
    if v >= 1_000.0 {
        format!("{:.1} s", v / 1e3)
    } else if v >= 100.0 {
        format!("{v:.0} ms")
    } else {
        format!("{v:.1} ms")
    }
}

fn pct(v: f64) -> String {
    format!("{:.0}%", 100.0 * v)
}

/// Smallest and largest of `v`, as `a-b` with `f` applied (one value when they agree).
fn range(v: impl Iterator<Item = f64>, f: impl Fn(f64) -> String) -> String {
    let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    let (a, b) = (f(lo), f(hi));
    if a == b {
        a
    } else {
        format!("{a}-{b}")
    }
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
    let steps_per_mesh = (reps + passes) * BUILDS.len();
    let pb = progress((meshes.len() * steps_per_mesh) as u64, "builds and renders");
    let mut rows: Vec<Row> = Vec::new();
    let mut threads = 0;
    for file in meshes {
        let name = file.trim_end_matches(".off");
        let mesh = assets.mesh(file, 2.0)?;
        let (lo, hi) = bounds(&mesh.vertices);
        let view = View::of_mesh(lo, hi, Vec3::new(-0.6, 1.0, 0.5).normalize() * 3.0);
        let prim = rays::primary(&view, w, h);
        // Builds, alternating builders within each repetition; the last tree of each is kept.
        let mut build_ms = vec![Vec::new(); BUILDS.len()];
        let mut lib_ms = vec![Vec::new(); BUILDS.len()];
        let mut pipes: Vec<Option<RtanimPipe>> = (0..BUILDS.len()).map(|_| None).collect();
        for _ in 0..reps {
            for (k, (b, label)) in BUILDS.iter().enumerate() {
                pb.set_message(format!("{name}: {label} build"));
                let cfg = Config {
                    engine: bvh,
                    build: *b,
                    update: None,
                };
                pipes[k] = None;
                let mut p = RtanimPipe::with_build_threads(cfg, BUILD_THREADS).map_err(pipe_err)?;
                threads = p.build_threads();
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
                pb.inc(1);
            }
        }
        let mut pipes: Vec<RtanimPipe> = pipes.into_iter().map(|p| p.expect("built")).collect();
        // The shadow rays come from the sweep SAH tree's hits: every tree traces the same rays.
        let mut recs = vec![HitRec::NONE; prim.len()];
        pipes[0].intersect(&prim, &mut recs);
        let (shadow, _) = rays::secondary(&view, &prim, &recs, 0);
        let packets = Packets::new(&prim, &shadow, &shadow_of(&recs), w, h, TILE);
        let mut hits = vec![Hit::MISS; prim.len()];
        let mut occ = vec![false; shadow.len()];
        let mut packet_times = vec![Vec::new(); BUILDS.len()];
        let mut single_times = vec![Vec::new(); BUILDS.len()];
        // Passes alternate the trees, so a load spike from elsewhere hits all of them.
        for _ in 0..passes {
            for (k, p) in pipes.iter_mut().enumerate() {
                pb.set_message(format!("{name}: rendering the {} tree", BUILDS[k].1));
                let f = Arc::clone(p.frame());
                let t0 = Instant::now();
                trace(&f, (&prim, &shadow), Some(&packets), &mut hits, &mut occ)?;
                packet_times[k].push(t0.elapsed().as_secs_f64() * 1e3);
                let t0 = Instant::now();
                trace(&f, (&prim, &shadow), None, &mut hits, &mut occ)?;
                single_times[k].push(t0.elapsed().as_secs_f64() * 1e3);
                pb.inc(1);
            }
        }
        let cells: Vec<Cell> = pipes
            .iter()
            .enumerate()
            .map(|(k, p)| Cell {
                build_ms: median(&build_ms[k]),
                lib_ms: median(&lib_ms[k]),
                sah: p.stats().unwrap_or_default().sah,
                packet_ms: median(&packet_times[k]),
                single_ms: median(&single_times[k]),
            })
            .collect();
        note(
            &pb,
            format!(
                "table4: {name}: builds {:.1} / {:.1} / {:.1} / {:.1} ms",
                cells[0].build_ms, cells[1].build_ms, cells[2].build_ms, cells[3].build_ms
            ),
        );
        rows.push(Row {
            name: name.to_string(),
            triangles: mesh.triangles.len(),
            cells,
        });
    }
    pb.finish_and_clear();
    print(&rows, threads, reps, w, h, passes);
    Ok(())
}

fn print(rows: &[Row], threads: usize, reps: usize, w: usize, h: usize, passes: usize) {
    println!("## Table 4 (after the reference): BVH builders on the shared meshes\n");
    println!(
        "rtanim {}, {threads} build thread(s) (the scene's build pool; the reference's builds ran \
         on one thread); build: begin_object..end_object (median of {reps}); render: {w}x{h} \
         primary rays + one shadow ray per hit, one thread, as 8x8-ray packets \
         (`Frame::intersect_packet` / `occluded_packet` per 8x8 tile, the DynBVH traversal the \
         reference measured with); median of {passes} passes, the builders' trees traced in \
         turn. Render speed relative to the sweep SAH tree (100%: as fast; above: faster).\n",
        env!("CARGO_PKG_VERSION")
    );
    println!("Ours beside the reference's, in the reference's layout:\n");
    println!(
        "| scene | triangles | build: sweep SAH | BIH-style | binned SAH | Morton | render: \
         BIH-style | binned SAH | Morton |"
    );
    println!("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |");
    for r in rows {
        let c = &r.cells;
        let rel = |k: usize| {
            format!(
                "{} ({:.2}x)",
                ms(c[k].build_ms),
                c[k].build_ms / c[0].build_ms
            )
        };
        let speed = |k: usize| pct(c[0].packet_ms / c[k].packet_ms);
        println!(
            "| {} (rtanim) | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.name,
            r.triangles,
            ms(c[0].build_ms),
            rel(1),
            rel(2),
            rel(3),
            speed(1),
            speed(2),
            speed(3)
        );
    }
    for RefRow {
        scene: name,
        printed: tris,
        build_ms: b,
        render: s,
        ..
    } in REFERENCE
    {
        println!(
            "| {name} (reference) | {tris} | {} | {} ({:.2}x) | {} ({:.2}x) | - | {} | {} | - |",
            ms(b[0]),
            ms(b[1]),
            b[1] / b[0],
            ms(b[2]),
            b[2] / b[0],
            pct(s[0]),
            pct(s[1])
        );
    }
    let head: Vec<&str> = BUILDS.iter().map(|(_, n)| *n).collect();
    println!(
        "\nOurs in detail: build time and, in parentheses, the library's own \
         (`object_stats().last_update_ms`):\n"
    );
    println!("| build time | triangles | {} |", head.join(" | "));
    println!("| --- | ---: |{}", " ---: |".repeat(head.len()));
    for r in rows {
        let v: Vec<String> = r
            .cells
            .iter()
            .map(|c| format!("{:.1} ({:.1}) ms", c.build_ms, c.lib_ms))
            .collect();
        println!("| {} | {} | {} |", r.name, r.triangles, v.join(" | "));
    }
    println!(
        "\nRender speed vs the sweep SAH tree, 8x8 packets (the table above) and single rays \
         (`intersect_many` / `occluded_many`, the library's 8-wide single-ray traversal), with \
         the render's median time:\n"
    );
    println!("| render | rays | {} |", head.join(" | "));
    println!("| --- | --- |{}", " ---: |".repeat(head.len()));
    for r in rows {
        for (kind, t) in [
            ("8x8 packets", (|c: &Cell| c.packet_ms) as fn(&Cell) -> f64),
            ("single rays", |c: &Cell| c.single_ms),
        ] {
            let base = t(&r.cells[0]);
            let v: Vec<String> = r
                .cells
                .iter()
                .map(|c| format!("{} ({:.1} ms)", pct(base / t(c)), t(c)))
                .collect();
            println!("| {} | {kind} | {} |", r.name, v.join(" | "));
        }
    }
    println!("\n| SAH cost | {} |", head.join(" | "));
    println!("| --- |{}", " ---: |".repeat(head.len()));
    for r in rows {
        let v: Vec<String> = r.cells.iter().map(|c| format!("{:.2}", c.sah)).collect();
        println!("| {} | {} |", r.name, v.join(" | "));
    }
    let ours = |k: usize, f: fn(&Cell, &Cell) -> f64| {
        range(rows.iter().map(|r| f(&r.cells[k], &r.cells[0])), |x| {
            format!("{x:.2}")
        })
    };
    let theirs = |k: usize| {
        range(
            REFERENCE.iter().map(|r| r.build_ms[k] / r.build_ms[0]),
            |x| format!("{x:.2}"),
        )
    };
    let per_tri = |v: f64, n: usize| v * 1e3 / n as f64;
    println!(
        "\nWhere and why ours differ from the reference's:\n\n\
         - Scenes: the shared meshes (20k-75k triangles), not the reference's fairy, conference, \
         buddha and thai statue (174k-10M triangles), so the absolute times and the render \
         speeds of the weaker trees are not comparable scene for scene.\n\
         - Hardware: one thread of this machine's {} against one of a 2007 2.6 GHz Xeon 5355 \
         (Clovertown); compare the ratios, not the milliseconds. Per triangle, the sweep SAH \
         build takes {} us here and {} us in the reference.\n\
         - Build ratios: the BIH-style build takes {}x the sweep's time here against {}x in \
         the reference, binned SAH {}x against {}x. The reference's baseline sweep \
         (Algorithm 1, section 6.1) sorts each node's primitives along each axis, O(N log^2 N); \
         ours sorts the centroids once per axis and partitions the sorted lists, O(N log N), \
         so the gap to the faster builders is smaller. Every time here also includes \
         what the reference's does not: copying the mesh into the object, collapsing the binary \
         tree into 8-wide nodes, and triangle blocks of eight for the SIMD tests.\n\
         - Render: the DynBVH packet traversal here descends 8-wide nodes (the eight child \
         boxes of a node are tested against the packet in turn, a decision each), where the \
         reference's steps through binary nodes, so a weaker tree costs the two traversals \
         different amounts of work. The spatial median and Morton trees render at {} and {} of \
         the sweep tree's speed here, against 66-84% for the BIH-style tree in the reference; \
         binned SAH at {} here, against 88-102%.\n\
         - Rays: the reference does not say which rays its render figures trace (its Table 3 \
         is primary rays with simple shading); here primary rays and one shadow ray per hit.\n\
         - SAH costs use the library's model (a leaf costs one test per block of eight \
         triangles), so they rank the trees of one mesh, not the meshes.\n\
         - Morton (LBVH) is not in the reference.",
        cpu_model(),
        range(
            rows.iter()
                .map(|r| per_tri(r.cells[0].build_ms, r.triangles)),
            |x| format!("{x:.2}")
        ),
        range(
            REFERENCE
                .iter()
                .map(|r| per_tri(r.build_ms[0], r.triangles)),
            |x| format!("{x:.1}")
        ),
        ours(1, |c, b| c.build_ms / b.build_ms),
        theirs(1),
        ours(2, |c, b| c.build_ms / b.build_ms),
        theirs(2),
        range(
            rows.iter()
                .map(|r| r.cells[0].packet_ms / r.cells[1].packet_ms),
            pct
        ),
        range(
            rows.iter()
                .map(|r| r.cells[0].packet_ms / r.cells[3].packet_ms),
            pct
        ),
        range(
            rows.iter()
                .map(|r| r.cells[0].packet_ms / r.cells[2].packet_ms),
            pct
        ),
    );
}
