//! `rtanim bench --table3`: the reference's Table 3 (section 6.2.3): OpenRT-style kd-tree single
//! rays vs MLRT-style kd-tree packets vs DynBVH-style BVH packets, on the same scenes. Here:
//! the shared meshes, each traced through a kd-tree object and a BVH object (each engine's
//! default builder), one primary ray per pixel plus one shadow ray per hit, one thread, as
//! single rays and as 8x8 and 16x16 tile packets. Rays/s, with the reference's frames/s
//! beside them for the shape of the comparison, not its absolute numbers.

use std::sync::Arc;
use std::time::Instant;

use glam::Vec3;
use rtanim::{AccelKind, Frame, Hit, Motion, Ray, Scene};

use super::assets::{bounds, Assets};
use super::options::{build_name, Options};
use super::progress::{note, progress};
use super::rays::{self, HitRec, Tiles};
use super::rtanim_pipe::BUILD_THREADS;
use super::scenario::View;
use super::stats::median;

/// Engine and packet tile side (`None`: single rays) of each column, in column order.
const VARIANTS: [(AccelKind, Option<usize>, &str); 6] = [
    (AccelKind::KdTree, None, "kd-tree single rays"),
    (AccelKind::KdTree, Some(8), "kd-tree packets 8x8"),
    (AccelKind::KdTree, Some(16), "kd-tree packets 16x16"),
    (AccelKind::Bvh, None, "BVH single rays"),
    (AccelKind::Bvh, Some(8), "BVH packets 8x8"),
    (AccelKind::Bvh, Some(16), "BVH packets 16x16"),
];
/// The column every ratio is taken against: DynBVH's 16x16-ray packets.
const BASE: usize = 5;

/// The reference's Table 3 as far as the OCR is legible: frames/s of OpenRT (Pentium 4
/// 2.4 GHz), MLRTA (Xeon 3.2 GHz with HyperThreading) and the DynBVH BVH (Opteron 2.6 GHz).
/// `None`: no figure (animated scenes) or an unreadable one (see `UNREADABLE`).
const REFERENCE: [(&str, bool, &str, [Option<f64>; 3]); 6] = [
    ("erw6", false, "800", [Some(2.3), Some(50.7), Some(31.3)]),
    (
        "conference",
        false,
        "280k",
        [Some(1.9), Some(15.6), Some(9.3)],
    ),
    ("soda hall", false, "2.5M", [Some(1.8), None, Some(10.9)]),
    ("toys", true, "11k", [None, None, Some(51.9)]),
    ("runner", true, "78k", [None, None, Some(14.2)]),
    ("fairy", true, "180k", [None, None, Some(5.6)]),
];

/// Scene and column (0 OpenRT, 1 MLRTA, 2 BVH) of the figures the OCR leaves unreadable.
const UNREADABLE: [(&str, usize, &str); 1] = [("soda hall", 1, "\"24\": 2.4 or 24")];

/// Rays of one tile size, in tile order, with where each ray came from.
pub(super) struct Packets {
    prim: Vec<Ray>,
    /// Pixel of each primary ray.
    prim_px: Vec<u32>,
    /// Start of each tile's rays in `prim`, plus the end.
    prim_starts: Vec<usize>,
    /// The shadow rays of each tile's hits, tile after tile: one packet per tile with hits.
    shadow: Vec<Ray>,
    /// Index of each in the pixel-order shadow array.
    shadow_src: Vec<usize>,
    shadow_starts: Vec<usize>,
}

impl Packets {
    /// `shadow_of[pixel]`: the pixel's shadow ray in `shadow` (see [`shadow_of`]).
    pub(super) fn new(
        prim: &[Ray],
        shadow: &[Ray],
        shadow_of: &[Option<usize>],
        w: usize,
        h: usize,
        t: usize,
    ) -> Self {
        let tiles = Tiles::new(w, h, t);
        let mut p = Packets {
            prim: tiles.order.iter().map(|&i| prim[i as usize]).collect(),
            prim_px: tiles.order.clone(),
            prim_starts: tiles.starts.clone(),
            shadow: Vec::with_capacity(shadow.len()),
            shadow_src: Vec::with_capacity(shadow.len()),
            shadow_starts: vec![0],
        };
        for tile in tiles.iter() {
            for &px in tile {
                if let Some(s) = shadow_of[px as usize] {
                    p.shadow.push(shadow[s]);
                    p.shadow_src.push(s);
                }
            }
            // A tile without hits makes no shadow packet (a packet holds at least one ray).
            if p.shadow.len() > *p.shadow_starts.last().expect("starts at 0") {
                p.shadow_starts.push(p.shadow.len());
            }
        }
        p
    }
}

