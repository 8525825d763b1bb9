//! Reference tests: on the shared meshes and a procedural one, rays traced through the C ABI
//! (single rays, packets, occlusion) agree with an independent brute force, for static,
//! instanced (rotated, scaled), refitted and rebuilt objects, on the BVH, the kd-tree and the
//! uniform grid.

mod common;

use common::*;
use rtanim::ffi::*;
use rtanim::io::MeshData;

fn rays_for(
    mesh_lo: [f32; 3],
    mesh_hi: [f32; 3],
    random: usize,
    cam: usize,
    seed: u64,
) -> Vec<RtaRay> {
    let mut rays = random_rays(mesh_lo, mesh_hi, random, seed);
    rays.extend(camera_rays(mesh_lo, mesh_hi, cam, cam));
    rays.extend(awkward_rays(mesh_lo, mesh_hi, random / 8, seed + 1));
    rays
}

fn static_mesh(label: &str, mesh: &MeshData, accel: RtaAccel) {
    static_mesh_with(label, mesh, accel, RTA_BUILD_DEFAULT, false, 11);
}

/// A static object built with `build` (lazily when `lazy`), traced every way against the
/// reference with rays from `seed`; the builder in force is the one asked for.
fn static_mesh_with(
    label: &str,
    mesh: &MeshData,
    accel: RtaAccel,
    build: RtaBuild,
    lazy: bool,
    seed: u64,
) {
    let ctx = Ctx::new(2);
    let obj = ctx.add_mesh_with(accel, RTA_MOTION_STATIC, build, lazy, mesh);
    if build != RTA_BUILD_DEFAULT {
        assert_eq!(stats(&ctx, obj).build, build, "{label}");
    }
    let inst = ctx.instantiate(obj, &IDENTITY);
    ctx.end_frame();
    let tris: Vec<RefTri> = world_triangles(mesh, &IDENTITY)
        .into_iter()
        .enumerate()
        .map(|(p, t)| (t, p as u32, inst))
        .collect();
    let (lo, hi) = bounds(&mesh.vertices);
    check_all_paths(label, &ctx, &tris, &rays_for(lo, hi, 1200, 24, seed));
}

#[test]
fn bunny_static() {
    static_mesh("bunny", &load_mesh("bunny.off"), RTA_ACCEL_BVH);
}

#[test]
fn armadillo_static() {
    static_mesh("armadillo", &load_mesh("armadillo.off"), RTA_ACCEL_BVH);
}

#[test]
fn procedural_torus_static() {
    static_mesh("torus", &torus(120, 60, 2.0, 0.6), RTA_ACCEL_BVH);
}

#[test]
fn bunny_static_kdtree() {
    static_mesh("bunny kd", &load_mesh("bunny.off"), RTA_ACCEL_KDTREE);
}

#[test]
fn armadillo_and_camel_static_kdtree() {
    static_mesh(
        "armadillo kd",
        &load_mesh("armadillo.off"),
        RTA_ACCEL_KDTREE,
    );
    static_mesh("camel kd", &load_mesh("camel.off"), RTA_ACCEL_KDTREE);
}

/// The kd-tree's builders other than the default.
#[test]
fn bunny_static_kdtree_binned() {
    let mesh = load_mesh("bunny.off");
    let (kd, binned) = (RTA_ACCEL_KDTREE, RTA_BUILD_KD_BINNED_SAH);
    static_mesh_with("bunny kd binned", &mesh, kd, binned, false, 12);
}

/// Lazy kd-trees (cells built by the first ray to reach them, here often a packet's) trace
/// as eager ones do, for both builders.
#[test]
fn bunny_static_kdtree_lazy() {
    let mesh = load_mesh("bunny.off");
    for (build, label) in [
        (RTA_BUILD_KD_EXACT_SAH, "bunny kd lazy exact"),
        (RTA_BUILD_KD_BINNED_SAH, "bunny kd lazy binned"),
    ] {
        static_mesh_with(label, &mesh, RTA_ACCEL_KDTREE, build, true, 13);
    }
}

#[test]
fn procedural_torus_static_kdtree() {
    static_mesh("torus kd", &torus(120, 60, 2.0, 0.6), RTA_ACCEL_KDTREE);
}

