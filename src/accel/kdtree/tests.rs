use super::*;
use crate::accel::isa::Isa;
use crate::accel::testing::{brute, overlaps, pool, random_mesh, room_mesh, Rng};
use crate::accel::Accel;
use crate::math::Vec3;
use glam::DVec3;

/// Every builder of the engine.
pub(super) const BUILDERS: [BuildKind; 2] = [BuildKind::KdExactSah, BuildKind::KdBinnedSah];

pub(super) fn build(mesh: &TriangleMesh, build: BuildKind) -> KdTree {
    build_with(mesh, build, false)
}

pub(super) fn build_with(mesh: &TriangleMesh, build: BuildKind, lazy: bool) -> KdTree {
    let pool = pool();
    KdTree::build(
        mesh,
        &BuildCtx {
            pool: &pool,
            build,
            lazy,
            grid: Default::default(),
        },
    )
    .unwrap()
}

/// Every triangle lies in every leaf whose cell it overlaps, and only in leaves whose cell
/// it nearly overlaps; the tree's references stay in range and its depth bounded.
fn check_invariants(kd: &KdTree, mesh: &TriangleMesh) {
    let diag = (kd.bounds.max - kd.bounds.min).as_dvec3().length();
    let eps = DVec3::splat(1e-6 * diag);
    let mut leaves = 0;
    let mut stack = vec![(0usize, kd.bounds, 1usize)];
    while let Some((i, cell, depth)) = stack.pop() {
        assert!(depth <= MAX_DEPTH + 1);
        let n = kd.nodes[i];
        if !n.is_leaf() {
            let (k, s) = (n.axis(), n.split());
            assert!(
                s >= cell.min[k] && s <= cell.max[k],
                "split inside its cell"
            );
            assert!(n.below() > i && n.below() + 1 < kd.nodes.len());
            let (mut below, mut above) = (cell, cell);
            below.max[k] = s;
            above.min[k] = s;
            stack.push((n.below(), below, depth + 1));
            stack.push((n.below() + 1, above, depth + 1));
            continue;
        }
        leaves += 1;
        let mut held = std::collections::HashSet::new();
        let mut left = n.triangles();
        for b in kd.leaf_blocks(n) {
            for lane in 0..left.min(LANES) {
                assert!(held.insert(b.prim[lane]), "a triangle twice in one leaf");
                assert_eq!(b.triangle(lane), mesh.triangle(b.prim[lane]));
            }
            left = left.saturating_sub(LANES);
        }
        let (lo, hi) = (cell.min.as_dvec3(), cell.max.as_dvec3());
        for p in 0..mesh.len() as u32 {
            let tri = mesh.triangle(p);
            if is_degenerate(&tri) {
                assert!(!held.contains(&p), "zero-area triangles stay out");
                continue;
            }
            if overlaps(&tri, lo + eps, hi - eps) {
                assert!(held.contains(&p), "triangle {p} overlaps leaf {i} {cell:?}");
            }
            if held.contains(&p) {
                assert!(
                    overlaps(&tri, lo - eps, hi + eps),
                    "triangle {p} in leaf {i} {cell:?} it does not touch"
                );
            }
        }
    }
    assert_eq!(kd.nodes.len(), 2 * leaves - 1);
}

#[test]
fn every_triangle_is_in_every_cell_it_overlaps() {
    for b in BUILDERS {
        // Sizes straddle the exact evaluation of small nodes and the parallel paths.
        for (n, seed) in [(1, 1), (2, 2), (9, 3), (300, 4), (3000, 5)] {
            let mesh = random_mesh(n, seed);
            let kd = build(&mesh, b);
            check_invariants(&kd, &mesh);
            assert!(kd.sah_cost() > 0.0);
            assert!(kd.references() >= n, "every triangle is in some leaf");
        }
        let room = room_mesh(12);
        let kd = build(&room, b);
        check_invariants(&kd, &room);
        assert!(kd.node_count() > 1, "the room is split");
    }
}

