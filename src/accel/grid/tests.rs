use super::macrocells::MACRO;
use super::resolution::PAD;
use super::*;
use crate::accel::kernels::is_degenerate;
use crate::accel::testing::{brute, overlaps, pool, random_mesh, room_mesh, Rng};
use glam::DVec3;

pub(super) const BUILDERS: [BuildKind; 2] = [BuildKind::GridBounds, BuildKind::GridOverlap];

/// Every combination of the traversal options.
pub(super) fn all_options() -> impl Iterator<Item = GridOptions> {
    (0..4).map(|k| GridOptions {
        macrocells: k & 1 != 0,
        mailbox: k & 2 != 0,
        ..Default::default()
    })
}

pub(super) fn build(mesh: &TriangleMesh, build: BuildKind, grid: GridOptions) -> Grid {
    let pool = pool();
    Grid::build(
        mesh,
        &BuildCtx {
            pool: &pool,
            build,
            lazy: false,
            grid,
        },
    )
    .unwrap()
}

/// Coordinates of every cell of the grid with its box.
fn cells(g: &Grid) -> impl Iterator<Item = ([u32; 3], Aabb)> + '_ {
    let [nx, ny, nz] = g.shape.dims;
    (0..nz).flat_map(move |z| {
        (0..ny).flat_map(move |y| {
            (0..nx).map(move |x| {
                let c = [x, y, z];
                let lo = g.shape.lo + Vec3::new(x as f32, y as f32, z as f32) * g.shape.cell;
                (c, Aabb::new(lo, lo + g.shape.cell))
            })
        })
    })
}

/// Every triangle is in every cell it overlaps, and only in cells its box (or, inserted by
/// overlap, the triangle itself) nearly reaches; macrocells are flagged exactly where a cell
/// holds something.
fn check_invariants(g: &Grid, mesh: &TriangleMesh, builder: BuildKind) {
    let mut full = vec![false; g.cells.macrocells.full.len()];
    let pad = (g.shape.cell * PAD * 4.0).as_dvec3();
    for (c, cell) in cells(g) {
        let held: std::collections::HashSet<u32> =
            g.cell(g.shape.index(c)).iter().copied().collect();
        assert_eq!(
            held.len(),
            g.cell(g.shape.index(c)).len(),
            "a triangle twice in a cell"
        );
        if !held.is_empty() {
            let m = c.map(|x| x / MACRO);
            full[m[0] as usize
                + g.cells.macrocells.dims[0] as usize
                    * (m[1] as usize + g.cells.macrocells.dims[1] as usize * m[2] as usize)] = true;
        }
        let (lo, hi) = (cell.min.as_dvec3(), cell.max.as_dvec3());
        let eps = DVec3::splat(1e-6) * (hi - lo);
        for p in 0..mesh.len() as u32 {
            let tri = mesh.triangle(p);
            if is_degenerate(&tri) {
                assert!(!held.contains(&p), "zero-area triangles stay out");
                continue;
            }
            if overlaps(&tri, lo + eps, hi - eps) {
                assert!(held.contains(&p), "triangle {p} overlaps cell {c:?}");
            }
            if held.contains(&p) {
                let b = build::bounds(&tri);
                let near = if builder == BuildKind::GridOverlap {
                    overlaps(&tri, lo - pad, hi + pad)
                } else {
                    (b.min.as_dvec3().cmple(hi + pad) & b.max.as_dvec3().cmpge(lo - pad)).all()
                };
                assert!(
                    near,
                    "{builder:?}: triangle {p} in cell {c:?} it does not reach"
                );
            }
        }
    }
    let flagged: Vec<bool> = g.cells.macrocells.full.iter().map(|&f| f != 0).collect();
    assert_eq!(flagged, full, "macrocell flags");
}

#[test]
fn every_triangle_is_in_every_cell_it_overlaps() {
    for b in BUILDERS {
        for (n, seed) in [(1, 1), (2, 2), (9, 3), (300, 4), (3000, 5)] {
            let mesh = random_mesh(n, seed);
            let g = build(&mesh, b, GridOptions::default());
            check_invariants(&g, &mesh, b);
            assert!(g.sah_cost() > 0.0);
            assert!(g.references() >= n, "every triangle is in some cell");
        }
        let room = room_mesh(12);
        let g = build(&room, b, GridOptions::default());
        check_invariants(&g, &room, b);
    }
}