#[test]
fn bunny_static_grid() {
    static_mesh("bunny grid", &load_mesh("bunny.off"), RTA_ACCEL_GRID);
}

#[test]
fn armadillo_and_camel_static_grid() {
    static_mesh(
        "armadillo grid",
        &load_mesh("armadillo.off"),
        RTA_ACCEL_GRID,
    );
    static_mesh("camel grid", &load_mesh("camel.off"), RTA_ACCEL_GRID);
}

#[test]
fn procedural_torus_static_grid() {
    static_mesh("torus grid", &torus(120, 60, 2.0, 0.6), RTA_ACCEL_GRID);
}

/// The grid's other builder, and each traversal option off, at a coarse and a fine density:
/// the same hits (traced every way) whatever the settings.
#[test]
fn bunny_static_grid_every_setting() {
    let mesh = load_mesh("bunny.off");
    let (lo, hi) = bounds(&mesh.vertices);
    let rays = rays_for(lo, hi, 500, 12, 14);
    for (build, density, flags) in [
        (RTA_BUILD_GRID_BOUNDS, 0.0, RTA_GRID_DEFAULT),
        (RTA_BUILD_GRID_BOUNDS, 0.3, 0),
        (RTA_BUILD_GRID_OVERLAP, 9.0, RTA_GRID_MACROCELLS),
        (RTA_BUILD_GRID_OVERLAP, 1.0, RTA_GRID_MAILBOX),
    ] {
        let ctx = Ctx::new(2);
        let obj = ctx.add_mesh_with(RTA_ACCEL_GRID, RTA_MOTION_STATIC, build, false, &mesh);
        let s = unsafe { rta_object_set_grid_options(ctx.0, obj, density, flags) };
        ctx.ok(s, "set_grid_options");
        let inst = ctx.instantiate(obj, &IDENTITY);
        ctx.end_frame();
        assert_eq!(stats(&ctx, obj).build, build);
        let tris: Vec<RefTri> = world_triangles(&mesh, &IDENTITY)
            .into_iter()
            .enumerate()
            .map(|(p, t)| (t, p as u32, inst))
            .collect();
        let label = format!("bunny grid {build} {density} {flags}");
        check_all_paths(&label, &ctx, &tris, &rays);
    }
}

/// Both engines find the same closest distance for every ray, bit for bit: it is the
/// minimum over the triangles the ray hits, and both use the same triangle test.
#[test]
fn kdtree_and_bvh_agree_bit_for_bit_on_the_bunny() {
    let mesh = load_mesh("bunny.off");
    let (lo, hi) = bounds(&mesh.vertices);
    let rays = rays_for(lo, hi, 3000, 48, 23);
    let hits: Vec<Vec<RtaHit>> = [RTA_ACCEL_BVH, RTA_ACCEL_KDTREE]
        .into_iter()
        .map(|accel| {
            let ctx = Ctx::new(2);
            let obj = ctx.add_mesh(accel, RTA_MOTION_STATIC, &mesh);
            ctx.instantiate(obj, &IDENTITY);
            ctx.end_frame();
            ctx.trace(&rays)
        })
        .collect();
    let mut hit = 0;
    for (i, (b, k)) in hits[0].iter().zip(&hits[1]).enumerate() {
        assert_eq!(
            b.t.to_bits(),
            k.t.to_bits(),
            "ray {i}: bvh {} kd {}",
            b.t,
            k.t
        );
        assert!(b.prim_id == k.prim_id || b.t == k.t);
        hit += b.t.is_finite() as usize;
    }
    assert!(hit > rays.len() / 10, "only {hit} hits");
}

