//! Instance masks, per-call ray masks, per-object hit filters and the error callback, through
//! the C ABI, against the brute-force reference on a real mesh: a filtered object traces as if
//! the triangles its filter rejects were absent, and a masked ray as if the instances it
//! cannot see were absent, on every engine and every way of tracing.

mod common;

use std::ffi::{c_char, c_void, CStr};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use common::*;
use rtanim::ffi::*;
use rtanim::io::MeshData;

/// What the test filter keeps: the triangles whose index is not a multiple of `modulus`
/// (0: every triangle); it counts its calls and the candidates whose arguments disagree.
struct Drop3 {
    modulus: u32,
    calls: AtomicU64,
    inconsistent: AtomicU64,
}

impl Drop3 {
    fn new(modulus: u32) -> Box<Self> {
        Box::new(Drop3 {
            modulus,
            calls: AtomicU64::new(0),
            inconsistent: AtomicU64::new(0),
        })
    }

    fn keeps(&self, prim: u32) -> bool {
        self.modulus == 0 || !prim.is_multiple_of(self.modulus)
    }
}

unsafe extern "C" fn drop3(user: *mut c_void, ray: *const RtaRay, hit: *const RtaHit) -> u32 {
    let d = unsafe { &*(user as *const Drop3) };
    let (r, h) = unsafe { (&*ray, &*hit) };
    d.calls.fetch_add(1, Ordering::Relaxed);
    // The ray's `tfar` is the candidate's distance, inside the ray's interval.
    if r.tfar != h.t || h.t <= r.tnear || h.t.is_nan() || h.instance_id == RTA_INVALID_ID {
        d.inconsistent.fetch_add(1, Ordering::Relaxed);
    }
    d.keeps(h.prim_id) as u32
}

fn set_filter(ctx: &Ctx, obj: RtaObjectId, d: Option<&Drop3>) {
    let (f, user): (RtaFilterFn, *mut c_void) = match d {
        Some(d) => (Some(drop3), d as *const Drop3 as *mut c_void),
        None => (None, std::ptr::null_mut()),
    };
    ctx.ok(
        unsafe { rta_object_set_filter(ctx.0, obj, f, user) },
        "set_filter",
    );
}

fn reference(
    mesh: &MeshData,
    m: &[f32; 12],
    inst: RtaInstanceId,
    keep: impl Fn(u32) -> bool,
) -> Vec<RefTri> {
    world_triangles(mesh, m)
        .into_iter()
        .enumerate()
        .map(|(p, t)| (t, p as u32, inst))
        .filter(|&(_, p, _)| keep(p))
        .collect()
}

/// A bunny object of `accel` whose filter drops every third triangle, traced every way.
fn filtered_bunny(label: &str, accel: RtaAccel, lazy: bool) {
    let mesh = load_mesh("bunny.off");
    let ctx = Ctx::new(2);
    let obj = ctx.add_mesh_with(accel, RTA_MOTION_STATIC, RTA_BUILD_DEFAULT, lazy, &mesh);
    let d = Drop3::new(3);
    set_filter(&ctx, obj, Some(&d));
    let inst = ctx.instantiate(obj, &IDENTITY);
    ctx.end_frame();
    let tris = reference(&mesh, &IDENTITY, inst, |p| d.keeps(p));
    let (lo, hi) = bounds(&mesh.vertices);
    let mut rays = random_rays(lo, hi, 300, 21);
    rays.extend(camera_rays(lo, hi, 16, 16));
    check_all_paths(label, &ctx, &tris, &rays);
    assert!(
        d.calls.load(Ordering::Relaxed) > 0,
        "{label}: the filter was never called"
    );
    assert_eq!(
        d.inconsistent.load(Ordering::Relaxed),
        0,
        "{label}: filter arguments"
    );
}

#[test]
fn filter_drops_triangles_on_the_bvh() {
    filtered_bunny("filtered bvh", RTA_ACCEL_BVH, false);
}

#[test]
fn filter_drops_triangles_on_the_kdtree() {
    filtered_bunny("filtered kd", RTA_ACCEL_KDTREE, false);
}

#[test]
fn filter_drops_triangles_on_the_lazy_kdtree() {
    filtered_bunny("filtered lazy kd", RTA_ACCEL_KDTREE, true);
}

#[test]
fn filter_drops_triangles_on_the_grid() {
    filtered_bunny("filtered grid", RTA_ACCEL_GRID, false);
}