/// The binned build approximates the exact one: its SAH cost is close, never far above.
#[test]
fn the_binned_build_costs_little_more_than_the_exact_one() {
    for (n, seed) in [(3000, 8), (20000, 9)] {
        let mesh = random_mesh(n, seed);
        let exact = build(&mesh, BuildKind::KdExactSah).sah_cost();
        let binned = build(&mesh, BuildKind::KdBinnedSah).sah_cost();
        assert!(binned < exact * 1.15, "{n}: binned {binned} exact {exact}");
    }
}

#[test]
fn an_empty_or_degenerate_mesh_builds_a_tree_rays_miss() {
    let flat = TriangleMesh::new(
        vec![Vec3::ZERO, Vec3::X, Vec3::X * 2.0],
        vec![[0, 1, 2]].into(),
    );
    for mesh in [TriangleMesh::new(vec![], vec![].into()), flat] {
        let kd = build(&mesh, BuildKind::Default);
        let r = RayPre::new(Vec3::new(0.5, -1.0, 0.0), Vec3::Y);
        let mut h = ObjHit::miss(f32::INFINITY);
        assert!(!kd.intersect(&mesh, &r, 0.0, &mut h));
        assert!(!kd.occluded(&mesh, &r, 0.0, f32::INFINITY));
        assert_eq!(kd.sah_cost(), 0.0);
    }
}

/// Rays from everywhere, some with axis-parallel directions and some lying in the room's
/// planes, against the brute force: the same closest distance bit for bit (one kernel),
/// the same occlusion, on every instruction set.
#[test]
fn traversal_matches_brute_force_on_every_instruction_set() {
    let mut rng = Rng(17);
    for (label, mesh, scale) in [
        ("random", random_mesh(3000, 42), 14.0),
        ("room", room_mesh(10), 12.0),
    ] {
        for builder in BUILDERS {
            let mut kd = build(&mesh, builder);
            let rays: Vec<RayPre> = (0..1500)
                .map(|i| {
                    let mut o = rng.vec() * scale - 1.0;
                    let mut d = rng.vec() - 0.5;
                    match i % 6 {
                        0 => d.x = 0.0,
                        1 => (d.y, d.z) = (0.0, 0.0),
                        // In a floor, along a wall, through grid lines.
                        2 => (o.z, d.z) = (0.0, 0.0),
                        3 => (o.x, o.y) = (o.x.round(), o.y.round()),
                        _ => {}
                    }
                    RayPre::new(o, d)
                })
                .collect();
            let mut hits = 0;
            for isa in Isa::all_supported() {
                kd.set_isa(isa);
                for (i, r) in rays.iter().enumerate() {
                    let mut h = ObjHit::miss(f32::INFINITY);
                    let found = kd.intersect(&mesh, r, 0.0, &mut h);
                    let b = brute(&mesh, r);
                    assert_eq!(
                        found,
                        b.is_some(),
                        "{label} {builder:?} {isa:?} ray {i} {r:?}"
                    );
                    if let Some((t, _)) = b {
                        assert_eq!(h.t.to_bits(), t.to_bits(), "{label} {isa:?} ray {i}");
                        hits += 1;
                        assert!(kd.occluded(&mesh, r, 0.0, t * 1.001));
                        assert!(
                            !kd.occluded(&mesh, r, 0.0, t * 0.999) || brute_before(&mesh, r, t)
                        );
                    }
                    assert_eq!(kd.occluded(&mesh, r, 0.0, f32::INFINITY), b.is_some());
                }
            }
            assert!(hits > 300, "{label}: only {hits} hits");
        }
    }
}

/// Whether some triangle is hit before `t * 0.999` (a second hit can lie that close).
fn brute_before(mesh: &TriangleMesh, r: &RayPre, t: f32) -> bool {
    brute(mesh, r).is_some_and(|(tt, _)| tt < t * 0.999)
}