/// The overlap test leaves out cells the bounds would fill: fewer references, and the cells
/// it keeps are those a triangle reaches.
#[test]
fn insertion_by_overlap_holds_fewer_references_than_by_bounds() {
    let mesh = random_mesh(3000, 6);
    let bounds = build(&mesh, BuildKind::GridBounds, GridOptions::default());
    let overlap = build(&mesh, BuildKind::GridOverlap, GridOptions::default());
    assert_eq!(bounds.dims(), overlap.dims());
    assert!(
        overlap.references() < bounds.references(),
        "{} vs {}",
        overlap.references(),
        bounds.references()
    );
    assert!(overlap.sah_cost() < bounds.sah_cost());
}

/// The density sets the cell count, about that many cells per triangle, near-cubical.
#[test]
fn the_density_sets_the_cell_count() {
    let mesh = random_mesh(20000, 7);
    for density in [0.5, 2.0, 8.0] {
        let g = build(
            &mesh,
            BuildKind::GridBounds,
            GridOptions {
                cells_per_triangle: density,
                ..Default::default()
            },
        );
        let cells = g.shape.cells() as f32;
        let want = density * 20000.0;
        assert!(
            cells > want * 0.7 && cells < want * 1.4,
            "{density}: {cells}"
        );
        let c = g.shape.cell;
        assert!(
            c.max_element() < c.min_element() * 1.5,
            "near-cubical cells {c}"
        );
    }
    // A flat mesh (a room's floor alone) still gets cells of finite size.
    let flat = TriangleMesh::new(
        vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 0.0)],
        vec![[0, 1, 2], [1, 3, 2]].into(),
    );
    let g = build(&flat, BuildKind::GridBounds, GridOptions::default());
    assert!(g.shape.cell.min_element() > 0.0);
}

#[test]
fn an_empty_or_degenerate_mesh_builds_a_grid_rays_miss() {
    let flat = TriangleMesh::new(
        vec![Vec3::ZERO, Vec3::X, Vec3::X * 2.0],
        vec![[0, 1, 2]].into(),
    );
    for mesh in [TriangleMesh::new(vec![], vec![].into()), flat] {
        let g = build(&mesh, BuildKind::Default, GridOptions::default());
        let r = RayPre::new(Vec3::new(0.5, -1.0, 0.0), Vec3::Y);
        let mut h = ObjHit::miss(f32::INFINITY);
        assert!(!g.intersect(&mesh, &r, 0.0, &mut h));
        assert!(!g.occluded(&mesh, &r, 0.0, f32::INFINITY));
        assert_eq!(g.sah_cost(), 0.0);
    }
}

/// Rays from everywhere (inside and outside the grid), some axis-parallel, some lying in
/// the room's planes or along cell boundaries, against the brute force, with every builder
/// and option: the same closest distance bit for bit (one triangle test) and occlusion.
#[test]
fn traversal_matches_brute_force_with_every_option() {
    let mut rng = Rng(17);
    for (label, mesh, scale) in [
        ("random", random_mesh(3000, 42), 14.0),
        ("room", room_mesh(10), 12.0),
    ] {
        for builder in BUILDERS {
            for options in all_options() {
                let g = build(&mesh, builder, options);
                let mut hits = 0;
                for i in 0..1500 {
                    let mut o = rng.vec() * scale - 1.0;
                    let mut d = rng.vec() - 0.5;
                    match i % 7 {
                        0 => d.x = 0.0,
                        1 => (d.y, d.z) = (0.0, 0.0),
                        2 => (o.z, d.z) = (0.0, 0.0),
                        3 => (o.x, o.y) = (o.x.round(), o.y.round()),
                        // Along a cell boundary of the grid itself.
                        4 => {
                            o.x = g.shape.lo.x + g.shape.cell.x * 3.0;
                            d.x = 0.0;
                        }
                        _ => {}
                    }
                    let r = RayPre::new(o, d);
                    let mut h = ObjHit::miss(f32::INFINITY);
                    let found = g.intersect(&mesh, &r, 0.0, &mut h);
                    let b = brute(&mesh, &r);
                    assert_eq!(
                        found,
                        b.is_some(),
                        "{label} {builder:?} {options:?} ray {i} {r:?}"
                    );
                    if let Some((t, _)) = b {
                        assert_eq!(h.t.to_bits(), t.to_bits(), "{label} {options:?} ray {i}");
                        hits += 1;
                        assert!(g.occluded(&mesh, &r, 0.0, t * 1.001));
                    }
                    assert_eq!(g.occluded(&mesh, &r, 0.0, f32::INFINITY), b.is_some());
                }
                assert!(hits > 300, "{label}: only {hits} hits");
            }
        }
    }
}

