use super::*;
pub(crate) use crate::accel::testing::{brute, pool, random_mesh, Rng};
use crate::accel::BuildCtx;
use crate::geometry::TriangleMesh;
use crate::math::Vec3;
use crate::types::BuildKind;

/// Every builder of the engine.
pub(crate) const ALL_BUILDERS: [BuildKind; 4] = [
    BuildKind::SweepSah,
    BuildKind::BinnedSah,
    BuildKind::SpatialMedian,
    BuildKind::Morton,
];

/// Every primitive referenced exactly once; children inside parents; leaves bound their
/// triangles and respect the size limit; depth bounded.
fn check_invariants(bvh: &Bvh, mesh: &TriangleMesh) {
    let mut seen = vec![0u32; mesh.len()];
    for &p in &bvh.prims {
        seen[p as usize] += 1;
    }
    assert!(seen.iter().all(|&c| c == 1), "each triangle exactly once");
    let mut reached = vec![false; bvh.nodes.len()];
    let mut stack = vec![0usize];
    while let Some(i) = stack.pop() {
        assert!(!reached[i], "node {i} reached twice");
        reached[i] = true;
        let n = &bvh.nodes[i];
        if n.is_leaf() {
            assert!(n.count() as usize <= MAX_LEAF && n.count() > 0);
            for &p in &bvh.prims[n.offset as usize..(n.offset + n.count()) as usize] {
                assert!(bvh.node_bounds(i).contains(&mesh.triangle_bounds(p)));
            }
        } else {
            for c in [n.offset as usize, n.offset as usize + 1] {
                assert!(c > i, "children follow parents");
                assert!(bvh.node_bounds(i).contains(&bvh.node_bounds(c)));
                stack.push(c);
            }
        }
    }
    assert!(reached.iter().all(|&r| r), "no orphan nodes");
    assert!(bvh.depth() <= built::MAX_DEPTH);
}

#[test]
fn build_invariants_on_several_sizes() {
    let pool = pool();
    for build in ALL_BUILDERS {
        let ctx = BuildCtx {
            pool: &pool,
            build,
            lazy: false,
            grid: Default::default(),
        };
        // Sizes straddle the sequential and parallel build paths.
        for (n, seed) in [(1, 1), (2, 2), (7, 3), (100, 4), (5000, 5), (20000, 6)] {
            let mesh = random_mesh(n, seed);
            let bvh = Bvh::build(&mesh, &ctx).unwrap();
            check_invariants(&bvh, &mesh);
            assert!(bvh.sah_cost() > 0.0, "{build:?}");
        }
    }
}

#[test]
fn sah_quality_orders_the_builders() {
    // The sweep build minimises the SAH greedily; binning comes close; the spatial median and
    // Morton builds, with no cost function, cost more.
    let pool = pool();
    let mesh = random_mesh(20000, 9);
    let cost = |build| {
        Bvh::build(
            &mesh,
            &BuildCtx {
                pool: &pool,
                build,
                lazy: false,
                grid: Default::default(),
            },
        )
        .unwrap()
        .sah_cost()
    };
    let (sweep, binned, median, morton) = (
        cost(BuildKind::SweepSah),
        cost(BuildKind::BinnedSah),
        cost(BuildKind::SpatialMedian),
        cost(BuildKind::Morton),
    );
    assert!(binned <= sweep * 1.10, "binned {binned} vs sweep {sweep}");
    assert!(
        sweep < median && sweep < morton,
        "sweep {sweep} median {median} morton {morton}"
    );
}

#[test]
fn coincident_centroids_still_split() {
    // 1000 identical triangles: no cost function can separate them, the fallbacks must.
    let v = vec![Vec3::ZERO, Vec3::X, Vec3::Y];
    let t: Vec<[u32; 3]> = (0..1000).map(|_| [0, 1, 2]).collect();
    let mesh = TriangleMesh::new(v, t.into());
    let pool = pool();
    for build in ALL_BUILDERS {
        let bvh = Bvh::build(
            &mesh,
            &BuildCtx {
                pool: &pool,
                build,
                lazy: false,
                grid: Default::default(),
            },
        )
        .unwrap();
        check_invariants(&bvh, &mesh);
    }
}

#[test]
fn traversal_matches_brute_force_and_refit_tracks_motion() {
    let pool = pool();
    for build in ALL_BUILDERS {
        traversal_case(&pool, build);
    }
}

