//! `rtanim bench --table2`: the reference's Table 2 (section 6.2.2): how the DynBVH packet
//! traversal decides a box, as shares of all box decisions: (A) early hit (the first active
//! ray hits), (B) frustum exit (interval arithmetic shows no ray can hit), (C) last resort
//! (the remaining rays are tested). Ray casting with 16x16-ray packets, as in the reference,
//! on the shared meshes, the faerie at one keyframe, and an enclosed room where every ray
//! hits (after the reference's erw6 and conference scenes).

use glam::Vec3;
use rtanim::{AccelKind, Hit, Motion, Ray, Scene};

use super::assets::{bounds, Assets};
use super::options::Options;
use super::progress::progress;
use super::rays;
use super::room;
use super::scenario::View;

/// The reference's figures (16x16 rays per packet, from Wald et al. 2007).
const REFERENCE: [(&str, f64, f64, f64); 6] = [
    ("erw6", 52.3, 42.9, 4.8),
    ("conference", 51.9, 35.3, 12.8),
    ("soda hall", 49.5, 27.5, 23.0),
    ("toys", 49.7, 32.2, 18.1),
    ("runner", 44.1, 25.3, 30.6),
    ("fairy", 49.1, 30.2, 20.7),
];

/// Rays of a `w` x `h` image reordered into 16x16 tiles (row-major inside each tile).
fn tiled(prim: &[Ray], w: usize, h: usize) -> Vec<Ray> {
    let mut out = Vec::with_capacity(prim.len());
    for ty in (0..h).step_by(16) {
        for tx in (0..w).step_by(16) {
            for y in ty..(ty + 16).min(h) {
                for x in tx..(tx + 16).min(w) {
                    out.push(prim[y * w + x]);
                }
            }
        }
    }
    out
}

struct Row {
    name: String,
    triangles: usize,
    stats: rtanim::scene::PacketStats,
    /// Share of primary rays that hit something.
    hit_share: f64,
}

pub fn run(o: &Options, assets: &Assets) -> Result<(), String> {
    let (w, h): (usize, usize) = if o.quick { (256, 256) } else { (1024, 1024) };
    // Each scene with its view: the meshes seen from outside (many rays miss everything),
    // then the room seen from inside (every ray hits).
    let mut scenes: Vec<(String, rtanim::io::MeshData, View)> = Vec::new();
    for f in ["bunny.off", "armadillo.off", "camel.off"] {
        let mesh = (*assets.mesh(f, 2.0)?).clone();
        let (lo, hi) = bounds(&mesh.vertices);
        let view = View::of_mesh(lo, hi, Vec3::Y * 3.0);
        scenes.push((f.trim_end_matches(".off").into(), mesh, view));
    }
    let anim = rtanim::io::load_animation(assets.path("faerie.md2")).map_err(|e| e.to_string())?;
    let mut v = Vec::new();
    anim.vertices_at(0.0, &mut v);
    let faerie = rtanim::io::MeshData {
        vertices: v,
        triangles: anim.triangles.clone(),
    };
    let (lo, hi) = bounds(&faerie.vertices);
    let view = View::of_mesh(lo, hi, Vec3::Y * 3.0);
    scenes.push(("faerie (frame 0)".into(), faerie, view));
    let (mesh, view) = room::room(assets)?;
    scenes.push(("room (enclosed)".into(), mesh, view));

    let packets_per_scene = (w.div_ceil(16) * h.div_ceil(16)) as u64;
    let pb = progress(packets_per_scene * scenes.len() as u64, "packets");
    let mut rows = Vec::new();
    for (name, mesh, view) in &scenes {
        pb.set_message(name.clone());
        let err = |e: rtanim::Error| e.to_string();
        let mut scene = Scene::new(1).map_err(err)?;
        scene.set_packet_stats(true);
        let id = scene
            .begin_object(AccelKind::Bvh, Motion::Static)
            .map_err(err)?;
        scene
            .push_triangles(&mesh.vertices, &mesh.triangles)
            .map_err(err)?;
        scene.end_object().map_err(err)?;
        scene.instantiate(id).map_err(err)?;
        let frame = scene.end_frame().map_err(err)?;
        let prim = tiled(&rays::primary(view, w, h), w, h);
        let mut hits = vec![Hit::MISS; 256];
        let mut hit = 0usize;
        scene.take_packet_stats();
        for p in prim.chunks(256) {
            frame
                .intersect_packet(p, &mut hits[..p.len()])
                .map_err(err)?;
            hit += hits[..p.len()].iter().filter(|h| h.is_hit()).count();
            pb.inc(1);
        }
        rows.push(Row {
            name: name.clone(),
            triangles: mesh.triangles.len(),
            stats: scene.take_packet_stats(),
            hit_share: hit as f64 / prim.len() as f64,
        });
    }
    pb.finish_and_clear();
    print(&rows, w, h);
    Ok(())
}

