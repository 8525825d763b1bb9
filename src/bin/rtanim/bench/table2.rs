//! `rtanim bench --table2`: the reference's Table 2 (section 6.2.2): how the DynBVH packet
//! traversal decides a box, as shares of all box decisions: (A) early hit (the first active
//! ray hits), (B) frustum exit (interval arithmetic shows no ray can hit), (C) last resort
//! (the remaining rays are tested). Ray casting with 16x16-ray packets, as in the reference,
//! on the shared meshes and the faerie at one keyframe.

use glam::Vec3;
use rtanim::{AccelKind, Hit, Motion, Ray, Scene};

use super::assets::{bounds, Assets};
use super::options::Options;
use super::rays;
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

pub fn run(o: &Options, assets: &Assets) -> Result<(), String> {
    let (w, h) = if o.quick { (256, 256) } else { (1024, 1024) };
    let mut meshes: Vec<(String, rtanim::io::MeshData)> = Vec::new();
    for f in ["bunny.off", "armadillo.off", "camel.off"] {
        meshes.push((
            f.trim_end_matches(".off").into(),
            (*assets.mesh(f, 2.0)?).clone(),
        ));
    }
    let anim = rtanim::io::load_animation(assets.path("faerie.md2")).map_err(|e| e.to_string())?;
    let mut v = Vec::new();
    anim.vertices_at(0.0, &mut v);
    meshes.push((
        "faerie (frame 0)".into(),
        rtanim::io::MeshData {
            vertices: v,
            triangles: anim.triangles.clone(),
        },
    ));
    println!("## Table 2 (after the reference): DynBVH packet traversal, share of box decisions\n");
    println!(
        "rtanim {}: ray casting at {w}x{h}, 16x16-ray packets (`Frame::intersect_packet`), one \
         thread; each child box of each wide node visited counts once.\n",
        env!("CARGO_PKG_VERSION")
    );
    println!("| scene | triangles | (A) early hit | (B) frustum exit | (C) last resort | packets | ray by ray |");
    println!("| --- | ---: | ---: | ---: | ---: | ---: | ---: |");
    for (name, mesh) in &meshes {
        let mut scene = Scene::new(1).map_err(|e| e.to_string())?;
        scene.set_packet_stats(true);
        let id = scene
            .begin_object(AccelKind::Bvh, Motion::Static)
            .map_err(|e| e.to_string())?;
        scene
            .push_triangles(&mesh.vertices, &mesh.triangles)
            .map_err(|e| e.to_string())?;
        scene.end_object().map_err(|e| e.to_string())?;
        scene.instantiate(id).map_err(|e| e.to_string())?;
        let frame = scene.end_frame().map_err(|e| e.to_string())?;
        let (lo, hi) = bounds(&mesh.vertices);
        let view = View::of_mesh(lo, hi, Vec3::Y * 3.0);
        let prim = tiled(&rays::primary(&view, w, h), w, h);
        let mut hits = vec![Hit::MISS; 256];
        scene.take_packet_stats();
        for p in prim.chunks(256) {
            frame
                .intersect_packet(p, &mut hits[..p.len()])
                .map_err(|e| e.to_string())?;
        }
        let s = scene.take_packet_stats();
        let all = (s.early_hit + s.frustum_exit + s.last_resort).max(1) as f64;
        let pct = |x: u64| 100.0 * x as f64 / all;
        println!(
            "| {name} | {} | {:.1}% | {:.1}% | {:.1}% | {} | {} |",
            mesh.triangles.len(),
            pct(s.early_hit),
            pct(s.frustum_exit),
            pct(s.last_resort),
            s.packets,
            s.fallback_packets
        );
    }
    println!("\nThe reference (Wald et al. 2007, binary BVH, 16x16 rays, 1024x1024):\n");
    println!("| scene | (A) early hit | (B) frustum exit | (C) last resort |");
    println!("| --- | ---: | ---: | ---: |");
    for (n, a, b, c) in REFERENCE {
        println!("| {n} | {a:.1}% | {b:.1}% | {c:.1}% |");
    }
    Ok(())
}