/// A rotation of `deg` about a unit `axis`, scaled by `s` per axis, then translated: 3x4 rows.
fn placement(axis: [f32; 3], deg: f32, s: [f32; 3], t: [f32; 3]) -> [f32; 12] {
    let a = norm(axis);
    let (sn, cs) = deg.to_radians().sin_cos();
    let (x, y, z) = (a[0], a[1], a[2]);
    let r = [
        [
            cs + x * x * (1.0 - cs),
            x * y * (1.0 - cs) - z * sn,
            x * z * (1.0 - cs) + y * sn,
        ],
        [
            y * x * (1.0 - cs) + z * sn,
            cs + y * y * (1.0 - cs),
            y * z * (1.0 - cs) - x * sn,
        ],
        [
            z * x * (1.0 - cs) - y * sn,
            z * y * (1.0 - cs) + x * sn,
            cs + z * z * (1.0 - cs),
        ],
    ];
    let mut m = [0.0; 12];
    for i in 0..3 {
        for j in 0..3 {
            m[4 * i + j] = r[i][j] * s[j];
        }
        m[4 * i + 3] = t[i];
    }
    m
}

#[test]
fn bunny_instanced_rotated_scaled_and_mirrored() {
    instanced_case("bunny x2 instanced", RTA_ACCEL_BVH);
}

#[test]
fn bunny_instanced_rotated_scaled_and_mirrored_kdtree() {
    instanced_case("bunny x2 instanced kd", RTA_ACCEL_KDTREE);
}

#[test]
fn bunny_instanced_rotated_scaled_and_mirrored_grid() {
    instanced_case("bunny x2 instanced grid", RTA_ACCEL_GRID);
}

/// 12 turned and scaled camels in an overlapping 3x2x2 block: a top level of two levels,
/// walked by packets through its wide nodes, against the brute force over all of them.
#[test]
fn a_block_of_instances_agrees_with_brute_force() {
    let mesh = load_mesh("camel.off");
    let ctx = Ctx::new(2);
    let obj = ctx.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &mesh);
    let (lo, hi) = bounds(&mesh.vertices);
    let size = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f32, f32::max);
    let mut tris: Vec<RefTri> = Vec::new();
    for i in 0..12 {
        let c = [i % 3, i / 3 % 2, i / 6].map(|x| (x as f32 - 1.0) * 0.8 * size);
        let s = 0.7 + 0.1 * (i % 5) as f32;
        let m = placement([0.3, 1.0, 0.2 * i as f32], 17.0 * i as f32, [s, s, -s], c);
        let inst = ctx.instantiate(obj, &m);
        tris.extend(
            world_triangles(&mesh, &m)
                .into_iter()
                .enumerate()
                .map(|(p, t)| (t, p as u32, inst)),
        );
    }
    ctx.end_frame();
    let wv: Vec<[f32; 3]> = tris
        .iter()
        .flat_map(|t| t.0.iter().map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]))
        .collect();
    let (wlo, whi) = bounds(&wv);
    // The far rays' origins, 1e4 block sizes out, reach the small camel triangles through a
    // single-precision transform with more error than `compare` can bound: left out.
    // Camera rays in 8x8 tiles, coherent enough for packets to walk the top level together.
    let cam = camera_rays(wlo, whi, 24, 24);
    let mut rays: Vec<RtaRay> = (0..9)
        .flat_map(|t| (0..64).map(move |i| (8 * (t / 3) + i / 8) * 24 + 8 * (t % 3) + i % 8))
        .map(|i| cam[i])
        .collect();
    rays.extend(rays_for(wlo, whi, 80, 0, 9));
    rays.retain(|r| !beyond_tolerance_cap(&tris, r));
    assert!(rays.len() > 600, "only {} rays left", rays.len());
    check_all_paths("12 camels", &ctx, &tris, &rays);
}

fn instanced_case(label: &str, accel: RtaAccel) {
    let mesh = load_mesh("bunny.off");
    let ctx = Ctx::new(2);
    let obj = ctx.add_mesh(accel, RTA_MOTION_STATIC, &mesh);
    let (lo, hi) = bounds(&mesh.vertices);
    let size = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f32, f32::max);
    let m0 = placement([1.0, 1.0, 0.0], 30.0, [1.5, 1.5, 1.5], [size, 0.0, 0.0]);
    let m1 = placement(
        [0.2, -1.0, 0.4],
        110.0,
        [-0.5, 2.0, 1.0],
        [-size, 0.2 * size, 0.1],
    );
    let i0 = ctx.instantiate(obj, &m0);
    let i1 = ctx.instantiate(obj, &m1);
    ctx.end_frame();
    let mut tris: Vec<RefTri> = Vec::new();
    for (m, inst) in [(m0, i0), (m1, i1)] {
        tris.extend(
            world_triangles(&mesh, &m)
                .into_iter()
                .enumerate()
                .map(|(p, t)| (t, p as u32, inst)),
        );
    }
    let wv: Vec<[f32; 3]> = tris
        .iter()
        .flat_map(|t| t.0.iter().map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]))
        .collect();
    let (wlo, whi) = bounds(&wv);
    check_all_paths(label, &ctx, &tris, &rays_for(wlo, whi, 600, 16, 5));
}