/// A lazy tree leaves cells unbuilt until a ray reaches them, then finds what brute force
/// finds; built parts only grow, and tracing everything builds every cell.
#[test]
fn lazy_cells_build_when_reached_and_trace_like_brute_force() {
    let mesh = random_mesh(30000, 21);
    let mut rng = Rng(4);
    for builder in BUILDERS {
        let kd = build_with(&mesh, builder, true);
        assert!(kd.lazy.len() > 8, "{} cells", kd.lazy.len());
        let (nodes0, refs0) = kd.built_so_far();
        assert_eq!(refs0, 0, "no leaf is built before a ray comes");
        // A narrow bundle reaches few cells.
        let narrow: Vec<RayPre> = (0..64)
            .map(|_| {
                RayPre::new(
                    Vec3::new(-1.0, 5.0, 5.0),
                    Vec3::X + (rng.vec() - 0.5) * 0.01,
                )
            })
            .collect();
        for r in &narrow {
            let mut h = ObjHit::miss(f32::INFINITY);
            kd.intersect(&mesh, r, 0.0, &mut h);
            assert_eq!(
                h.t.to_bits(),
                brute(&mesh, r).map_or(f32::INFINITY, |b| b.0).to_bits()
            );
        }
        let (nodes1, refs1) = kd.built_so_far();
        let built = kd.lazy.iter().filter(|c| c.is_built()).count();
        assert!(
            built >= 1 && built < kd.lazy.len() / 2,
            "{builder:?}: {built} cells built"
        );
        assert!(nodes1 > nodes0 && refs1 > 0);
        // Rays from everywhere, closest and occlusion, until every cell is built.
        for i in 0..3000 {
            let r = RayPre::new(rng.vec() * 14.0 - 2.0, rng.vec() - 0.5);
            let b = brute(&mesh, &r);
            let mut h = ObjHit::miss(f32::INFINITY);
            assert_eq!(kd.intersect(&mesh, &r, 0.0, &mut h), b.is_some(), "ray {i}");
            if let Some((t, _)) = b {
                assert_eq!(h.t.to_bits(), t.to_bits(), "ray {i}");
            }
            assert_eq!(kd.occluded(&mesh, &r, 0.0, f32::INFINITY), b.is_some());
        }
        // Cells no random ray reached are built by a sweep through each one's centre.
        for c in &kd.lazy {
            let p = (c.cell.min + c.cell.max) * 0.5;
            let r = RayPre::new(Vec3::new(p.x, p.y, -100.0), Vec3::Z);
            let mut h = ObjHit::miss(f32::INFINITY);
            kd.intersect(&mesh, &r, 0.0, &mut h);
        }
        assert!(kd.lazy.iter().all(|c| c.is_built()));
        let (nodes2, refs2) = kd.built_so_far();
        assert!(nodes2 >= nodes1 && refs2 >= refs1);
        assert!(
            refs2 as usize >= mesh.len(),
            "every triangle is in some built leaf"
        );
    }
}

/// Four threads tracing one lazy tree at once build each cell once: the counts end as
/// those of the same tree traced by one thread, and every hit matches brute force.
#[test]
fn lazy_cells_build_once_under_concurrent_tracing() {
    let mesh = random_mesh(20000, 22);
    let rays: Vec<RayPre> = {
        let mut rng = Rng(8);
        (0..2000)
            .map(|_| RayPre::new(rng.vec() * 14.0 - 2.0, rng.vec() - 0.5))
            .collect()
    };
    let expected: Vec<u32> = rays
        .iter()
        .map(|r| brute(&mesh, r).map_or(f32::INFINITY, |b| b.0).to_bits())
        .collect();
    let sequential = build_with(&mesh, BuildKind::KdBinnedSah, true);
    for r in &rays {
        let mut h = ObjHit::miss(f32::INFINITY);
        sequential.intersect(&mesh, r, 0.0, &mut h);
    }
    let shared = build_with(&mesh, BuildKind::KdBinnedSah, true);
    std::thread::scope(|s| {
        for k in 0..4 {
            let (shared, mesh, rays, expected) = (&shared, &mesh, &rays, &expected);
            s.spawn(move || {
                // Each thread starts elsewhere, so that threads meet in cells being built.
                for j in 0..rays.len() {
                    let i = (j + k * 500) % rays.len();
                    let mut h = ObjHit::miss(f32::INFINITY);
                    shared.intersect(mesh, &rays[i], 0.0, &mut h);
                    assert_eq!(h.t.to_bits(), expected[i], "thread {k} ray {i}");
                }
            });
        }
    });
    assert_eq!(shared.built_so_far(), sequential.built_so_far());
}