fn traversal_case(pool: &rayon::ThreadPool, build: BuildKind) {
    let ctx = BuildCtx {
        pool,
        build,
        lazy: false,
        grid: Default::default(),
    };
    let mut mesh = random_mesh(3000, 42);
    let bvh = Bvh::build(&mesh, &ctx).unwrap();
    let mut rng = Rng(7);
    let check = |bvh: &dyn Accel, mesh: &TriangleMesh, rng: &mut Rng| {
        for _ in 0..500 {
            let o = rng.vec() * 14.0 - 2.0;
            let d = rng.vec() - 0.5;
            let r = RayPre::new(o, d);
            let mut h = ObjHit::miss(f32::INFINITY);
            let found = bvh.intersect(mesh, &r, 0.0, &mut h);
            let b = brute(mesh, &r);
            assert_eq!(found, b.is_some());
            if let Some((t, p)) = b {
                assert!(p == h.prim || (t - h.t).abs() <= 1e-4 * t.abs());
            }
            assert_eq!(bvh.occluded(mesh, &r, 0.0, f32::INFINITY), b.is_some());
        }
    };
    check(&bvh, &mesh, &mut rng);
    // Move every vertex, refit, and check again.
    for v in mesh.vertices.iter_mut() {
        *v = Vec3::new(
            v.x * 0.5 + v.y.sin(),
            v.y + 2.0 * (v.x * 0.3).cos(),
            v.z * 1.5,
        );
    }
    let refit = bvh.updated(&mesh, None, &ctx).unwrap();
    check(refit.as_ref(), &mesh, &mut rng);
}

#[test]
fn every_instruction_set_gives_bit_identical_results() {
    let pool = pool();
    let mesh = random_mesh(4000, 77);
    let base = Bvh::build(
        &mesh,
        &BuildCtx {
            pool: &pool,
            build: BuildKind::BinnedSah,
            lazy: false,
            grid: Default::default(),
        },
    )
    .unwrap();
    let mut rng = Rng(99);
    let rays: Vec<RayPre> = (0..2000)
        .map(|i| {
            let mut d = rng.vec() - 0.5;
            if i % 7 == 0 {
                d.x = 0.0; // axis-parallel components take the huge-reciprocal path
            }
            RayPre::new(rng.vec() * 14.0 - 2.0, d)
        })
        .collect();
    let answers = |isa| {
        let mut b = base.clone();
        b.set_isa(isa);
        rays.iter()
            .map(|r| {
                let mut h = ObjHit::miss(f32::INFINITY);
                let found = b.intersect(&mesh, r, 0.0, &mut h);
                (
                    found,
                    h.t.to_bits(),
                    h.u.to_bits(),
                    h.v.to_bits(),
                    h.prim,
                    b.occluded(&mesh, r, 0.0, 5.0),
                )
            })
            .collect::<Vec<_>>()
    };
    let isas = crate::accel::isa::Isa::all_supported();
    let reference = answers(isas[0]);
    assert!(reference.iter().filter(|a| a.0).count() > 100);
    for &isa in &isas[1..] {
        assert_eq!(
            answers(isa),
            reference,
            "{isa:?} differs from {:?}",
            isas[0]
        );
    }
}

#[test]
fn refit_into_a_spare_equals_a_fresh_refit() {
    let pool = pool();
    let ctx = BuildCtx {
        pool: &pool,
        build: BuildKind::BinnedSah,
        lazy: false,
        grid: Default::default(),
    };
    let mut mesh = random_mesh(2000, 9);
    let bvh = Bvh::build(&mesh, &ctx).unwrap();
    // The spare: an older version of the same build (itself refitted once).
    let mut spare: Box<dyn Accel> = bvh.updated(&mesh, None, &ctx).unwrap();
    for v in mesh.vertices.iter_mut() {
        *v += Vec3::new(v.y.sin(), 0.3, v.x.cos()) * 0.2;
    }
    let fresh = bvh.updated(&mesh, None, &ctx).unwrap();
    assert!(bvh.refit_into(spare.as_mut(), &mesh, None, &ctx));
    let (a, b) = (
        fresh.as_ref() as *const dyn Accel as *const Bvh,
        spare.as_ref() as *const dyn Accel as *const Bvh,
    );
    // SAFETY: both are `Bvh`s made above.
    let (a, b) = unsafe { (&*a, &*b) };
    assert_eq!(a.nodes, b.nodes);
    for i in 0..a.nodes.len() {
        assert_eq!(a.node_bounds(i), b.node_bounds(i));
    }
    assert_eq!(a.wide.blocks.len(), b.wide.blocks.len());
    for (x, y) in a.wide.blocks.iter().zip(&b.wide.blocks) {
        assert_eq!((x.v, x.prim, x.degenerate), (y.v, y.prim, y.degenerate));
    }
    for (x, y) in a.wide.nodes.iter().zip(&b.wide.nodes) {
        assert_eq!((x.min, x.max, x.child), (y.min, y.max, y.child));
    }
    // Another build's tree is refused.
    let mut other: Box<dyn Accel> = Box::new(Bvh::build(&mesh, &ctx).unwrap());
    assert!(!bvh.refit_into(other.as_mut(), &mesh, None, &ctx));
}