/// One traced object: a scene holding it with an identity instance, and its committed frame.
struct Traced {
    frame: Arc<Frame>,
    build: String,
    sah: f32,
    memory_mib: f64,
    _scene: Scene,
}

fn traced(kind: AccelKind, mesh: &rtanim::io::MeshData) -> Result<Traced, String> {
    let err = |e: rtanim::Error| e.to_string();
    let mut scene = Scene::new(BUILD_THREADS).map_err(err)?;
    let id = scene.begin_object(kind, Motion::Static).map_err(err)?;
    scene
        .push_triangles(&mesh.vertices, &mesh.triangles)
        .map_err(err)?;
    scene.end_object().map_err(err)?;
    scene.instantiate(id).map_err(err)?;
    let frame = scene.end_frame().map_err(err)?;
    let st = scene.object_stats(id).map_err(err)?;
    Ok(Traced {
        frame,
        build: build_name(st.build).to_string(),
        sah: st.sah_cost,
        memory_mib: st.memory_bytes as f64 / 1048576.0,
        _scene: scene,
    })
}

/// Results of one variant's last pass, in its own ray order (row order or tile order).
struct Outcome {
    hits: Vec<Hit>,
    occ: Vec<bool>,
}

/// Which shadow ray each pixel has: `rays::secondary` makes one per hit, in pixel order.
pub(super) fn shadow_of(hits: &[HitRec]) -> Vec<Option<usize>> {
    let mut k = 0;
    hits.iter()
        .map(|h| {
            h.is_hit().then(|| {
                k += 1;
                k - 1
            })
        })
        .collect()
}

/// Traces the primary rays, then the shadow rays, of one variant into `hits` and `occ`: the
/// single-ray arrays in row order, or the packets' arrays tile by tile.
pub(super) fn trace(
    f: &Frame,
    single: (&[Ray], &[Ray]),
    pk: Option<&Packets>,
    hits: &mut [Hit],
    occ: &mut [bool],
) -> Result<(), String> {
    let err = |e: rtanim::Error| e.to_string();
    match pk {
        None => {
            f.intersect_many(single.0, hits).map_err(err)?;
            f.occluded_many(single.1, occ).map_err(err)?;
        }
        Some(p) => {
            for s in p.prim_starts.windows(2) {
                f.intersect_packet(&p.prim[s[0]..s[1]], &mut hits[s[0]..s[1]])
                    .map_err(err)?;
            }
            for s in p.shadow_starts.windows(2) {
                f.occluded_packet(&p.shadow[s[0]..s[1]], &mut occ[s[0]..s[1]])
                    .map_err(err)?;
            }
        }
    }
    Ok(())
}

struct Row {
    name: String,
    triangles: usize,
    rays: usize,
    /// Median ms of primary + shadow rays per variant.
    ms: Vec<f64>,
    /// Primary rays with another triangle (or hit/miss) and shadow rays with another answer
    /// than the BVH's single rays, per variant.
    diffs: Vec<(usize, usize)>,
    engines: Vec<(String, f32, f64)>,
}