/// Two transformed instances of one filtered object beside an unfiltered one: the filter
/// sees world-space rays and hits, and leaves the other object alone.
#[test]
fn filter_applies_to_every_instance_of_its_object_only() {
    let mesh = load_mesh("bunny.off");
    let ctx = Ctx::new(2);
    let filtered = ctx.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &mesh);
    let plain = ctx.add_mesh(RTA_ACCEL_GRID, RTA_MOTION_STATIC, &mesh);
    let d = Drop3::new(2);
    set_filter(&ctx, filtered, Some(&d));
    let (lo, hi) = bounds(&mesh.vertices);
    let size = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f32, f32::max);
    let m0 = rot_scale_shift(30.0, 1.5, [size, 0.0, 0.0]);
    let m1 = rot_scale_shift(-70.0, 0.8, [-size, 0.1 * size, 0.0]);
    let m2 = rot_scale_shift(10.0, 1.0, [0.0, 0.0, 0.3 * size]);
    let i0 = ctx.instantiate(filtered, &m0);
    let i1 = ctx.instantiate(filtered, &m1);
    let i2 = ctx.instantiate(plain, &m2);
    ctx.end_frame();
    let mut tris = reference(&mesh, &m0, i0, |p| d.keeps(p));
    tris.extend(reference(&mesh, &m1, i1, |p| d.keeps(p)));
    tris.extend(reference(&mesh, &m2, i2, |_| true));
    let (wlo, whi) = world_bounds(&tris);
    let mut rays = random_rays(wlo, whi, 900, 4);
    rays.extend(camera_rays(wlo, whi, 20, 20));
    check_all_paths("filtered instances", &ctx, &tris, &rays);
    assert_eq!(d.inconsistent.load(Ordering::Relaxed), 0);
}

/// A filter that accepts everything changes no result, bit for bit; one that rejects
/// everything hides the object from every ray.
#[test]
fn accepting_filter_changes_nothing_and_rejecting_filter_hides_all() {
    let mesh = load_mesh("bunny.off");
    let (lo, hi) = bounds(&mesh.vertices);
    let rays = camera_rays(lo, hi, 32, 32);
    for accel in [RTA_ACCEL_BVH, RTA_ACCEL_KDTREE, RTA_ACCEL_GRID] {
        let ctx = Ctx::new(2);
        let obj = ctx.add_mesh(accel, RTA_MOTION_STATIC, &mesh);
        ctx.instantiate(obj, &IDENTITY);
        ctx.end_frame();
        let plain = ctx.trace(&rays);
        let all = Drop3::new(0);
        set_filter(&ctx, obj, Some(&all));
        ctx.end_frame();
        let filtered = ctx.trace(&rays);
        for (p, f) in plain.iter().zip(&filtered) {
            assert_eq!(p.t.to_bits(), f.t.to_bits(), "accel {accel}");
            assert_eq!((p.prim_id, p.instance_id), (f.prim_id, f.instance_id));
        }
        assert!(plain.iter().any(|h| h.instance_id != RTA_INVALID_ID));
        let none = Drop3::new(1);
        set_filter(&ctx, obj, Some(&none));
        ctx.end_frame();
        assert!(ctx
            .trace(&rays)
            .iter()
            .all(|h| h.instance_id == RTA_INVALID_ID));
        assert!(ctx.occluded(&rays).iter().all(|&o| o == 0));
        assert!(ctx
            .trace_packets(&rays, 64)
            .iter()
            .all(|h| h.instance_id == RTA_INVALID_ID));
        // Removed: the next frame traces as before.
        set_filter(&ctx, obj, None);
        ctx.end_frame();
        let again = ctx.trace(&rays);
        assert!(plain
            .iter()
            .zip(&again)
            .all(|(a, b)| a.t.to_bits() == b.t.to_bits()));
    }
}

/// Frames are snapshots: one committed with a filter keeps it after the filter is removed.
#[test]
fn a_committed_frame_keeps_its_filter() {
    let mesh = load_mesh("camel.off");
    let mut scene = rtanim::Scene::new(2).unwrap();
    let obj = scene
        .begin_object(rtanim::AccelKind::Bvh, rtanim::Motion::Static)
        .unwrap();
    scene
        .push_triangles(&mesh.vertices, &mesh.triangles)
        .unwrap();
    scene.end_object().unwrap();
    scene.instantiate(obj).unwrap();
    let reject_all: Arc<dyn rtanim::HitFilter> = Arc::new(|_: &rtanim::Ray, _: &rtanim::Hit| false);
    scene.set_filter(obj, Some(reject_all)).unwrap();
    let with = scene.end_frame().unwrap();
    scene.set_filter(obj, None).unwrap();
    let without = scene.end_frame().unwrap();
    let (lo, hi) = bounds(&mesh.vertices);
    let mut hits = 0;
    for r in camera_rays(lo, hi, 24, 24) {
        let ray = rtanim::Ray::from(&r);
        assert!(!with.intersect(&ray).is_hit());
        hits += without.intersect(&ray).is_hit() as usize;
    }
    assert!(hits > 50);
}

