use super::{any as any_avx2, closest as closest_avx2};
use crate::accel::bvh::tests::ALL_BUILDERS;
use crate::accel::bvh::traverse_wide;
use crate::accel::bvh::{build_with, Bvh};
use crate::accel::isa::avx2_or_skip;
use crate::accel::isa::Isa;
use crate::accel::{ObjHit, PacketQuery, PacketStats};
use crate::geometry::{shapes, TriangleMesh};
use crate::math::{Ray, Vec3};
use crate::types::BuildKind;

fn rng(state: &mut u64) -> f32 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    (*state >> 40) as f32 / (1u64 << 24) as f32
}

/// A torus, a sphere and loose random triangles, some of them degenerate.
fn scene() -> TriangleMesh {
    let mut v: Vec<Vec3> = Vec::new();
    let mut t: Vec<[u32; 3]> = Vec::new();
    for (m, off) in [
        (shapes::torus(48, 24, 2.0, 0.6), Vec3::ZERO),
        (shapes::sphere(40, 1.0), Vec3::new(3.0, 1.0, 0.5)),
    ] {
        let b = v.len() as u32;
        v.extend(m.vertices.iter().map(|p| Vec3::from(*p) + off));
        t.extend(m.triangles.iter().map(|tr| tr.map(|i| i + b)));
    }
    let mut s = 7u64;
    for i in 0..300 {
        let c = Vec3::new(rng(&mut s), rng(&mut s), rng(&mut s)) * 8.0 - 4.0;
        let b = v.len() as u32;
        for _ in 0..3 {
            let d = Vec3::new(rng(&mut s), rng(&mut s), rng(&mut s)) - 0.5;
            v.push(c + d * 0.7);
        }
        // Every 50th triangle is degenerate (a repeated vertex).
        t.push(if i % 50 == 0 {
            [b, b, b + 2]
        } else {
            [b, b + 1, b + 2]
        });
    }
    TriangleMesh::new(v, t.into())
}

fn bvh(mesh: &TriangleMesh, kind: BuildKind) -> Bvh {
    let bounds: Vec<_> = (0..mesh.len() as u32)
        .map(|p| mesh.triangle_bounds(p))
        .collect();
    let mut b = Bvh::for_mesh(build_with(kind, &bounds).unwrap(), mesh).unwrap();
    b.set_isa(Isa::Avx2);
    b
}

struct Case {
    rays: Vec<(Vec3, Vec3, f32, f32)>,
    first: usize,
    /// Rays that run along shared edges by design, so that most hits are exact ties
    /// (both triangles meet the ray at the same `t`, decided in double precision).
    along_edges: bool,
}

/// Packets of many shapes: coherent camera tiles (common origin or not), partial and
/// offset packets, inactive rays, axis-parallel directions, cut intervals, rays from
/// inside the geometry.
fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    let eye = Vec3::new(0.5, 0.3, 9.0);
    let tile = |x0: f32, y0: f32, n: usize, w: f32, jitter: bool| {
        let mut s = 99u64;
        let mut rays = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let px = x0 + w * i as f32 / n as f32;
                let py = y0 + w * j as f32 / n as f32;
                let o = if jitter {
                    eye + Vec3::new(rng(&mut s), rng(&mut s), 0.0) * 0.2
                } else {
                    eye
                };
                rays.push((o, Vec3::new(px, py, -1.0), 0.0, f32::INFINITY));
            }
        }
        rays
    };
    for (x0, y0) in [(-0.5, -0.5), (-0.1, -0.2), (0.1, 0.05), (0.6, 0.6)] {
        out.push(Case {
            rays: tile(x0, y0, 16, 0.3, false),
            first: 0,
            along_edges: false,
        });
        out.push(Case {
            rays: tile(x0, y0, 8, 0.1, true),
            first: 0,
            along_edges: false,
        });
    }
    let mut partial = tile(-0.2, -0.2, 16, 0.4, false);
    partial.truncate(37);
    out.push(Case {
        rays: partial.clone(),
        first: 5,
        along_edges: false,
    });
    // Inactive rays (empty interval), cut intervals and a single ray.
    let mut mixed = tile(-0.3, -0.3, 16, 0.5, false);
    for (i, r) in mixed.iter_mut().enumerate() {
        match i % 7 {
            0 => r.3 = f32::NEG_INFINITY,
            1 => r.3 = 8.5,
            2 => r.2 = 9.0,
            _ => {}
        }
    }
    out.push(Case {
        rays: mixed,
        first: 3,
        along_edges: false,
    });
    out.push(Case {
        rays: vec![(eye, Vec3::new(0.0, 0.1, -1.0), 0.0, f32::INFINITY)],
        first: 0,
        along_edges: false,
    });
    // Axis-parallel rays, some lying in box faces of the loose triangles' grid.
    let mut par = Vec::new();
    for i in 0..64 {
        let x = -3.0 + 0.1 * i as f32;
        par.push((Vec3::new(x, 0.0, 9.0), Vec3::new(0.0, 0.0, -1.0), 0.0, 1e30));
        par.push((
            Vec3::new(x, 0.5, 9.0),
            Vec3::new(0.25, 0.0, -1.0),
            0.0,
            1e30,
        ));
    }
    out.push(Case {
        rays: par,
        first: 0,
        along_edges: true,
    });
    // Three axis permutations in one packet, interleaved: two with enough rays to be
    // traced as packets of their own, one with too few (ray by ray).
    let mut s = 11u64;
    let mixed_axes = (0..83)
        .map(|i| {
            let (a, b) = (5.0 * rng(&mut s) - 2.5, 5.0 * rng(&mut s) - 2.5);
            match i % 10 {
                0..=4 => (Vec3::new(a, b, 9.0), Vec3::new(0.1 * b, 0.1 * a, -1.0)),
                5..=8 => (Vec3::new(9.0, a, b), Vec3::new(-1.0, 0.1 * a, 0.1 * b)),
                _ => (Vec3::new(a, 9.0, b), Vec3::new(0.1 * a, -1.0, 0.1 * b)),
            }
        })
        .map(|(o, d)| (o, d, 0.0, f32::INFINITY))
        .collect();
    out.push(Case {
        rays: mixed_axes,
        first: 2,
        along_edges: false,
    });
    // Rays from inside the torus outwards, sharing the dominant axis.
    let mut s = 5u64;
    let inside = (0..200)
        .map(|_| {
            let d = Vec3::new(rng(&mut s) - 0.5, rng(&mut s) - 0.5, 1.0);
            (Vec3::new(2.0, 0.013, 0.01), d, 0.0, f32::INFINITY)
        })
        .collect();
    out.push(Case {
        rays: inside,
        first: 0,
        along_edges: false,
    });
    out
}