pub fn run(o: &Options, assets: &Assets) -> Result<(), String> {
    // Without --size, square images (at 128x128 a quick pass is ~10 ms, too short to rank the
    // columns on a shared machine).
    let (w, h) = if o.size_given {
        (o.width, o.height)
    } else if o.quick {
        (256, 256)
    } else {
        (512, 512)
    };
    let passes = o.passes.max(if o.quick { 5 } else { 9 });
    let mut rows = Vec::new();
    let files = ["bunny.off", "armadillo.off", "camel.off"];
    let pb = progress((files.len() * passes * VARIANTS.len()) as u64, "renders");
    for file in files {
        note(&pb, format!("table3: {file}"));
        pb.set_message(format!("{}: building", file.trim_end_matches(".off")));
        let mesh = assets.mesh(file, 2.0)?;
        let (lo, hi) = bounds(&mesh.vertices);
        let view = View::of_mesh(lo, hi, Vec3::new(-0.6, 1.0, 0.5).normalize() * 3.0);
        let engines = [
            traced(AccelKind::KdTree, &mesh)?,
            traced(AccelKind::Bvh, &mesh)?,
        ];
        let prim = rays::primary(&view, w, h);
        // The shadow rays come from the BVH's single-ray hits: every variant traces them all.
        let mut hits = vec![Hit::MISS; prim.len()];
        engines[1]
            .frame
            .intersect_many(&prim, &mut hits)
            .map_err(|e| e.to_string())?;
        let recs: Vec<HitRec> = hits
            .iter()
            .map(|x| {
                if x.is_hit() {
                    HitRec {
                        t: x.t,
                        inst: x.instance_id,
                        prim: x.prim_id,
                        normal: x.normal,
                    }
                } else {
                    HitRec::NONE
                }
            })
            .collect();
        let (shadow, _) = rays::secondary(&view, &prim, &recs, 0);
        let shadow_of = shadow_of(&recs);
        let packets = [
            Packets::new(&prim, &shadow, &shadow_of, w, h, 8),
            Packets::new(&prim, &shadow, &shadow_of, w, h, 16),
        ];
        let pk_of = |tile: Option<usize>| tile.map(|t| &packets[usize::from(t == 16)]);
        let mut out: Vec<Outcome> = VARIANTS
            .iter()
            .map(|_| Outcome {
                hits: vec![Hit::MISS; prim.len()],
                occ: vec![false; shadow.len()],
            })
            .collect();
        let mut times = vec![Vec::with_capacity(passes); VARIANTS.len()];
        pb.set_message(format!("{}: tracing", file.trim_end_matches(".off")));
        // Passes alternate the variants, so a load spike from elsewhere hits all of them.
        for _ in 0..passes {
            for (v, &(kind, tile, _)) in VARIANTS.iter().enumerate() {
                let e = &engines[usize::from(kind == AccelKind::Bvh)];
                let Outcome { hits, occ } = &mut out[v];
                let t0 = Instant::now();
                trace(&e.frame, (&prim, &shadow), pk_of(tile), hits, occ)?;
                times[v].push(t0.elapsed().as_secs_f64() * 1e3);
                pb.inc(1);
            }
        }
        // Every variant against the BVH's single rays, in pixel and shadow order.
        let base = &out[3];
        let diffs = VARIANTS
            .iter()
            .enumerate()
            .map(|(v, &(_, tile, _))| {
                let same = |a: &Hit, b: &Hit| a.is_hit() == b.is_hit() && a.prim_id == b.prim_id;
                let (mut dp, mut ds) = (0, 0);
                match pk_of(tile) {
                    None => {
                        dp = out[v]
                            .hits
                            .iter()
                            .zip(&base.hits)
                            .filter(|(a, b)| !same(a, b))
                            .count();
                        ds = out[v]
                            .occ
                            .iter()
                            .zip(&base.occ)
                            .filter(|(a, b)| a != b)
                            .count();
                    }
                    Some(p) => {
                        for (k, &px) in p.prim_px.iter().enumerate() {
                            dp += usize::from(!same(&out[v].hits[k], &base.hits[px as usize]));
                        }
                        for (k, &s) in p.shadow_src.iter().enumerate() {
                            ds += usize::from(out[v].occ[k] != base.occ[s]);
                        }
                    }
                }
                (dp, ds)
            })
            .collect();
        rows.push(Row {
            name: file.trim_end_matches(".off").to_string(),
            triangles: mesh.triangles.len(),
            rays: prim.len() + shadow.len(),
            ms: times.iter().map(|t| median(t)).collect(),
            diffs,
            engines: engines
                .iter()
                .map(|e| (e.build.clone(), e.sah, e.memory_mib))
                .collect(),
        });
    }
    pb.finish_and_clear();
    print(&rows, w, h, passes);
    Ok(())
}

