//! The safe API's packet calls in both layouts (`Frame::intersect_packet` on an array of rays,
//! `Frame::intersect_packet_soa` on `PacketRays`) against its single-ray calls, on the bunny:
//! one identity instance (the packet goes straight to the object) and two transformed ones
//! (through the top level). The single-ray calls are checked against brute force in
//! `reference.rs`; here packets must match them bit for bit, but for which of two triangles
//! wins an exact tie between leaves.

mod common;

use common::*;
use rtanim::math::{Affine3A, Vec3};
use rtanim::{AccelKind, Frame, Hit, Motion, PacketHits, PacketRays, Ray, Scene, PACKET_MAX};

fn frame(transforms: &[Affine3A]) -> (std::sync::Arc<Frame>, ([f32; 3], [f32; 3])) {
    let mesh = load_mesh("bunny.off");
    let mut scene = Scene::new(2).expect("scene");
    let id = scene
        .begin_object(AccelKind::Bvh, Motion::Static)
        .expect("object");
    scene
        .push_triangles(&mesh.vertices, &mesh.triangles)
        .expect("triangles");
    scene.end_object().expect("end_object");
    for m in transforms {
        let inst = scene.instantiate(id).expect("instance");
        scene.set_transform(inst, *m).expect("transform");
    }
    (scene.end_frame().expect("frame"), bounds(&mesh.vertices))
}

/// Camera rays in 16x16 tiles, then random rays, some of them untraceable or with cut
/// intervals.
fn rays(lo: [f32; 3], hi: [f32; 3]) -> Vec<Ray> {
    let (w, h) = (64, 48);
    let cam = camera_rays(lo, hi, w, h);
    let mut out = Vec::new();
    for ty in (0..h).step_by(16) {
        for tx in (0..w).step_by(16) {
            for y in ty..ty + 16 {
                for x in tx..tx + 16 {
                    out.push(cam[y * w + x]);
                }
            }
        }
    }
    out.extend(random_rays(lo, hi, 700, 5));
    let mut rays: Vec<Ray> = out
        .iter()
        .map(|r| Ray {
            org: Vec3::new(r.org_x, r.org_y, r.org_z),
            dir: Vec3::new(r.dir_x, r.dir_y, r.dir_z),
            tnear: r.tnear,
            tfar: r.tfar,
        })
        .collect();
    for (i, r) in rays.iter_mut().enumerate() {
        match i % 53 {
            0 => r.dir = Vec3::ZERO,
            1 => r.org.x = f32::NAN,
            2 => (r.tnear, r.tfar) = (3.0, 1.0),
            3 => r.tfar *= 0.5,
            _ => {}
        }
    }
    rays
}

fn same(a: &Hit, b: &Hit) -> bool {
    let bits = |h: &Hit| {
        (
            h.t.to_bits(),
            h.u.to_bits(),
            h.v.to_bits(),
            h.normal.to_array().map(f32::to_bits),
            h.prim_id,
            h.object_id,
            h.instance_id,
        )
    };
    bits(a) == bits(b)
}

fn check(label: &str, f: &Frame, rays: &[Ray]) {
    let single: Vec<Hit> = rays.iter().map(|r| f.intersect(r)).collect();
    let occluded: Vec<bool> = rays.iter().map(|r| f.occluded(r)).collect();
    assert!(single.iter().filter(|h| h.is_hit()).count() > rays.len() / 4);
    let mut soa = PacketRays::new();
    let mut hits = PacketHits::new();
    let (mut ties, mut n) = (0, 0);
    for (p, chunk) in rays.chunks(PACKET_MAX).enumerate() {
        let base = p * PACKET_MAX;
        let mut aos = vec![Hit::MISS; chunk.len()];
        f.intersect_packet(chunk, &mut aos).expect("packet");
        soa.count = chunk.len();
        for (i, r) in chunk.iter().enumerate() {
            soa.set(i, r);
        }
        f.intersect_packet_soa(&soa, &mut hits).expect("packet soa");
        let mut occ_aos = vec![false; chunk.len()];
        let mut occ_soa = vec![false; chunk.len()];
        f.occluded_packet(chunk, &mut occ_aos).expect("occluded");
        f.occluded_packet_soa(&soa, &mut occ_soa)
            .expect("occluded soa");
        for (i, want) in single[base..base + chunk.len()].iter().enumerate() {
            let got = hits.get(i);
            assert!(
                same(&aos[i], &got),
                "{label}: layouts differ on ray {}",
                base + i
            );
            if !same(&got, want) {
                // An exact tie: the same distance and instance, another triangle.
                assert_eq!(
                    (got.t.to_bits(), got.instance_id),
                    (want.t.to_bits(), want.instance_id),
                    "{label}: packet vs single ray {}",
                    base + i
                );
                ties += 1;
            }
            n += want.is_hit() as usize;
        }
        assert_eq!(occ_aos, occluded[base..base + chunk.len()], "{label}");
        assert_eq!(occ_soa, occluded[base..base + chunk.len()], "{label}");
    }
    assert!(ties * 100 <= n, "{label}: {ties} ties of {n} hits");
}

#[test]
fn packets_in_both_layouts_match_single_rays() {
    let (f, (lo, hi)) = frame(&[Affine3A::IDENTITY]);
    check("one identity instance", &f, &rays(lo, hi));
    let c = Vec3::from(lo).lerp(Vec3::from(hi), 0.5);
    let ms = [
        Affine3A::from_rotation_y(0.3),
        Affine3A::from_translation(c) * Affine3A::from_scale(Vec3::splat(0.5)),
    ];
    let (f, _) = frame(&ms);
    check("two transformed instances", &f, &rays(lo, hi));
}

#[test]
fn packet_counts_out_of_range_are_errors() {
    let (f, _) = frame(&[Affine3A::IDENTITY]);
    let mut soa = PacketRays::new();
    let mut hits = PacketHits::new();
    for count in [0, PACKET_MAX + 1] {
        soa.count = count;
        assert!(f.intersect_packet_soa(&soa, &mut hits).is_err());
        let mut occ = vec![false; PACKET_MAX + 1];
        assert!(f.occluded_packet_soa(&soa, &mut occ).is_err());
    }
    soa.count = 4;
    assert!(f.occluded_packet_soa(&soa, &mut [false; 3]).is_err());
    assert!(f.intersect_packet(&[], &mut []).is_err());
}