/// A ray interval that starts past the origin (`tnear`) or ends early (`tfar`) sees only
/// the hits inside it, as brute force over that interval.
#[test]
fn intervals_limit_the_hits() {
    let mesh = random_mesh(2000, 9);
    let g = build(&mesh, BuildKind::GridOverlap, GridOptions::default());
    let mut rng = Rng(3);
    for i in 0..2000 {
        let r = RayPre::new(rng.vec() * 14.0 - 2.0, rng.vec() - 0.5);
        let (tnear, tfar) = (rng.next_f32() * 5.0, 5.0 + rng.next_f32() * 10.0);
        let mut want: Option<f32> = None;
        for p in 0..mesh.len() as u32 {
            let [a, b, c] = mesh.triangle(p);
            let limit = want.unwrap_or(tfar);
            if let Some(h) = crate::geometry::intersect_triangle(&r, a, b, c, tnear, limit) {
                want = Some(h.t);
            }
        }
        let mut h = ObjHit::miss(tfar);
        assert_eq!(
            g.intersect(&mesh, &r, tnear, &mut h),
            want.is_some(),
            "ray {i}"
        );
        if let Some(t) = want {
            assert_eq!(h.t.to_bits(), t.to_bits(), "ray {i}");
        }
        assert_eq!(
            g.occluded(&mesh, &r, tnear, tfar),
            want.is_some(),
            "ray {i}"
        );
    }
}

/// A rebuild in an older grid's memory makes the very grid a fresh build makes, whether
/// the new mesh is larger, smaller or the same size, and with the other builder.
#[test]
fn a_rebuild_in_place_equals_a_fresh_build() {
    let pool = pool();
    for (from, to, builder) in [
        (3000, 3000, BuildKind::GridBounds),
        (500, 4000, BuildKind::GridOverlap),
        (4000, 200, BuildKind::GridBounds),
    ] {
        let (a, b) = (random_mesh(from, 1), random_mesh(to, 2));
        let ctx = BuildCtx {
            pool: &pool,
            build: builder,
            lazy: false,
            grid: GridOptions::default(),
        };
        let mut reused = Grid::build(&a, &ctx).unwrap();
        assert!(reused.rebuild_in_place(&b, &ctx).unwrap());
        let fresh = Grid::build(&b, &ctx).unwrap();
        assert_eq!(reused.shape, fresh.shape);
        for c in 0..fresh.shape.cells() {
            assert_eq!(reused.cell(c), fresh.cell(c), "cell {c}");
        }
        assert_eq!(reused.cells.macrocells.full, fresh.cells.macrocells.full);
        assert_eq!(reused.sah_cost(), fresh.sah_cost());
        check_invariants(&reused, &b, builder);
    }
}

/// Rays whose direction dwarfs the grid along one axis (an instance scaled by 1e22: the
/// fuzz target's finding) cross it within less than an ulp of `t`; the walk cannot place
/// their cells, and they must still find what brute force finds, alone and in packets.
#[test]
fn rays_too_steep_for_the_walk_find_what_brute_force_finds() {
    let mesh = random_mesh(300, 11);
    let mut rng = Rng(12);
    for options in all_options() {
        let g = build(&mesh, BuildKind::GridBounds, options);
        let mut hits = 0;
        for p in 0..mesh.len() as u32 {
            let [a, b, c] = mesh.triangle(p);
            let target = (a + b + c) / 3.0;
            let dir = Vec3::new(rng.next_f32() - 0.5, 1.2e23, 40.0 + rng.next_f32() * 30.0);
            let r = RayPre::new(target + dir * 0.2, dir);
            let (tnear, tfar) = (-0.35, 1.5);
            let mut want: Option<f32> = None;
            for q in 0..mesh.len() as u32 {
                let [a, b, c] = mesh.triangle(q);
                let limit = want.unwrap_or(tfar);
                if let Some(h) = crate::geometry::intersect_triangle(&r, a, b, c, tnear, limit) {
                    want = Some(h.t);
                }
            }
            let mut h = ObjHit::miss(tfar);
            assert_eq!(g.intersect(&mesh, &r, tnear, &mut h), want.is_some(), "{p}");
            if let Some(t) = want {
                hits += 1;
                assert_eq!(h.t.to_bits(), t.to_bits(), "{p}");
            }
            assert_eq!(g.occluded(&mesh, &r, tnear, tfar), want.is_some(), "{p}");
        }
        assert!(hits > 100, "{hits}");
    }
}