/// A filter may trace: each call traces a ray of its own through the same context.
#[test]
fn a_filter_may_trace_nested_rays() {
    struct Nested {
        ctx: *mut RtaContext,
        failures: AtomicU64,
    }
    unsafe extern "C" fn nested(user: *mut c_void, ray: *const RtaRay, _: *const RtaHit) -> u32 {
        let n = unsafe { &*(user as *const Nested) };
        let mut h = miss_hit();
        let s = unsafe { rta_trace(n.ctx, ray, &mut h, 1, 0) };
        if s != RtaStatus::RTA_OK {
            n.failures.fetch_add(1, Ordering::Relaxed);
        }
        1
    }
    let mesh = load_mesh("camel.off");
    let ctx = Ctx::new(2);
    let obj = ctx.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &mesh);
    ctx.instantiate(obj, &IDENTITY);
    ctx.end_frame();
    let (lo, hi) = bounds(&mesh.vertices);
    let rays = camera_rays(lo, hi, 16, 16);
    let plain = ctx.trace(&rays);
    let n = Nested {
        ctx: ctx.0,
        failures: AtomicU64::new(0),
    };
    let user = &n as *const Nested as *mut c_void;
    ctx.ok(
        unsafe { rta_object_set_filter(ctx.0, obj, Some(nested), user) },
        "set_filter",
    );
    ctx.end_frame();
    let filtered = ctx.trace(&rays);
    assert_eq!(n.failures.load(Ordering::Relaxed), 0);
    assert!(plain
        .iter()
        .zip(&filtered)
        .all(|(a, b)| a.t.to_bits() == b.t.to_bits()));
}

/// Masks: three armadillos with masks 1, 2 and 1|4, rays of masks 1, 2, 6 and 8 see exactly
/// the instances sharing a bit, every way of tracing; a mask of 0 hides an instance from all.
#[test]
fn ray_masks_see_only_instances_sharing_a_bit() {
    let mesh = load_mesh("armadillo.off");
    let (lo, hi) = bounds(&mesh.vertices);
    let size = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f32, f32::max);
    for accel in [RTA_ACCEL_BVH, RTA_ACCEL_KDTREE, RTA_ACCEL_GRID] {
        let ctx = Ctx::new(2);
        let obj = ctx.add_mesh(accel, RTA_MOTION_STATIC, &mesh);
        let placed = [
            (rot_scale_shift(0.0, 1.0, [0.0, 0.0, 0.0]), 1u32),
            (
                rot_scale_shift(40.0, 1.2, [0.15 * size, 0.0, 0.1 * size]),
                2,
            ),
            (
                rot_scale_shift(-20.0, 0.9, [-0.15 * size, 0.05 * size, 0.0]),
                1 | 4,
            ),
        ];
        let mut all: Vec<(Vec<RefTri>, u32)> = Vec::new();
        for (m, mask) in &placed {
            let i = ctx.instantiate(obj, m);
            ctx.ok(unsafe { rta_set_instance_mask(ctx.0, i, *mask) }, "mask");
            all.push((reference(&mesh, m, i, |_| true), *mask));
        }
        ctx.end_frame();
        let every: Vec<RefTri> = all.iter().flat_map(|(t, _)| t.clone()).collect();
        let (wlo, whi) = world_bounds(&every);
        let mut rays = random_rays(wlo, whi, 150, 9);
        rays.extend(camera_rays(wlo, whi, 16, 16));
        for ray_mask in [1u32, 2, 6] {
            let seen: Vec<RefTri> = all
                .iter()
                .filter(|(_, m)| m & ray_mask != 0)
                .flat_map(|(t, _)| t.clone())
                .collect();
            let label = format!("accel {accel} ray mask {ray_mask}");
            check_all_paths_masked(&label, &ctx, &seen, &rays, Some(ray_mask));
        }
        // No instance has bit 3: such rays see nothing.
        let none = ctx.trace_masked(&rays, 0, Some(8));
        assert!(none.iter().all(|h| h.instance_id == RTA_INVALID_ID));
        // Without a mask every instance is seen; a mask of 0 hides the instance from all.
        check_all_paths(&format!("accel {accel} unmasked"), &ctx, &every, &rays);
        ctx.ok(unsafe { rta_set_instance_mask(ctx.0, 1, 0) }, "mask 0");
        ctx.end_frame();
        let visible: Vec<RefTri> = all
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != 1)
            .flat_map(|(_, (t, _))| t.clone())
            .collect();
        check_all_paths(
            &format!("accel {accel} instance 1 hidden"),
            &ctx,
            &visible,
            &rays,
        );
    }
}