fn load(case: &Case) -> Box<PacketQuery> {
    let mut q = PacketQuery::new();
    q.len = case.rays.len();
    for (i, &(o, d, tn, tf)) in case.rays.iter().enumerate() {
        let mut r = Ray::new(o, d);
        (r.tnear, r.tfar) = (tn, tf);
        q.set(i, &r);
        q.prim[i] = crate::accel::NO_PRIM;
    }
    q.precompute(0);
    q
}

#[test]
fn packets_match_single_rays_bit_for_bit() {
    if !avx2_or_skip("packets_match_single_rays_bit_for_bit") {
        return;
    }
    let mesh = scene();
    let mut s = PacketStats::default();
    for kind in ALL_BUILDERS {
        let b = bvh(&mesh, kind);
        for (ci, case) in cases().iter().enumerate() {
            let mut q = load(case);
            let before = load(case);
            // SAFETY: AVX2 was detected.
            unsafe { closest_avx2(&b.wide, &mut q, case.first) };
            s.add(&q.stats);
            let (mut hits, mut ties) = (0, 0);
            for i in 0..q.len {
                let (t, prim) = (q.t[i].to_bits(), q.prim[i]);
                if i < case.first || !before.active(i) {
                    assert_eq!((t, prim), (before.t[i].to_bits(), before.prim[i]));
                    continue;
                }
                let mut h = ObjHit::miss(before.t[i]);
                traverse_wide::closest(Isa::Avx2, &b.wide, &q.ray(i), q.tnear[i], &mut h);
                let got = (t, q.u[i].to_bits(), q.v[i].to_bits(), prim);
                let want = (h.t.to_bits(), h.u.to_bits(), h.v.to_bits(), h.prim);
                if h.prim != crate::accel::NO_PRIM {
                    assert_eq!(t, want.0, "{kind:?} case {ci} ray {i}");
                    if got != want {
                        // A tie between leaves (a ray through a shared edge or vertex):
                        // the visiting order decides, and the packet's order follows its
                        // first active ray. The packet's triangle must be hit at that t.
                        let tri = mesh.triangle(prim);
                        let again = crate::geometry::intersect_triangle(
                            &q.ray(i),
                            tri[0],
                            tri[1],
                            tri[2],
                            q.tnear[i],
                            f32::INFINITY,
                        );
                        assert_eq!(again.map(|h| h.t.to_bits()), Some(t), "case {ci} ray {i}");
                        ties += 1;
                    }
                    hits += 1;
                } else {
                    assert_eq!(prim, crate::accel::NO_PRIM, "{kind:?} case {ci} ray {i}");
                }
            }
            // Ties are each checked above; outside the cases built for them, they stay rare
            // (so that the check above is not what most rays pass by).
            assert!(
                case.along_edges || ties * 10 <= hits.max(10),
                "{kind:?} case {ci}: {ties} ties of {hits}"
            );
        }
    }
    assert!(
        s.early_hit > 0 && s.last_resort > 0 && s.packets > 0,
        "{s:?}"
    );
    // Both leaf paths ran: the cases hold packets with one origin and jittered ones;
    // and the packet of three axis permutations had some rays traced ray by ray.
    assert!(s.common_origin > 0 && s.common_origin < s.packets, "{s:?}");
    assert!(s.fallback_packets > 0, "{s:?}");
}

#[test]
fn occlusion_packets_match_single_rays() {
    if !avx2_or_skip("occlusion_packets_match_single_rays") {
        return;
    }
    let mesh = scene();
    for kind in ALL_BUILDERS {
        let b = bvh(&mesh, kind);
        let (mut occluded, mut free) = (0, 0);
        for case in cases() {
            let mut q = load(&case);
            let before = load(&case);
            // SAFETY: AVX2 was detected.
            unsafe { any_avx2(&b.wide, &mut q, case.first) };
            for i in case.first..q.len {
                if !before.active(i) {
                    continue;
                }
                let want =
                    traverse_wide::any(Isa::Avx2, &b.wide, &q.ray(i), q.tnear[i], before.t[i]);
                let got = q.t[i] == f32::NEG_INFINITY;
                assert_eq!(got, want, "ray {i}");
                if got {
                    occluded += 1;
                } else {
                    free += 1;
                    assert_eq!(q.t[i], before.t[i]);
                }
            }
        }
        assert!(occluded > 100 && free > 100, "{kind:?}: {occluded} {free}");
    }
}