/// The armadillo deformed twice (each applied with a refit at `rta_end_frame`), and a torus
/// twisted as a dynamic object (rebuilt).
fn deform(mesh: &MeshData, phase: f32) -> MeshData {
    let (lo, hi) = bounds(&mesh.vertices);
    let h = hi[1] - lo[1];
    let v = mesh
        .vertices
        .iter()
        .map(|p| {
            let s = ((p[1] - lo[1]) / h * 6.0 + phase).sin();
            [
                p[0] + 0.15 * h * s,
                p[1],
                p[2] + 0.05 * h * (p[0] * 0.1 + phase).cos(),
            ]
        })
        .collect();
    MeshData {
        vertices: v,
        triangles: mesh.triangles.clone(),
    }
}

fn update(ctx: &Ctx, obj: RtaObjectId, m: &MeshData) {
    let s = unsafe {
        rta_update_vertices(
            ctx.0,
            obj,
            m.vertices.as_ptr() as *const f32,
            m.vertices.len() as u32,
        )
    };
    ctx.ok(s, "update_vertices");
    ctx.end_frame();
}

fn deformed_case(label: &str, mesh: &MeshData, motion: RtaMotion, accel: RtaAccel) {
    let ctx = Ctx::new(2);
    let obj = ctx.add_mesh(accel, motion, mesh);
    let m = placement([0.0, 1.0, 0.0], 20.0, [1.0, 1.0, 1.0], [0.0; 3]);
    let inst = ctx.instantiate(obj, &m);
    ctx.end_frame();
    for phase in [0.7f32, 2.9] {
        let moved = deform(mesh, phase);
        update(&ctx, obj, &moved);
        let tris: Vec<RefTri> = world_triangles(&moved, &m)
            .into_iter()
            .enumerate()
            .map(|(p, t)| (t, p as u32, inst))
            .collect();
        let wv: Vec<[f32; 3]> = moved.vertices.iter().map(|p| xform(&m, *p)).collect();
        let (lo, hi) = bounds(&wv);
        check_all_paths(
            &format!("{label} phase {phase}"),
            &ctx,
            &tris,
            &rays_for(lo, hi, 700, 16, phase.to_bits() as u64),
        );
    }
}

/// A few percent of the vertices move each frame (a partial refit), over enough frames that
/// the double buffer's spare, two frames old, is refitted too.
#[test]
fn bunny_locally_deformed_refit() {
    let mesh = load_mesh("bunny.off");
    let ctx = Ctx::new(2);
    let obj = ctx.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_DEFORMABLE, &mesh);
    let inst = ctx.instantiate(obj, &IDENTITY);
    ctx.end_frame();
    let (lo, hi) = bounds(&mesh.vertices);
    let cut = lo[1] + 0.95 * (hi[1] - lo[1]); // the ears' tips
    let mut moved = mesh.clone();
    for frame in 0..5 {
        let dz = 0.02 * (hi[2] - lo[2]) * (frame as f32 + 1.0);
        for (v, p) in moved.vertices.iter_mut().zip(&mesh.vertices) {
            if p[1] > cut {
                v[2] = p[2] + dz;
            }
        }
        update(&ctx, obj, &moved);
        let tris: Vec<RefTri> = world_triangles(&moved, &IDENTITY)
            .into_iter()
            .enumerate()
            .map(|(p, t)| (t, p as u32, inst))
            .collect();
        let (lo, hi) = bounds(&moved.vertices);
        check_all_paths(
            &format!("bunny ears frame {frame}"),
            &ctx,
            &tris,
            &rays_for(lo, hi, 300, 16, frame),
        );
    }
}