/// The wide tree's current boxes, lane by lane, with the blocks.
fn wide_state(b: &Bvh) -> Vec<u8> {
    let mut out = Vec::new();
    for n in &b.wide.nodes {
        for x in n.min.iter().chain(&n.max).flatten() {
            out.extend(x.to_bits().to_le_bytes());
        }
        for c in n.child {
            out.extend(c.to_le_bytes());
        }
    }
    for k in &b.wide.blocks {
        for x in k.v.iter().flatten().flatten() {
            out.extend(x.to_bits().to_le_bytes());
        }
        for p in k.prim {
            out.extend(p.to_le_bytes());
        }
        out.push(k.degenerate);
    }
    out
}

/// Moves every vertex, collapsing some triangles to lines and points (degenerate after the
/// move, not before) and flattening some onto axis planes.
fn deform(mesh: &mut TriangleMesh, k: f32) {
    for (i, v) in mesh.vertices.iter_mut().enumerate() {
        *v = Vec3::new(
            v.x * 0.5 + (k * v.y).sin(),
            v.y + 2.0 * (v.x * 0.3).cos(),
            v.z * k,
        );
        match i % 97 {
            0 => *v = Vec3::ZERO,
            1 => *v = Vec3::new(v.x, 0.0, 0.0),
            _ => {}
        }
    }
    for t in mesh.triangles.iter().step_by(13) {
        let p = mesh.vertices[t[0] as usize];
        mesh.vertices[t[1] as usize] = p;
    }
}

#[test]
fn direct_wide_refit_equals_the_two_pass_refit() {
    let pool = pool();
    for build in ALL_BUILDERS {
        let ctx = BuildCtx {
            pool: &pool,
            build,
            lazy: false,
            grid: Default::default(),
        };
        // Sizes straddle the one-leaf tree and the sequential and parallel refit paths.
        for (n, seed) in [(1, 1), (5, 2), (300, 3), (20000, 4), (70000, 5)] {
            let mut mesh = random_mesh(n, seed);
            let bvh = Bvh::build(&mesh, &ctx).unwrap();
            for k in [1.5, 0.7] {
                deform(&mut mesh, k);
                let mut direct = bvh.try_clone().unwrap();
                pool.install(|| direct.refit(&mesh));
                let mut two = bvh.try_clone().unwrap();
                two.refit_two_pass(&mesh);
                assert_eq!(wide_state(&direct), wide_state(&two), "{build:?} {n}");
                for i in 0..bvh.nodes.len() {
                    assert_eq!(
                        direct.node_bounds(i),
                        two.nodes[i].bounds(),
                        "{build:?} {n}"
                    );
                }
                assert_eq!(direct.sah_cost(), two.sah_cost());
                assert_eq!(Accel::bounds(&direct), two.nodes[0].bounds());
                check_invariants(&direct, &mesh);
                // Every box is tight: the union of its triangles' (a fresh fit's).
                let mut fresh = direct.nodes.clone();
                super::refit::fit(&mut fresh, &direct.prims, &|p| mesh.triangle_bounds(p));
                for (i, f) in fresh.iter().enumerate() {
                    assert_eq!(direct.node_bounds(i), f.bounds());
                }
                let degenerate = direct.wide.blocks.iter().map(|b| b.degenerate.count_ones());
                if n >= 300 {
                    assert!(degenerate.sum::<u32>() > 0, "the deformation makes slivers");
                }
            }
        }
    }
}