#[test]
fn instance_mask_and_filter_calls_refuse_bad_ids_and_change_nothing() {
    let ctx = Ctx::new(1);
    let mesh = load_mesh("camel.off");
    let obj = ctx.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &mesh);
    let inst = ctx.instantiate(obj, &IDENTITY);
    ctx.end_frame();
    let s = unsafe { rta_set_instance_mask(ctx.0, inst + 7, 0) };
    assert_eq!(s, RtaStatus::RTA_ERROR_UNKNOWN_ID);
    assert!(
        last_error(ctx.0).contains("instance"),
        "{}",
        last_error(ctx.0)
    );
    let s = unsafe { rta_object_set_filter(ctx.0, obj + 7, Some(drop3), std::ptr::null_mut()) };
    assert_eq!(s, RtaStatus::RTA_ERROR_UNKNOWN_ID);
    assert!(
        last_error(ctx.0).contains("object"),
        "{}",
        last_error(ctx.0)
    );
    for s in unsafe {
        [
            rta_set_instance_mask(std::ptr::null_mut(), inst, 0),
            rta_object_set_filter(std::ptr::null_mut(), obj, None, std::ptr::null_mut()),
            rta_set_error_callback(std::ptr::null_mut(), None, std::ptr::null_mut()),
        ]
    } {
        assert_eq!(s, RtaStatus::RTA_ERROR_INVALID_ARGUMENT);
    }
    // Nothing changed: the instance is still seen by every ray.
    let (lo, hi) = bounds(&mesh.vertices);
    let rays = camera_rays(lo, hi, 8, 8);
    ctx.end_frame();
    assert!(ctx.trace(&rays).iter().any(|h| h.instance_id == inst));
}

/// The error callback gets the status and message of every failed call, tracing calls
/// included, until it is removed.
#[test]
fn error_callback_sees_every_failure() {
    type Seen = Mutex<Vec<(RtaStatus, String)>>;
    unsafe extern "C" fn record(user: *mut c_void, status: RtaStatus, message: *const c_char) {
        let seen = unsafe { &*(user as *const Seen) };
        let m = unsafe { CStr::from_ptr(message) }
            .to_string_lossy()
            .into_owned();
        seen.lock().unwrap().push((status, m));
    }
    let ctx = Ctx::new(1);
    let seen: Seen = Mutex::new(Vec::new());
    let user = &seen as *const Seen as *mut c_void;
    ctx.ok(
        unsafe { rta_set_error_callback(ctx.0, Some(record), user) },
        "set_error_callback",
    );
    let bad_id = unsafe { rta_delete_object(ctx.0, 99) };
    let r = ray([0.0; 3], [0.0, 0.0, 1.0], 0.0, 1.0);
    let bad_flags = unsafe { rta_trace(ctx.0, &r, std::ptr::null_mut(), 1, 0) };
    let ok = unsafe { rta_end_frame(ctx.0) };
    assert_eq!(ok, RtaStatus::RTA_OK);
    {
        let seen = seen.lock().unwrap();
        assert_eq!(seen.len(), 2, "{seen:?}");
        assert_eq!(seen[0].0, bad_id);
        assert_eq!(seen[1].0, bad_flags);
        assert!(seen[0].1.contains("99"), "{}", seen[0].1);
        assert!(seen[1].1.contains("hits"), "{}", seen[1].1);
        // The same message `rta_last_error` keeps.
        assert_eq!(seen[1].1, last_error(ctx.0));
    }
    ctx.ok(
        unsafe { rta_set_error_callback(ctx.0, None, std::ptr::null_mut()) },
        "remove",
    );
    let _ = unsafe { rta_delete_object(ctx.0, 99) };
    assert_eq!(seen.lock().unwrap().len(), 2);
}

/// Rotation about z by `deg`, uniform scale `s`, then translation `t` (3x4, row-major).
fn rot_scale_shift(deg: f32, s: f32, t: [f32; 3]) -> [f32; 12] {
    let (sn, cs) = deg.to_radians().sin_cos();
    [
        s * cs,
        -s * sn,
        0.0,
        t[0],
        s * sn,
        s * cs,
        0.0,
        t[1],
        0.0,
        0.0,
        s,
        t[2],
    ]
}

fn world_bounds(tris: &[RefTri]) -> ([f32; 3], [f32; 3]) {
    let v: Vec<[f32; 3]> = tris
        .iter()
        .flat_map(|t| t.0.iter().map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]))
        .collect();
    bounds(&v)
}