#[test]
fn armadillo_deformed_refit() {
    deformed_case(
        "armadillo refit",
        &load_mesh("armadillo.off"),
        RTA_MOTION_DEFORMABLE,
        RTA_ACCEL_BVH,
    );
}

/// A deformable kd-tree object is rebuilt at each frame its vertices changed.
#[test]
fn armadillo_deformed_kdtree_rebuilt() {
    deformed_case(
        "armadillo kd rebuild",
        &load_mesh("armadillo.off"),
        RTA_MOTION_DEFORMABLE,
        RTA_ACCEL_KDTREE,
    );
}

#[test]
fn torus_dynamic_rebuild() {
    deformed_case(
        "torus rebuild",
        &torus(80, 40, 2.0, 0.6),
        RTA_MOTION_DYNAMIC,
        RTA_ACCEL_BVH,
    );
}

#[test]
fn torus_dynamic_rebuild_kdtree() {
    deformed_case(
        "torus kd rebuild",
        &torus(80, 40, 2.0, 0.6),
        RTA_MOTION_DYNAMIC,
        RTA_ACCEL_KDTREE,
    );
}

/// A deformable grid object is rebuilt at each frame its vertices changed.
#[test]
fn armadillo_deformed_grid_rebuilt() {
    deformed_case(
        "armadillo grid rebuild",
        &load_mesh("armadillo.off"),
        RTA_MOTION_DEFORMABLE,
        RTA_ACCEL_GRID,
    );
}

#[test]
fn torus_dynamic_rebuild_grid() {
    deformed_case(
        "torus grid rebuild",
        &torus(80, 40, 2.0, 0.6),
        RTA_MOTION_DYNAMIC,
        RTA_ACCEL_GRID,
    );
}

/// The bunny with every triangle on its own vertices, each flying off along its own random
/// direction (an exploding mesh, the grid's home: incoherent motion), rebuilt every frame,
/// on the grid and, as a check of the scenario itself, on the BVH.
#[test]
fn exploding_bunny_on_the_grid_and_the_bvh() {
    let mesh = load_mesh("bunny.off");
    let split = MeshData {
        vertices: mesh
            .triangles
            .iter()
            .flat_map(|t| t.map(|i| mesh.vertices[i as usize]))
            .collect(),
        triangles: (0..mesh.triangles.len() as u32)
            .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
            .collect(),
    };
    let (lo, hi) = bounds(&split.vertices);
    let size = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f32, f32::max);
    let mut rng = Rng(99);
    let dirs: Vec<[f32; 3]> = (0..split.triangles.len())
        .map(|_| [0, 1, 2].map(|_| rng.range(-1.0, 1.0)))
        .collect();
    for accel in [RTA_ACCEL_GRID, RTA_ACCEL_BVH] {
        let ctx = Ctx::new(2);
        let obj = ctx.add_mesh(accel, RTA_MOTION_DYNAMIC, &split);
        let inst = ctx.instantiate(obj, &IDENTITY);
        ctx.end_frame();
        for frame in 1..=2 {
            let k = 0.3 * size * frame as f32;
            let moved = MeshData {
                vertices: split
                    .vertices
                    .iter()
                    .enumerate()
                    .map(|(i, p)| {
                        let d = dirs[i / 3];
                        [p[0] + k * d[0], p[1] + k * d[1], p[2] + k * d[2]]
                    })
                    .collect(),
                triangles: split.triangles.clone(),
            };
            update(&ctx, obj, &moved);
            let tris: Vec<RefTri> = world_triangles(&moved, &IDENTITY)
                .into_iter()
                .enumerate()
                .map(|(p, t)| (t, p as u32, inst))
                .collect();
            let (lo, hi) = bounds(&moved.vertices);
            let label = format!("exploding bunny {accel} frame {frame}");
            check_all_paths(&label, &ctx, &tris, &rays_for(lo, hi, 600, 16, frame));
        }
    }
}