#[test]
fn refitted_trees_trace_like_brute_force_after_repeated_refits() {
    let pool = pool();
    let ctx = BuildCtx {
        pool: &pool,
        build: BuildKind::BinnedSah,
        lazy: false,
        grid: Default::default(),
    };
    let mut mesh = random_mesh(20000, 11);
    let bvh = Bvh::build(&mesh, &ctx).unwrap();
    let mut spare: Box<dyn Accel> = bvh.updated(&mesh, None, &ctx).unwrap();
    let mut rng = Rng(3);
    for k in [1.2, 0.8, 1.7] {
        deform(&mut mesh, k);
        assert!(bvh.refit_into(spare.as_mut(), &mesh, None, &ctx));
        for _ in 0..300 {
            let r = RayPre::new(rng.vec() * 14.0 - 2.0, rng.vec() - 0.5);
            let mut h = ObjHit::miss(f32::INFINITY);
            let found = spare.intersect(&mesh, &r, 0.0, &mut h);
            let b = brute(&mesh, &r);
            assert_eq!(found, b.is_some());
            if let Some((t, p)) = b {
                assert!(p == h.prim || (t - h.t).abs() <= 1e-4 * t.abs());
            }
        }
    }
}

/// A torus mesh (shared vertices: a moved vertex dirties all its triangles).
fn torus_mesh() -> TriangleMesh {
    let m = crate::geometry::shapes::torus(120, 60, 3.0, 1.0);
    let v = m.vertices.iter().map(|p| Vec3::from_array(*p)).collect();
    TriangleMesh::new(v, m.triangles.into())
}

#[test]
fn partial_refit_equals_the_full_refit() {
    let pool = pool();
    for build in ALL_BUILDERS {
        let ctx = BuildCtx {
            pool: &pool,
            build,
            lazy: false,
            grid: Default::default(),
        };
        for (name, mut mesh) in [("soup", random_mesh(20000, 7)), ("torus", torus_mesh())] {
            let mut cur = Bvh::build(&mesh, &ctx).unwrap();
            let mut rng = Rng(9);
            // Nothing, a few, some and most vertices moved (the last refits in full).
            for share in [0.0, 0.001, 0.05, 0.9] {
                let old = mesh.clone();
                for v in mesh.vertices.iter_mut() {
                    if rng.next_f32() < share {
                        *v += (rng.vec() - 0.5) * 2.0;
                    }
                }
                let mut full = cur.try_clone().unwrap();
                pool.install(|| full.refit(&mesh));
                let mut part = cur.try_clone().unwrap();
                let partial = pool
                    .install(|| part.wide.refit_partial(&mesh, &old))
                    .unwrap();
                assert_eq!(partial, share < 0.1, "{build:?} {name} {share}");
                if !partial {
                    pool.install(|| part.refit(&mesh));
                }
                let what = format!("{build:?} {name} {share}");
                assert_eq!(wide_state(&part), wide_state(&full), "{what}");
                for i in 0..cur.nodes.len() {
                    assert_eq!(part.node_bounds(i), full.node_bounds(i), "{what}");
                }
                assert_eq!(part.sah_cost(), full.sah_cost(), "{what}");
                check_invariants(&part, &mesh);
                // Through the trait, as the scene calls it, and into a spare that fits an
                // older mesh than `cur` (the double buffer's).
                let mut via = cur.updated(&mesh, Some(&old), &ctx).unwrap();
                let via = via.as_any_mut().downcast_mut::<Bvh>().unwrap();
                assert_eq!(wide_state(via), wide_state(&full), "{what}");
                cur = part;
            }
        }
    }
}

#[test]
fn partial_refit_into_a_spare_compares_with_the_spares_vertices() {
    let pool = pool();
    let ctx = BuildCtx {
        pool: &pool,
        build: BuildKind::BinnedSah,
        lazy: false,
        grid: Default::default(),
    };
    let m0 = torus_mesh();
    let bvh = Bvh::build(&m0, &ctx).unwrap();
    // Frame 1 moves vertex 10, frame 2 vertex 500: the spare (fitting frame 0) must take
    // both, although frame 2 differs from frame 1 by one vertex only.
    let mut m1 = m0.clone();
    m1.vertices[10] += Vec3::splat(0.5);
    let cur = bvh.updated(&m1, Some(&m0), &ctx).unwrap();
    let mut m2 = m1.clone();
    m2.vertices[500] -= Vec3::splat(0.5);
    let mut spare: Box<dyn Accel> = Box::new(bvh.try_clone().unwrap());
    assert!(cur.refit_into(spare.as_mut(), &m2, Some(&m0), &ctx));
    let mut full = bvh.try_clone().unwrap();
    pool.install(|| full.refit(&m2));
    let spare = spare.as_any_mut().downcast_mut::<Bvh>().unwrap();
    assert_eq!(wide_state(spare), wide_state(&full));
}