/// Shares of (A) early hits, (B) frustum exits, (C) last resorts.
fn shares(s: &rtanim::scene::PacketStats) -> [f64; 3] {
    let all = (s.early_hit + s.frustum_exit + s.last_resort).max(1) as f64;
    [s.early_hit, s.frustum_exit, s.last_resort].map(|x| 100.0 * x as f64 / all)
}

fn print(rows: &[Row], w: usize, h: usize) {
    println!("## Table 2 (after the reference): DynBVH packet traversal, share of box decisions\n");
    println!(
        "rtanim {}: ray casting at {w}x{h}, 16x16-ray packets (`Frame::intersect_packet`), one \
         thread; each child box of each wide node visited counts once. The room is a closed box \
         ({:.0} x {:.1} x {:.0} units) with a conference table, 14 chairs, a cabinet and the \
         three meshes on the table, seen from inside.\n",
        env!("CARGO_PKG_VERSION"),
        2.0 * 6.0,
        3.2,
        2.0 * 4.5,
    );
    println!(
        "| scene | triangles | rays hitting | (A) early hit | (B) frustum exit | (C) last resort | \
         packets | ray by ray |"
    );
    println!("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |");
    for r in rows {
        let [a, b, c] = shares(&r.stats);
        println!(
            "| {} | {} | {:.1}% | {a:.1}% | {b:.1}% | {c:.1}% | {} | {} |",
            r.name,
            r.triangles,
            100.0 * r.hit_share,
            r.stats.packets,
            r.stats.fallback_packets
        );
    }
    println!("\nThe reference (Wald et al. 2007, binary BVH, 16x16 rays, 1024x1024):\n");
    println!("| scene | (A) early hit | (B) frustum exit | (C) last resort |");
    println!("| --- | ---: | ---: | ---: |");
    for (n, a, b, c) in REFERENCE {
        println!("| {n} | {a:.1}% | {b:.1}% | {c:.1}% |");
    }
    let room = rows.last().map(|r| shares(&r.stats)).unwrap_or_default();
    let outside = &rows[..rows.len().saturating_sub(1)];
    let span = |k: usize| {
        let v = outside.iter().map(|r| shares(&r.stats)[k]);
        let lo = v.clone().fold(f64::INFINITY, f64::min);
        let hi = v.fold(f64::NEG_INFINITY, f64::max);
        format!("{lo:.0}-{hi:.0}%")
    };
    let hits: Vec<f64> = outside.iter().map(|r| 100.0 * r.hit_share).collect();
    let hit_span = format!(
        "{:.0}-{:.0}%",
        hits.iter().copied().fold(f64::INFINITY, f64::min),
        hits.iter().copied().fold(f64::NEG_INFINITY, f64::max)
    );
    // Only a smaller image than the reference's needs this line.
    let size_note = if w < 1024 {
        format!(
            "- Image size: at {w}x{h} a 16x16 packet spans a wider solid angle than at the \
             reference's 1024x1024, so its rays agree less often and (C) grows.\n"
        )
    } else {
        String::new()
    };
    println!(
        "\nWhere and why the shares differ from the reference's:\n\n\
         - Node width: the reference counts the two children of each binary node, where the \
         parent's first ray usually hits one of them (about 50% early hits in every scene). \
         Here each decision is one of the eight children of a wide node (a wide node stands \
         for three binary levels), and the parent's first ray hits one or two of them, so far \
         fewer children are decided by an early hit and more by the frustum test: (A) {} on \
         the meshes and {:.0}% in the room, against 44-52% in the reference; (B) {} and \
         {:.0}%, against 25-43%.\n\
         - Scenes: the reference's erw6 (800 triangles) and conference (280k) are rooms seen \
         from inside, like the room here; soda hall is a building model, and toys, runner and \
         fairy are the animated scenes of the reference's Table 3. The meshes here stand \
         alone on an empty background (bunny, armadillo, camel, and the 654-triangle faerie, \
         not the reference's 180k-triangle fairy): {} of their rays hit. In the room every \
         ray hits; its shares, (A) {:.1}%, (B) {:.1}%, (C) {:.1}%, are the ones to set against \
         erw6's and conference's ((C) 4.8% and 12.8%).\n\
         {size_note}\
         - \"Packets\" counts traversals: a packet whose rays need two axis permutations is \
         traversed once per permutation. \"Ray by ray\": packets with a few rays of a minority \
         permutation, traced singly.",
        span(0),
        room[0],
        span(1),
        room[1],
        hit_span,
        room[0],
        room[1],
        room[2],
    );
}