#[test]
fn rays_in_one_packet_may_have_mixed_directions_and_intervals() {
    // Packets need not be coherent: mix directions, origins inside and outside, tnear > 0.
    let mesh = torus(60, 30, 2.0, 0.6);
    let ctx = Ctx::new(1);
    let obj = ctx.add_mesh(RTA_ACCEL_AUTO, RTA_MOTION_STATIC, &mesh);
    let inst = ctx.instantiate(obj, &IDENTITY);
    ctx.end_frame();
    let tris: Vec<RefTri> = world_triangles(&mesh, &IDENTITY)
        .into_iter()
        .enumerate()
        .map(|(p, t)| (t, p as u32, inst))
        .collect();
    let mut rays = random_rays([-3.0, -1.0, -3.0], [3.0, 1.0, 3.0], 512, 99);
    let mut rng = Rng(3);
    for r in rays.iter_mut() {
        r.tnear = rng.range(0.0, 0.4);
    }
    check_all_paths("torus incoherent", &ctx, &tris, &rays);
}

// ----- every builder and update strategy (issue: BVH engine at full strength) ---------------

fn stats(ctx: &Ctx, obj: RtaObjectId) -> RtaObjectStats {
    let mut s: RtaObjectStats = unsafe { std::mem::zeroed() };
    ctx.ok(
        unsafe { rta_object_stats(ctx.0, obj, &mut s) },
        "object_stats",
    );
    s
}

#[test]
fn every_builder_matches_brute_force_on_the_bunny() {
    let mesh = load_mesh("bunny.off");
    let (lo, hi) = bounds(&mesh.vertices);
    let rays = rays_for(lo, hi, 500, 16, 21);
    for (build, name) in [
        (RTA_BUILD_SWEEP_SAH, "sweep"),
        (RTA_BUILD_BINNED_SAH, "binned"),
        (RTA_BUILD_SPATIAL_MEDIAN, "spatial median"),
        (RTA_BUILD_MORTON, "morton"),
    ] {
        let ctx = Ctx::new(2);
        // Chosen while the object is open: applies at end_object.
        let id = ctx.add_mesh_built(RTA_ACCEL_BVH, RTA_MOTION_STATIC, build, &mesh);
        let s = stats(&ctx, id);
        assert_eq!(
            (s.build, s.accel, s.triangles as usize),
            (build, RTA_ACCEL_BVH, mesh.triangles.len())
        );
        assert!(s.sah_cost > 0.0 && s.sah_cost == s.sah_cost_at_build && s.memory_bytes > 0);
        let inst = ctx.instantiate(id, &IDENTITY);
        ctx.end_frame();
        let tris: Vec<RefTri> = world_triangles(&mesh, &IDENTITY)
            .into_iter()
            .enumerate()
            .map(|(p, t)| (t, p as u32, inst))
            .collect();
        check_all_paths(&format!("bunny {name}"), &ctx, &tris, &rays);
    }
}

#[test]
fn changing_the_builder_of_a_built_object_rebuilds_at_the_next_frame() {
    let mesh = torus(60, 30, 2.0, 0.6);
    let ctx = Ctx::new(2);
    let obj = ctx.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &mesh);
    let inst = ctx.instantiate(obj, &IDENTITY);
    ctx.end_frame();
    let before = stats(&ctx, obj);
    assert_eq!(
        before.build, RTA_BUILD_BINNED_SAH,
        "the default builder is binned SAH"
    );
    ctx.ok(
        unsafe { rta_object_set_build(ctx.0, obj, RTA_BUILD_MORTON) },
        "set_build",
    );
    ctx.end_frame();
    let after = stats(&ctx, obj);
    assert_eq!(after.build, RTA_BUILD_MORTON);
    assert_ne!(
        after.sah_cost_at_build, before.sah_cost_at_build,
        "the tree was rebuilt"
    );
    let tris: Vec<RefTri> = world_triangles(&mesh, &IDENTITY)
        .into_iter()
        .enumerate()
        .map(|(p, t)| (t, p as u32, inst))
        .collect();
    check_all_paths(
        "torus rebuilt with morton",
        &ctx,
        &tris,
        &random_rays([-3.0, -1.0, -3.0], [3.0, 1.0, 3.0], 400, 8),
    );
}