fn print(rows: &[Row], w: usize, h: usize, passes: usize) {
    println!("## Table 3 (after the reference): kd-tree single rays and packets vs BVH packets\n");
    println!(
        "rtanim {}: {w}x{h} primary rays + one shadow ray per hit (toward a point light, from \
         the BVH's single-ray hits, so every column traces the same rays), one thread, median of \
         {passes} passes (the columns take turns within each pass). Single rays: \
         `Frame::intersect_many` / `occluded_many` in row order (the OpenRT-style column when \
         on the kd-tree); packets: `Frame::intersect_packet` per tile and `occluded_packet` on \
         the shadow rays of the tile's hits (DynBVH on the BVH; on the kd-tree the column that \
         stands for MLRT, though rtanim's kd-tree packets are groups of eight rays traversing \
         together, without MLRT's entry-point search and frustum culling). Each object has its \
         engine's default builder and one identity instance. Cells: \
         Mrays/s (primary and shadow rays together) and, in parentheses, the speed relative to \
         BVH packets 16x16 (DynBVH's packet size).\n",
        env!("CARGO_PKG_VERSION")
    );
    let head: Vec<&str> = VARIANTS.iter().map(|v| v.2).collect();
    println!("| scene | triangles | {} |", head.join(" | "));
    println!("| --- | ---: |{}", " ---: |".repeat(head.len()));
    for r in rows {
        let rate = |ms: f64| r.rays as f64 / ms / 1e3;
        let cells: Vec<String> =
            r.ms.iter()
                .map(|&ms| format!("{:.2} ({:.2}x)", rate(ms), r.ms[BASE] / ms))
                .collect();
        println!("| {} | {} | {} |", r.name, r.triangles, cells.join(" | "));
    }
    println!(
        "\nkd-tree over BVH, same kind of rays (> 1: the kd-tree is faster), and the rays whose \
         answer differs from the BVH's single rays (primary: hit/miss or triangle; shadow: \
         occlusion), per column:\n"
    );
    println!(
        "| scene | single rays | packets 8x8 | packets 16x16 | differing rays (primary / shadow): {} |",
        head.join(", ")
    );
    println!("| --- | ---: | ---: | ---: | --- |");
    for r in rows {
        // The BVH's single rays are what the others are compared with.
        let d: Vec<String> = r
            .diffs
            .iter()
            .enumerate()
            .map(|(v, (p, s))| {
                if v == 3 {
                    "ref".into()
                } else {
                    format!("{p} / {s}")
                }
            })
            .collect();
        println!(
            "| {} | {:.2} | {:.2} | {:.2} | {} |",
            r.name,
            r.ms[3] / r.ms[0],
            r.ms[4] / r.ms[1],
            r.ms[5] / r.ms[2],
            d.join(", ")
        );
    }
    println!("\nThe traced objects (builder in force, SAH cost under the shared model, structure + mesh memory):\n");
    println!("| scene | kd-tree | BVH |");
    println!("| --- | --- | --- |");
    for r in rows {
        let e: Vec<String> = r
            .engines
            .iter()
            .map(|(b, s, m)| format!("{b}, SAH {s:.2}, {m:.1} MiB"))
            .collect();
        println!("| {} | {} |", r.name, e.join(" | "));
    }
    println!(
        "\nThe reference's Table 3 (Wald et al. 2007, data from the DynBVH paper): frames/s with \
         simple shading, each system on its own CPU, so the columns differ in hardware as well \
         as in method. Read from the OCR of the reference, which drops most decimal points: a \
         value marked * was printed without one and is placed by the column's legible values; \
         the image size is unreadable (\"162gixels\"). In parentheses: relative to the BVH \
         column, computed from these figures.\n"
    );
    println!("| scene | animated | triangles | OpenRT kd-tree (Pentium 4 2.4 GHz) | MLRTA kd-tree (Xeon 3.2 GHz, HT) | DynBVH BVH (Opteron 2.6 GHz) |");
    println!("| --- | --- | ---: | ---: | ---: | ---: |");
    // Figures the OCR printed with their decimal point (all others lost it).
    let legible = [
        ("conference", 0),
        ("conference", 1),
        ("soda hall", 0),
        ("soda hall", 2),
        ("runner", 2),
    ];
    for (scene, anim, tris, fps) in REFERENCE {
        let cells: Vec<String> = (0..3)
            .map(
                |c| match (fps[c], UNREADABLE.iter().find(|u| u.0 == scene && u.1 == c)) {
                    (Some(v), _) => {
                        let mark = if legible.contains(&(scene, c)) {
                            ""
                        } else {
                            "*"
                        };
                        match fps[2] {
                            Some(b) if c != 2 => format!("{v:.1}{mark} ({:.2}x)", v / b),
                            _ => format!("{v:.1}{mark}"),
                        }
                    }
                    (None, Some(u)) => format!("unreadable ({})", u.2),
                    (None, None) => "-".into(),
                },
            )
            .collect();
        println!(
            "| {scene} | {} | {tris} | {} |",
            if anim { "yes" } else { "no" },
            cells.join(" | ")
        );
    }
}