/// A twisting torus traced over several frames with one update strategy.
fn strategy_case(
    label: &str,
    strategy: RtaUpdate,
    threshold: Option<f32>,
    frames: usize,
) -> Vec<RtaObjectStats> {
    let mesh = torus(48, 24, 2.0, 0.6);
    let ctx = Ctx::new(2);
    let obj = ctx.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_DEFORMABLE, &mesh);
    ctx.ok(
        unsafe { rta_object_set_update(ctx.0, obj, strategy) },
        "set_update",
    );
    if let Some(f) = threshold {
        ctx.ok(
            unsafe { rta_object_set_rebuild_threshold(ctx.0, obj, f) },
            "threshold",
        );
    }
    let inst = ctx.instantiate(obj, &IDENTITY);
    ctx.end_frame();
    let mut seen = Vec::new();
    for f in 1..=frames {
        // Twist about y, growing with height and time: boxes of a refitted tree swell.
        let a = f as f32 * 0.25;
        let moved = MeshData {
            vertices: mesh
                .vertices
                .iter()
                .map(|p| {
                    let (s, c) = (a * (p[1] + 0.6)).sin_cos();
                    [
                        c * p[0] - s * p[2],
                        p[1] * (1.0 + 0.1 * f as f32),
                        s * p[0] + c * p[2],
                    ]
                })
                .collect(),
            triangles: mesh.triangles.clone(),
        };
        update(&ctx, obj, &moved);
        seen.push(stats(&ctx, obj));
        if f % 3 == 0 || f == frames {
            let tris: Vec<RefTri> = world_triangles(&moved, &IDENTITY)
                .into_iter()
                .enumerate()
                .map(|(p, t)| (t, p as u32, inst))
                .collect();
            let rays = random_rays([-3.5, -1.5, -3.5], [3.5, 1.5, 3.5], 300, f as u64);
            check_all_paths(&format!("{label} frame {f}"), &ctx, &tris, &rays);
        }
    }
    seen
}

#[test]
fn refit_keeps_the_tree_and_lets_the_cost_grow() {
    let s = strategy_case("refit", RTA_UPDATE_REFIT, None, 6);
    assert!(s
        .iter()
        .all(|x| x.update == RTA_UPDATE_REFIT && x.sah_cost_at_build == s[0].sah_cost_at_build));
    assert!(
        s.last().unwrap().sah_cost > s[0].sah_cost_at_build,
        "the twist degrades a refitted tree"
    );
}

#[test]
fn rebuild_rebuilds_every_frame() {
    let s = strategy_case("rebuild", RTA_UPDATE_REBUILD, None, 4);
    assert!(s.iter().all(|s| s.sah_cost == s.sah_cost_at_build));
}

#[test]
fn refit_or_rebuild_rebuilds_past_the_threshold() {
    let s = strategy_case(
        "refit or rebuild",
        RTA_UPDATE_REFIT_OR_REBUILD,
        Some(1.05),
        9,
    );
    let rebuilds = s
        .windows(2)
        .filter(|w| w[1].sah_cost_at_build != w[0].sah_cost_at_build)
        .count();
    assert!(
        rebuilds >= 1,
        "no rebuild although the cost grew past 1.05x"
    );
    for x in &s {
        assert!(
            x.sah_cost <= 1.05 * x.sah_cost_at_build * 1.0001,
            "cost {} over 1.05 x {}",
            x.sah_cost,
            x.sah_cost_at_build
        );
    }
}

#[test]
fn async_rebuild_swaps_in_a_background_tree() {
    // The background rebuild finishes within a frame or two here; keep updating until a
    // rebuilt tree (new build-time cost) has been swapped in, within a bound.
    let s = strategy_case("async rebuild", RTA_UPDATE_ASYNC_REBUILD, None, 12);
    assert!(s.iter().all(|x| x.update == RTA_UPDATE_ASYNC_REBUILD));
    let swaps = s
        .windows(2)
        .filter(|w| w[1].sah_cost_at_build != w[0].sah_cost_at_build)
        .count();
    assert!(swaps >= 1, "no background tree swapped in over 12 frames");
}
