//! Misuse of the C API, called exactly as C would call it (`rtanim::ffi::rta_*`).
//!
//! The spec: every entry point validates null pointers, bad enum values, out-of-range indices,
//! NaN or infinite coordinates or matrix entries, singular matrices, calls in the wrong state and
//! unknown or removed ids. Each gets a non-OK status and a message from `rta_last_error`, and
//! changes nothing. Degenerate triangles are accepted and never hit; degenerate rays miss
//! without error.
//!
//! One test per kind of bad input. Most go through [`check_no_effect`], which runs the same
//! scripted session on two fresh contexts, injecting the failing call(s) into one of them only,
//! and then requires:
//! - the committed frame traces bitwise identically right before and right after the failure;
//! - the rest of the script (which finishes the open object, instantiates with the current
//!   matrix, pops the matrix stack, commits a frame and updates vertices) gives the same
//!   statuses, the same ids and bitwise the same hits as in the session without the failure;
//! - the object that was open across the failure numbers its triangles 0, 1, 2 exactly as if
//!   the failed call never happened.

use std::cell::Cell;
use std::ffi::{c_char, CStr};
use std::mem::size_of;
use std::ptr::{null, null_mut};

mod common;

use rtanim::ffi::RtaStatus::*;
use rtanim::ffi::*;

// ----- geometry ------------------------------------------------------------------------------

/// Object A (static): the square [-1, 1]^2 in z = 0, two triangles.
const QUAD_XYZ: [f32; 12] = [
    -1.0, -1.0, 0.0, 1.0, -1.0, 0.0, 1.0, 1.0, 0.0, -1.0, 1.0, 0.0,
];
const QUAD_IDX: [u32; 6] = [0, 1, 2, 0, 2, 3];

/// Object B (deformable): two triangles over four vertices.
const B_XYZ: [f32; 12] = [0.0, 0.0, 0.5, 1.0, 0.0, 0.5, 0.0, 1.0, 0.5, 1.0, 1.0, 0.8];
const B_IDX: [u32; 6] = [0, 1, 2, 1, 3, 2];
/// New positions for B, left pending (uncommitted) by the fixture.
const B_XYZ2: [f32; 12] = [0.0, 0.0, 0.7, 1.0, 0.0, 0.3, 0.0, 1.0, 0.5, 1.2, 1.1, 0.9];

/// The object the script builds: first push, two triangles over four vertices, ...
const T1_XYZ: [f32; 12] = [
    -4.5, -0.5, 2.0, -3.5, -0.5, 2.0, -4.0, 0.5, 2.0, -2.0, 0.5, 2.0,
];
const T1_IDX: [u32; 6] = [0, 1, 2, 1, 3, 2];
/// ... second push, one triangle.
const T2_XYZ: [f32; 9] = [1.0, -0.5, 2.0, 2.0, -0.5, 2.0, 1.5, 0.5, 2.0];
const T2_IDX: [u32; 3] = [0, 1, 2];
/// The script instantiates that object translated by this much in y.
const NEW_OBJ_Y: f32 = -6.0;

/// A valid 3x4 matrix: rotation by 90 degrees about z, then a translation.
const GOOD_M: [f32; 12] = [
    0.0, -1.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.25, 0.0, 0.0, 1.0, -0.5,
];

const NAN: f32 = f32::NAN;
const INF: f32 = f32::INFINITY;
const BAD_FLOATS: [f32; 3] = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY];

// ----- small helpers -------------------------------------------------------------------------

fn ray(org: [f32; 3], dir: [f32; 3]) -> RtaRay {
    RtaRay {
        org_x: org[0],
        org_y: org[1],
        org_z: org[2],
        tnear: 0.0,
        dir_x: dir[0],
        dir_y: dir[1],
        dir_z: dir[2],
        tfar: INF,
    }
}

/// Straight down from z = 10 through (x, y).
fn down(x: f32, y: f32) -> RtaRay {
    ray([x, y, 10.0], [0.0, 0.0, -1.0])
}

/// A recognisable value for output buffers, to see whether a call wrote them.
const JUNK_HIT: RtaHit = RtaHit {
    t: -123.0,
    u: -1.0,
    v: -2.0,
    ng_x: -3.0,
    ng_y: -4.0,
    ng_z: -5.0,
    prim_id: 0x5a5a_5a5a,
    object_id: 0x5a5a_5a5a,
    instance_id: 0x5a5a_5a5a,
};
const JUNK_BYTE: u8 = 0xa5;
const JUNK_ID: u32 = 0x1234_5678;

fn hit_bits(h: &RtaHit) -> [u32; 9] {
    [
        h.t.to_bits(),
        h.u.to_bits(),
        h.v.to_bits(),
        h.ng_x.to_bits(),
        h.ng_y.to_bits(),
        h.ng_z.to_bits(),
        h.prim_id,
        h.object_id,
        h.instance_id,
    ]
}

fn is_junk(h: &RtaHit) -> bool {
    hit_bits(h) == hit_bits(&JUNK_HIT)
}

fn is_miss(h: &RtaHit) -> bool {
    h.t == INF
        && h.prim_id == RTA_INVALID_ID
        && h.object_id == RTA_INVALID_ID
        && h.instance_id == RTA_INVALID_ID
}

fn cstr(p: *const c_char, what: &str) -> String {
    assert!(!p.is_null(), "{what}: rta_last_error returned NULL");
    // SAFETY: non-null, and rta_last_error returns a NUL-terminated string.
    unsafe { CStr::from_ptr(p) }
        .to_str()
        .unwrap_or_else(|e| panic!("{what}: rta_last_error is not UTF-8: {e}"))
        .to_owned()
}

fn last_error(ctx: *const RtaContext) -> String {
    // SAFETY: ctx is NULL or live.
    cstr(unsafe { rta_last_error(ctx) }, "rta_last_error")
}

fn assert_readable(msg: &str, what: &str) {
    assert!(!msg.trim().is_empty(), "{what}: empty error message");
    assert!(
        msg.len() < 1000 && msg.chars().all(|c| !c.is_control()),
        "{what}: unreadable error message {msg:?}"
    );
}

/// An object id nobody issues; deleting it is a harmless failure whose message we recognise.
const SENTINEL_OBJECT: RtaObjectId = 0xdead_beef;

/// Makes `ctx`'s last error a known one, so a later check sees whether a call replaced it.
fn arm(ctx: *mut RtaContext) -> String {
    // SAFETY: ctx is live.
    let s = unsafe { rta_delete_object(ctx, SENTINEL_OBJECT) };
    assert_eq!(s, RTA_ERROR_UNKNOWN_ID, "sentinel failure");
    last_error(ctx)
}

/// Makes this thread's context-less last error a known one.
fn arm_null() -> String {
    let ctx = rta_context_new(1_000_000);
    assert!(ctx.is_null(), "rta_context_new(1000000) should fail");
    let msg = last_error(null());
    assert_readable(&msg, "sentinel rta_context_new failure");
    msg
}

/// Runs one failing call on `ctx` and checks its status and that it set a fresh, readable
/// message. Returns the message.
fn expect_fail(
    ctx: *mut RtaContext,
    want: RtaStatus,
    what: &str,
    call: impl FnOnce() -> RtaStatus,
) -> String {
    let sentinel = arm(ctx);
    let got = call();
    let msg = last_error(ctx);
    assert_eq!(got, want, "{what}: status (message {msg:?})");
    assert_readable(&msg, what);
    assert_ne!(
        msg, sentinel,
        "{what}: rta_last_error still shows the previous failure"
    );
    msg
}

/// As [`expect_fail`] with status INVALID_ARGUMENT for a NULL pointer argument: the message
/// must say so.
fn expect_fail_null_ptr(
    ctx: *mut RtaContext,
    want: RtaStatus,
    what: &str,
    call: impl FnOnce() -> RtaStatus,
) {
    assert_eq!(want, RTA_ERROR_INVALID_ARGUMENT);
    let msg = expect_fail(ctx, want, what, call);
    assert!(
        msg.to_lowercase().contains("null"),
        "{what}: message {msg:?} does not mention the NULL pointer"
    );
}

/// As [`expect_fail`] for a call made with a NULL context.
fn expect_fail_null(what: &str, call: impl FnOnce() -> RtaStatus) -> String {
    let sentinel = arm_null();
    let got = call();
    let msg = last_error(null());
    assert_eq!(
        got, RTA_ERROR_INVALID_ARGUMENT,
        "{what}: status (message {msg:?})"
    );
    assert_readable(&msg, what);
    assert_ne!(
        msg, sentinel,
        "{what}: rta_last_error(NULL) still shows the previous failure"
    );
    assert!(
        msg.to_lowercase().contains("null"),
        "{what}: message {msg:?} does not mention the NULL context"
    );
    msg
}

fn ok(ctx: *const RtaContext, s: RtaStatus, what: &str) {
    assert_eq!(s, RTA_OK, "{what}: {:?}", last_error(ctx));
}

fn trace(ctx: *const RtaContext, rays: &[RtaRay]) -> Vec<RtaHit> {
    let mut hits = vec![JUNK_HIT; rays.len()];
    // SAFETY: both arrays hold rays.len() elements.
    let s = unsafe { rta_trace(ctx, rays.as_ptr(), hits.as_mut_ptr(), rays.len(), 0) };
    ok(ctx, s, "rta_trace");
    hits
}

fn occluded(ctx: *const RtaContext, rays: &[RtaRay]) -> Vec<u8> {
    let mut out = vec![JUNK_BYTE; rays.len()];
    // SAFETY: both arrays hold rays.len() elements.
    let s = unsafe { rta_occluded(ctx, rays.as_ptr(), out.as_mut_ptr(), rays.len(), 0) };
    ok(ctx, s, "rta_occluded");
    out
}

fn packet_of(rays: &[RtaRay], flags: u32) -> Box<RtaPacket> {
    let mut p = common::packet(rays);
    p.flags = flags;
    p
}

fn junk_packet_hit() -> Box<RtaPacketHit> {
    let f = [-123.0f32; RTA_PACKET_MAX];
    let u = [0x5a5a_5a5au32; RTA_PACKET_MAX];
    Box::new(RtaPacketHit {
        t: f,
        u: f,
        v: f,
        ng_x: f,
        ng_y: f,
        ng_z: f,
        prim_id: u,
        object_id: u,
        instance_id: u,
    })
}

fn packet_hit(p: &RtaPacketHit, i: usize) -> RtaHit {
    RtaHit {
        t: p.t[i],
        u: p.u[i],
        v: p.v[i],
        ng_x: p.ng_x[i],
        ng_y: p.ng_y[i],
        ng_z: p.ng_z[i],
        prim_id: p.prim_id[i],
        object_id: p.object_id[i],
        instance_id: p.instance_id[i],
    }
}

fn packet_untouched(p: &RtaPacketHit) -> bool {
    p.t.iter().all(|t| *t == -123.0) && p.prim_id.iter().all(|&x| x == 0x5a5a_5a5a)
}

/// Traces `rays` (at most RTA_PACKET_MAX) with both packet calls from `packet`, which may be
/// unaligned.
///
/// # Safety
/// `packet` points to a readable `RtaPacket` (any alignment).
unsafe fn trace_packet_raw(
    ctx: *const RtaContext,
    packet: *const RtaPacket,
    n: usize,
) -> (Vec<RtaHit>, Vec<u8>) {
    let mut out = junk_packet_hit();
    let s = unsafe { rta_trace_packet(ctx, packet, &mut *out) };
    ok(ctx, s, "rta_trace_packet");
    let mut occ = [JUNK_BYTE; RTA_PACKET_MAX];
    let s = unsafe { rta_occluded_packet(ctx, packet, occ.as_mut_ptr()) };
    ok(ctx, s, "rta_occluded_packet");
    for (i, &o) in occ.iter().enumerate().skip(n) {
        assert_eq!(o, JUNK_BYTE, "rta_occluded_packet wrote entry {i} >= count");
    }
    for i in n..RTA_PACKET_MAX {
        assert_eq!(
            out.t[i], -123.0,
            "rta_trace_packet wrote entry {i} >= count"
        );
    }
    (
        (0..n).map(|i| packet_hit(&out, i)).collect(),
        occ[..n].to_vec(),
    )
}

fn trace_packets(ctx: *const RtaContext, rays: &[RtaRay]) -> (Vec<RtaHit>, Vec<u8>) {
    let p = packet_of(rays, 0);
    // SAFETY: a valid boxed packet.
    unsafe { trace_packet_raw(ctx, &*p, rays.len()) }
}

// ----- probes --------------------------------------------------------------------------------

/// Rays covering every place the fixture and the script put geometry.
fn probe_rays() -> Vec<RtaRay> {
    let mut rays = Vec::new();
    for iy in 0..67 {
        for ix in 0..41 {
            rays.push(down(
                -5.0 + 0.25 * ix as f32 + 0.0123,
                -8.0 + 0.25 * iy as f32 + 0.0071,
            ));
        }
    }
    for iy in 0..17 {
        for ix in 0..11 {
            rays.push(ray(
                [-4.0 + 0.8 * ix as f32, -9.0 + iy as f32, 10.0],
                [0.13, 0.07, -1.0],
            ));
        }
    }
    rays
}

/// Full hit of every probe ray, bitwise, plus its occlusion bit.
fn snapshot(ctx: *const RtaContext) -> Vec<[u32; 10]> {
    let rays = probe_rays();
    let hits = trace(ctx, &rays);
    let occ = occluded(ctx, &rays);
    hits.iter()
        .zip(&occ)
        .map(|(h, &o)| {
            let b = hit_bits(h);
            [
                b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7], b[8], o as u32,
            ]
        })
        .collect()
}

fn assert_same(want: &[[u32; 10]], got: &[[u32; 10]], what: &str) {
    assert_eq!(want.len(), got.len(), "{what}: probe count");
    if let Some(i) = (0..want.len()).find(|&i| want[i] != got[i]) {
        let r = probe_rays()[i];
        let n = (0..want.len()).filter(|&i| want[i] != got[i]).count();
        panic!(
            "{what}: {n} probe rays differ; first is #{i} {r:?}:\n  expected {:?}\n  got      {:?}",
            want[i], got[i]
        );
    }
}

// ----- the fixture ---------------------------------------------------------------------------

/// A context with a committed frame of three instances of two objects, a pending vertex update
/// of B, a non-identity current matrix and one matrix saved on the stack.
struct Fixture {
    ctx: *mut RtaContext,
    /// Static square.
    obj_a: RtaObjectId,
    /// Deformable, 4 vertices.
    obj_b: RtaObjectId,
    /// A at x = -3, A rotated about y at the origin, B scaled at x = 2.5.
    inst: [RtaInstanceId; 3],
    /// The object the script has open (or last built).
    open: Cell<RtaObjectId>,
}

impl Drop for Fixture {
    fn drop(&mut self) {
        // SAFETY: created by rta_context_new, freed once.
        unsafe { rta_context_free(self.ctx) };
    }
}

/// Builds an object from one push; returns its id.
fn build_object(ctx: *mut RtaContext, motion: RtaMotion, xyz: &[f32], idx: &[u32]) -> RtaObjectId {
    let mut id = JUNK_ID;
    unsafe {
        ok(
            ctx,
            rta_begin_object(ctx, RTA_ACCEL_BVH, motion, &mut id),
            "begin",
        );
        ok(
            ctx,
            rta_push_triangles(
                ctx,
                xyz.as_ptr(),
                (xyz.len() / 3) as u32,
                idx.as_ptr(),
                (idx.len() / 3) as u32,
            ),
            "push",
        );
        ok(ctx, rta_end_object(ctx), "end_object");
    }
    assert_ne!(id, JUNK_ID);
    id
}

fn instantiate(ctx: *mut RtaContext, obj: RtaObjectId) -> RtaInstanceId {
    let mut id = JUNK_ID;
    ok(
        ctx,
        unsafe { rta_instantiate(ctx, obj, &mut id) },
        "instantiate",
    );
    assert_ne!(id, JUNK_ID);
    id
}

fn fixture() -> Fixture {
    let ctx = rta_context_new(2);
    assert!(!ctx.is_null(), "rta_context_new: {:?}", last_error(null()));
    let obj_a = build_object(ctx, RTA_MOTION_STATIC, &QUAD_XYZ, &QUAD_IDX);
    let obj_b = build_object(ctx, RTA_MOTION_DEFORMABLE, &B_XYZ, &B_IDX);
    let inst = unsafe {
        ok(ctx, rta_load_identity(ctx), "load_identity");
        ok(ctx, rta_translate(ctx, -3.0, 0.0, 0.0), "translate");
        let i0 = instantiate(ctx, obj_a);
        ok(ctx, rta_load_identity(ctx), "load_identity");
        ok(ctx, rta_rotate(ctx, 20.0, 0.0, 1.0, 0.0), "rotate");
        let i1 = instantiate(ctx, obj_a);
        ok(ctx, rta_load_identity(ctx), "load_identity");
        ok(ctx, rta_translate(ctx, 2.5, -1.0, 0.0), "translate");
        ok(ctx, rta_scale(ctx, 1.5, 1.5, 1.5), "scale");
        let i2 = instantiate(ctx, obj_b);
        ok(ctx, rta_end_frame(ctx), "end_frame");
        // Left pending: must survive any failed call and apply at the script's end_frame.
        ok(
            ctx,
            rta_update_vertices(ctx, obj_b, B_XYZ2.as_ptr(), 4),
            "update_vertices",
        );
        // Saved: translate(0, -6, 0). Current: translate(0, 6, 0) * rotate(30 about z).
        ok(ctx, rta_load_identity(ctx), "load_identity");
        ok(ctx, rta_translate(ctx, 0.0, NEW_OBJ_Y, 0.0), "translate");
        ok(ctx, rta_push_matrix(ctx), "push_matrix");
        ok(ctx, rta_translate(ctx, 0.0, 12.0, 0.0), "translate");
        ok(ctx, rta_rotate(ctx, 30.0, 0.0, 0.0, 1.0), "rotate");
        [i0, i1, i2]
    };
    Fixture {
        ctx,
        obj_a,
        obj_b,
        inst,
        open: Cell::new(RTA_INVALID_ID),
    }
}

fn begin_new(fx: &Fixture) {
    let mut id = JUNK_ID;
    let c = fx.ctx;
    unsafe {
        ok(
            c,
            rta_begin_object(c, RTA_ACCEL_BVH, RTA_MOTION_DEFORMABLE, &mut id),
            "script begin_object",
        );
        ok(
            c,
            rta_push_triangles(c, T1_XYZ.as_ptr(), 4, T1_IDX.as_ptr(), 2),
            "script first push",
        );
    }
    fx.open.set(id);
}

/// Rays through the centroids of the script object's three triangles, as instantiated.
fn new_obj_rays() -> [RtaRay; 3] {
    let y = NEW_OBJ_Y;
    [
        down(-4.0, -1.0 / 6.0 + y),
        down(-9.5 / 3.0, 1.0 / 6.0 + y),
        down(1.5, -1.0 / 6.0 + y),
    ]
}

type Step = (&'static str, RtaStatus, u32);

struct Outcome {
    steps: Vec<Step>,
    probes: Vec<[u32; 10]>,
    new_object: RtaObjectId,
    new_instance: RtaInstanceId,
    new_obj_hits: Vec<RtaHit>,
}

/// The scripted session: fixture, `prep`, optionally an open object with one push, then `fail`
/// (when given), then the rest of the script.
fn scenario(prep: &dyn Fn(&Fixture), open: bool, fail: Option<&dyn Fn(&Fixture)>) -> Outcome {
    let fx = fixture();
    prep(&fx);
    let before = snapshot(fx.ctx);
    if open {
        begin_new(&fx);
    }
    if let Some(fail) = fail {
        fail(&fx);
        assert_same(
            &before,
            &snapshot(fx.ctx),
            "committed frame right after the failed call",
        );
    }
    let c = fx.ctx;
    let mut steps = Vec::new();
    let mut new_instance = JUNK_ID;
    unsafe {
        if !open {
            begin_new(&fx);
        }
        ok(
            c,
            rta_push_triangles(c, T2_XYZ.as_ptr(), 3, T2_IDX.as_ptr(), 1),
            "script second push",
        );
        ok(c, rta_end_object(c), "script end_object");
        let mut id = JUNK_ID;
        let s = rta_instantiate(c, fx.obj_a, &mut id);
        steps.push(("instantiate A with the current matrix", s, id));
        steps.push(("pop_matrix", rta_pop_matrix(c), 0));
        steps.push(("pop_matrix again", rta_pop_matrix(c), 0));
        let s = rta_instantiate(c, fx.open.get(), &mut new_instance);
        ok(c, s, "script instantiate of its object");
        steps.push(("instantiate the script's object", s, new_instance));
        ok(c, rta_end_frame(c), "script end_frame");
        // The object must have exactly the 4 + 3 vertices pushed.
        let mut all = T1_XYZ.to_vec();
        all.extend_from_slice(&T2_XYZ);
        let s = rta_update_vertices(c, fx.open.get(), all.as_ptr(), 7);
        ok(c, s, "script update_vertices of its object (7 vertices)");
    }
    Outcome {
        steps,
        probes: snapshot(c),
        new_object: fx.open.get(),
        new_instance,
        new_obj_hits: trace(c, &new_obj_rays()),
    }
}

fn no_prep(_: &Fixture) {}

/// Runs the script with and without `fail` and requires that `fail` changed nothing.
fn check_no_effect_after(prep: &dyn Fn(&Fixture), open: bool, fail: &dyn Fn(&Fixture)) {
    let got = scenario(prep, open, Some(fail));
    let want = scenario(prep, open, None);
    assert_eq!(
        got.new_object, want.new_object,
        "id of the object opened around/after the failure"
    );
    assert_eq!(got.steps, want.steps, "statuses and ids after the failure");
    assert_same(
        &want.probes,
        &got.probes,
        "frame committed after the failed call",
    );
    for (k, h) in got.new_obj_hits.iter().enumerate() {
        assert!(
            h.prim_id == k as u32
                && h.object_id == got.new_object
                && h.instance_id == got.new_instance,
            "triangle {k} of the object built across the failure: got {h:?}"
        );
    }
}

fn check_no_effect(open: bool, fail: impl Fn(&Fixture)) {
    check_no_effect_after(&no_prep, open, &fail);
}

// ----- sanity of the harness -----------------------------------------------------------------

#[test]
fn fixture_is_meaningful() {
    let fx = fixture();
    let hits = trace(fx.ctx, &probe_rays());
    for (i, &inst) in fx.inst.iter().enumerate() {
        let n = hits.iter().filter(|h| h.instance_id == inst).count();
        assert!(n > 20, "instance {i} hit by only {n} probe rays");
    }
    assert!(hits.iter().any(is_miss));
    let out = scenario(&no_prep, true, None);
    assert_eq!(
        out.steps.iter().map(|s| s.1).collect::<Vec<_>>(),
        [RTA_OK, RTA_OK, RTA_ERROR_INVALID_OPERATION, RTA_OK]
    );
    // The script's instance of A (current matrix) and of its own object are visible.
    let a2 = out.steps[0].2;
    let n = (0..out.probes.len())
        .filter(|&i| out.probes[i][8] == a2)
        .count();
    assert!(n > 20, "instance with the current matrix hit {n} times");
    for (k, h) in out.new_obj_hits.iter().enumerate() {
        assert_eq!((h.prim_id, h.object_id), (k as u32, out.new_object));
    }
}

// ----- NULL context --------------------------------------------------------------------------

type NamedCall<'a> = Box<dyn Fn() -> RtaStatus + 'a>;

#[test]
fn null_context_every_entry_point() {
    let fx = fixture();
    let fx_sentinel = arm(fx.ctx);
    let before = snapshot(fx.ctx);
    let rays = [down(-3.0, 0.1), down(0.0, 0.0), down(100.0, 0.0)];
    let mut hits = [JUNK_HIT; 3];
    let mut occ = [JUNK_BYTE; RTA_PACKET_MAX];
    let packet = packet_of(&rays, 0);
    let mut pout = junk_packet_hit();
    let mut out_id = JUNK_ID;
    let (h, o, po, oid) = (
        hits.as_mut_ptr(),
        occ.as_mut_ptr(),
        &mut *pout as *mut RtaPacketHit,
        &mut out_id as *mut u32,
    );
    let n = null_mut::<RtaContext>();
    let calls: Vec<(&str, NamedCall)> = unsafe {
        vec![
            ("rta_end_frame", Box::new(move || rta_end_frame(n))),
            (
                "rta_trace",
                Box::new(move || rta_trace(n, rays.as_ptr(), h, 3, 0)),
            ),
            (
                "rta_occluded",
                Box::new(move || rta_occluded(n, rays.as_ptr(), o, 3, 0)),
            ),
            (
                "rta_trace_packet",
                Box::new(|| rta_trace_packet(n, &*packet, po)),
            ),
            (
                "rta_occluded_packet",
                Box::new(|| rta_occluded_packet(n, &*packet, o)),
            ),
            (
                "rta_begin_object",
                Box::new(move || rta_begin_object(n, RTA_ACCEL_BVH, RTA_MOTION_STATIC, oid)),
            ),
            (
                "rta_push_triangles",
                Box::new(|| rta_push_triangles(n, QUAD_XYZ.as_ptr(), 4, QUAD_IDX.as_ptr(), 2)),
            ),
            ("rta_end_object", Box::new(move || rta_end_object(n))),
            (
                "rta_update_vertices",
                Box::new(|| rta_update_vertices(n, fx.obj_b, B_XYZ.as_ptr(), 4)),
            ),
            (
                "rta_delete_object",
                Box::new(|| rta_delete_object(n, fx.obj_a)),
            ),
            ("rta_load_identity", Box::new(move || rta_load_identity(n))),
            (
                "rta_load_matrix",
                Box::new(|| rta_load_matrix(n, GOOD_M.as_ptr())),
            ),
            (
                "rta_mult_matrix",
                Box::new(|| rta_mult_matrix(n, GOOD_M.as_ptr())),
            ),
            (
                "rta_translate",
                Box::new(move || rta_translate(n, 1.0, 2.0, 3.0)),
            ),
            (
                "rta_rotate",
                Box::new(move || rta_rotate(n, 30.0, 0.0, 0.0, 1.0)),
            ),
            ("rta_scale", Box::new(move || rta_scale(n, 2.0, 2.0, 2.0))),
            ("rta_push_matrix", Box::new(move || rta_push_matrix(n))),
            ("rta_pop_matrix", Box::new(move || rta_pop_matrix(n))),
            (
                "rta_instantiate",
                Box::new(|| rta_instantiate(n, fx.obj_a, oid)),
            ),
            (
                "rta_set_transform",
                Box::new(|| rta_set_transform(n, fx.inst[0], GOOD_M.as_ptr())),
            ),
            (
                "rta_remove_instance",
                Box::new(|| rta_remove_instance(n, fx.inst[0])),
            ),
        ]
    };
    assert_eq!(calls.len(), 21, "every entry point that takes a context");
    for (name, call) in &calls {
        expect_fail_null(&format!("{name}(NULL, ...)"), call);
    }
    drop(calls);
    assert!(hits.iter().all(is_junk), "hits written with a NULL context");
    assert!(
        occ.iter().all(|&b| b == JUNK_BYTE),
        "occlusion written with a NULL context"
    );
    assert!(
        packet_untouched(&pout),
        "packet hits written with a NULL context"
    );
    assert_eq!(out_id, JUNK_ID, "out id written with a NULL context");
    // Failures without a context are not reported through a live context.
    assert_eq!(last_error(fx.ctx), fx_sentinel);
    assert_same(&before, &snapshot(fx.ctx), "unrelated context's frame");
}

#[test]
fn null_context_free_is_noop_and_last_error_never_null() {
    // On a thread that never failed: "" (not NULL), with and without a context.
    std::thread::spawn(|| {
        assert_eq!(last_error(null()), "");
        let fx = fixture();
        assert_eq!(last_error(fx.ctx), "");
    })
    .join()
    .unwrap();
    unsafe { rta_context_free(null_mut()) };
    unsafe { rta_context_free(null_mut()) };
    // After a context-less failure the message stays readable and non-NULL on every call.
    let msg = expect_fail_null("rta_end_frame(NULL)", || unsafe {
        rta_end_frame(null_mut())
    });
    unsafe { rta_context_free(null_mut()) };
    assert_eq!(
        last_error(null()),
        msg,
        "rta_context_free(NULL) touched the error"
    );
    assert_eq!(last_error(null()), msg);
}

// ----- NULL pointer arguments ----------------------------------------------------------------

#[test]
fn null_out_object() {
    check_no_effect(false, |fx| {
        for (accel, motion) in [
            (RTA_ACCEL_AUTO, RTA_MOTION_STATIC),
            (RTA_ACCEL_BVH, RTA_MOTION_DEFORMABLE),
            (RTA_ACCEL_BVH, RTA_MOTION_DYNAMIC),
        ] {
            expect_fail_null_ptr(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                "rta_begin_object(out_object NULL)",
                || unsafe { rta_begin_object(fx.ctx, accel, motion, null_mut()) },
            );
        }
    });
}

#[test]
fn null_xyz_with_vertices() {
    check_no_effect(true, |fx| unsafe {
        expect_fail_null_ptr(
            fx.ctx,
            RTA_ERROR_INVALID_ARGUMENT,
            "rta_push_triangles(xyz NULL, 3, indices, 1)",
            || rta_push_triangles(fx.ctx, null(), 3, T2_IDX.as_ptr(), 1),
        );
        expect_fail_null_ptr(
            fx.ctx,
            RTA_ERROR_INVALID_ARGUMENT,
            "rta_push_triangles(xyz NULL, 3, NULL, 0)",
            || rta_push_triangles(fx.ctx, null(), 3, null(), 0),
        );
        expect_fail_null_ptr(
            fx.ctx,
            RTA_ERROR_INVALID_ARGUMENT,
            "rta_update_vertices(B, xyz NULL, 4)",
            || rta_update_vertices(fx.ctx, fx.obj_b, null(), 4),
        );
    });
}

#[test]
fn null_indices_with_triangles() {
    check_no_effect(true, |fx| {
        expect_fail_null_ptr(
            fx.ctx,
            RTA_ERROR_INVALID_ARGUMENT,
            "rta_push_triangles(xyz, 3, indices NULL, 1)",
            || unsafe { rta_push_triangles(fx.ctx, T2_XYZ.as_ptr(), 3, null(), 1) },
        );
    });
}

#[test]
fn null_matrix_load_matrix() {
    check_no_effect(false, |fx| {
        expect_fail_null_ptr(
            fx.ctx,
            RTA_ERROR_INVALID_ARGUMENT,
            "rta_load_matrix(NULL)",
            || unsafe { rta_load_matrix(fx.ctx, null()) },
        );
    });
}

#[test]
fn null_matrix_mult_matrix() {
    check_no_effect(false, |fx| {
        expect_fail_null_ptr(
            fx.ctx,
            RTA_ERROR_INVALID_ARGUMENT,
            "rta_mult_matrix(NULL)",
            || unsafe { rta_mult_matrix(fx.ctx, null()) },
        );
    });
}

#[test]
fn null_matrix_set_transform() {
    check_no_effect(false, |fx| {
        for &i in &fx.inst {
            expect_fail_null_ptr(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                "rta_set_transform(inst, NULL)",
                || unsafe { rta_set_transform(fx.ctx, i, null()) },
            );
        }
    });
}

#[test]
fn null_out_instance() {
    check_no_effect(false, |fx| {
        for obj in [fx.obj_a, fx.obj_b] {
            expect_fail_null_ptr(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                "rta_instantiate(obj, NULL)",
                || unsafe { rta_instantiate(fx.ctx, obj, null_mut()) },
            );
        }
    });
}

#[test]
fn null_rays_or_hits_in_trace() {
    check_no_effect(false, |fx| {
        let rays = [down(-3.0, 0.1), down(0.0, 0.0), down(100.0, 0.0)];
        let mut hits = [JUNK_HIT; 3];
        for flags in [0, RTA_TRACE_COHERENT] {
            expect_fail_null_ptr(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                "rta_trace(rays NULL, count 3)",
                || unsafe { rta_trace(fx.ctx, null(), hits.as_mut_ptr(), 3, flags) },
            );
            assert!(
                hits.iter().all(is_junk),
                "hits written although rays is NULL"
            );
            expect_fail_null_ptr(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                "rta_trace(hits NULL, count 3)",
                || unsafe { rta_trace(fx.ctx, rays.as_ptr(), null_mut(), 3, flags) },
            );
        }
    });
}

#[test]
fn null_rays_or_output_in_occluded() {
    check_no_effect(false, |fx| {
        let rays = [down(-3.0, 0.1), down(0.0, 0.0), down(100.0, 0.0)];
        let mut occ = [JUNK_BYTE; 3];
        for flags in [0, RTA_TRACE_COHERENT] {
            expect_fail_null_ptr(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                "rta_occluded(rays NULL, count 3)",
                || unsafe { rta_occluded(fx.ctx, null(), occ.as_mut_ptr(), 3, flags) },
            );
            assert!(occ.iter().all(|&b| b == JUNK_BYTE));
            expect_fail_null_ptr(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                "rta_occluded(occluded NULL, count 3)",
                || unsafe { rta_occluded(fx.ctx, rays.as_ptr(), null_mut(), 3, flags) },
            );
        }
    });
}

#[test]
fn null_packet_or_output_in_packet_calls() {
    check_no_effect(false, |fx| {
        let p = packet_of(&[down(-3.0, 0.1), down(0.0, 0.0)], 0);
        let mut out = junk_packet_hit();
        let mut occ = [JUNK_BYTE; RTA_PACKET_MAX];
        unsafe {
            expect_fail_null_ptr(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                "rta_trace_packet(packet NULL)",
                || rta_trace_packet(fx.ctx, null(), &mut *out),
            );
            assert!(packet_untouched(&out));
            expect_fail_null_ptr(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                "rta_trace_packet(out NULL)",
                || rta_trace_packet(fx.ctx, &*p, null_mut()),
            );
            expect_fail_null_ptr(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                "rta_occluded_packet(packet NULL)",
                || rta_occluded_packet(fx.ctx, null(), occ.as_mut_ptr()),
            );
            assert!(occ.iter().all(|&b| b == JUNK_BYTE));
            expect_fail_null_ptr(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                "rta_occluded_packet(occluded NULL)",
                || rta_occluded_packet(fx.ctx, &*p, null_mut()),
            );
        }
    });
}

#[test]
fn null_arrays_with_count_zero_are_accepted() {
    check_no_effect(true, |fx| unsafe {
        let c = fx.ctx;
        for flags in [0, RTA_TRACE_COHERENT] {
            ok(
                c,
                rta_trace(c, null(), null_mut(), 0, flags),
                "rta_trace(NULL, NULL, 0)",
            );
            ok(
                c,
                rta_occluded(c, null(), null_mut(), 0, flags),
                "rta_occluded(NULL, NULL, 0)",
            );
        }
        // Inside the open object: a push of nothing.
        ok(
            c,
            rta_push_triangles(c, null(), 0, null(), 0),
            "rta_push_triangles(NULL, 0, NULL, 0)",
        );
    });
    // An object with no vertices takes an update of no vertices.
    let fx = fixture();
    let c = fx.ctx;
    let empty = build_object(c, RTA_MOTION_DEFORMABLE, &[], &[]);
    instantiate(c, empty);
    let before = snapshot(c);
    ok(
        c,
        unsafe { rta_update_vertices(c, empty, null(), 0) },
        "rta_update_vertices(empty, NULL, 0)",
    );
    ok(c, unsafe { rta_end_frame(c) }, "end_frame");
    // The fixture's pending update of B applied; otherwise nothing changed.
    let want = fixture();
    ok(want.ctx, unsafe { rta_end_frame(want.ctx) }, "end_frame");
    assert_ne!(before, snapshot(c));
    assert_same(
        &snapshot(want.ctx),
        &snapshot(c),
        "frame after empty update",
    );
}

// ----- bad enum values -----------------------------------------------------------------------

const BAD_ENUMS: [u32; 7] = [3 + 1, 7, 8, 255, 0x100, 0x8000_0000, 0xffff_ffff];

#[test]
fn bad_accel_enum_value() {
    check_no_effect(false, |fx| {
        for accel in BAD_ENUMS {
            for motion in [RTA_MOTION_STATIC, RTA_MOTION_DYNAMIC] {
                let mut out = JUNK_ID;
                expect_fail(
                    fx.ctx,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_begin_object(accel {accel:#x})"),
                    || unsafe { rta_begin_object(fx.ctx, accel, motion, &mut out) },
                );
                assert_eq!(out, JUNK_ID, "out_object written by a failed begin");
            }
        }
    });
}

#[test]
fn bad_motion_enum_value() {
    check_no_effect(false, |fx| {
        for motion in [3, 4, 7, 255, 0x8000_0000, 0xffff_ffff] {
            for accel in [RTA_ACCEL_AUTO, RTA_ACCEL_BVH] {
                let mut out = JUNK_ID;
                expect_fail(
                    fx.ctx,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_begin_object(motion {motion:#x})"),
                    || unsafe { rta_begin_object(fx.ctx, accel, motion, &mut out) },
                );
                assert_eq!(out, JUNK_ID, "out_object written by a failed begin");
            }
        }
    });
}

#[test]
fn unimplemented_accel_kdtree_and_grid() {
    check_no_effect(false, |fx| {
        for accel in [RTA_ACCEL_KDTREE, RTA_ACCEL_GRID] {
            for motion in [RTA_MOTION_STATIC, RTA_MOTION_DEFORMABLE, RTA_MOTION_DYNAMIC] {
                let mut out = JUNK_ID;
                expect_fail(
                    fx.ctx,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_begin_object(accel {accel})"),
                    || unsafe { rta_begin_object(fx.ctx, accel, motion, &mut out) },
                );
                assert_eq!(out, JUNK_ID, "out_object written by a failed begin");
            }
        }
    });
}

// ----- out-of-range indices ------------------------------------------------------------------

/// Three vertices; the first triangle of each push is valid, the second is not.
fn push_bad_index(fx: &Fixture, bad: u32, slot: usize) {
    let mut idx = [0u32, 1, 2, 2, 1, 0];
    idx[3 + slot] = bad;
    expect_fail(
        fx.ctx,
        RTA_ERROR_INVALID_ARGUMENT,
        &format!("rta_push_triangles with index {bad} at corner {slot}"),
        || unsafe { rta_push_triangles(fx.ctx, T2_XYZ.as_ptr(), 3, idx.as_ptr(), 2) },
    );
}

#[test]
fn index_equal_to_vertex_count() {
    check_no_effect(true, |fx| {
        for slot in 0..3 {
            push_bad_index(fx, 3, slot);
        }
        // Also with no vertices at all.
        expect_fail(
            fx.ctx,
            RTA_ERROR_INVALID_ARGUMENT,
            "rta_push_triangles(NULL, 0, [0,0,0], 1)",
            || unsafe { rta_push_triangles(fx.ctx, null(), 0, [0u32; 3].as_ptr(), 1) },
        );
    });
}

#[test]
fn index_u32_max() {
    check_no_effect(true, |fx| {
        for slot in 0..3 {
            push_bad_index(fx, u32::MAX, slot);
            push_bad_index(fx, 0x8000_0000, slot);
        }
    });
}

// ----- NaN / infinite vertex coordinates -----------------------------------------------------

#[test]
fn non_finite_vertex_in_push_triangles() {
    check_no_effect(true, |fx| {
        for bad in BAD_FLOATS {
            for k in 0..9 {
                let mut xyz = T2_XYZ;
                xyz[k] = bad;
                expect_fail(
                    fx.ctx,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_push_triangles with xyz[{k}] = {bad}"),
                    || unsafe { rta_push_triangles(fx.ctx, xyz.as_ptr(), 3, T2_IDX.as_ptr(), 1) },
                );
            }
            // A bad vertex that no triangle uses is still a bad coordinate.
            let mut xyz = [0.0f32; 12];
            xyz[..9].copy_from_slice(&T2_XYZ);
            xyz[10] = bad;
            expect_fail(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                &format!("rta_push_triangles with unused vertex y = {bad}"),
                || unsafe { rta_push_triangles(fx.ctx, xyz.as_ptr(), 4, T2_IDX.as_ptr(), 1) },
            );
        }
    });
}

#[test]
fn non_finite_vertex_in_update_vertices() {
    check_no_effect(false, |fx| {
        for bad in BAD_FLOATS {
            for k in 0..12 {
                let mut xyz = B_XYZ;
                xyz[k] = bad;
                expect_fail(
                    fx.ctx,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_update_vertices(B) with xyz[{k}] = {bad}"),
                    || unsafe { rta_update_vertices(fx.ctx, fx.obj_b, xyz.as_ptr(), 4) },
                );
            }
        }
    });
}

// ----- NaN / infinite matrix entries ---------------------------------------------------------

fn for_each_non_finite_matrix(mut f: impl FnMut(&[f32; 12], String)) {
    for bad in BAD_FLOATS {
        for k in 0..12 {
            let mut m = GOOD_M;
            m[k] = bad;
            f(&m, format!("m[{k}] = {bad}"));
        }
    }
}

#[test]
fn non_finite_load_matrix() {
    check_no_effect(false, |fx| {
        for_each_non_finite_matrix(|m, what| {
            expect_fail(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                &format!("rta_load_matrix {what}"),
                || unsafe { rta_load_matrix(fx.ctx, m.as_ptr()) },
            );
        });
    });
}

#[test]
fn non_finite_mult_matrix() {
    check_no_effect(false, |fx| {
        for_each_non_finite_matrix(|m, what| {
            expect_fail(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                &format!("rta_mult_matrix {what}"),
                || unsafe { rta_mult_matrix(fx.ctx, m.as_ptr()) },
            );
        });
    });
}

#[test]
fn non_finite_set_transform() {
    check_no_effect(false, |fx| {
        for_each_non_finite_matrix(|m, what| {
            for &i in &fx.inst {
                expect_fail(
                    fx.ctx,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_set_transform(instance {i}) {what}"),
                    || unsafe { rta_set_transform(fx.ctx, i, m.as_ptr()) },
                );
            }
        });
    });
}

#[test]
fn non_finite_translate() {
    check_no_effect(false, |fx| {
        for bad in BAD_FLOATS {
            for k in 0..3 {
                let mut v = [1.0f32, 2.0, 3.0];
                v[k] = bad;
                expect_fail(
                    fx.ctx,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_translate{v:?}"),
                    || unsafe { rta_translate(fx.ctx, v[0], v[1], v[2]) },
                );
            }
        }
        // Finite but so large that the current matrix's translation overflows.
        expect_fail(
            fx.ctx,
            RTA_ERROR_INVALID_ARGUMENT,
            "rta_translate(f32::MAX, f32::MAX, 0) after a rotation",
            || unsafe { rta_translate(fx.ctx, f32::MAX, f32::MAX, 0.0) },
        );
    });
}

#[test]
fn non_finite_rotate_angle() {
    check_no_effect(false, |fx| {
        for bad in BAD_FLOATS {
            for axis in [[0.0, 0.0, 1.0], [1.0, 2.0, 3.0]] {
                expect_fail(
                    fx.ctx,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_rotate({bad}, {axis:?})"),
                    || unsafe { rta_rotate(fx.ctx, bad, axis[0], axis[1], axis[2]) },
                );
            }
        }
    });
}

#[test]
fn non_finite_rotate_axis() {
    check_no_effect(false, |fx| {
        for bad in BAD_FLOATS {
            for k in 0..3 {
                let mut a = [0.0f32, 0.0, 1.0];
                a[k] = bad;
                expect_fail(
                    fx.ctx,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_rotate(30, {a:?})"),
                    || unsafe { rta_rotate(fx.ctx, 30.0, a[0], a[1], a[2]) },
                );
            }
        }
    });
}

#[test]
fn non_finite_scale() {
    check_no_effect(false, |fx| {
        for bad in BAD_FLOATS {
            for k in 0..3 {
                let mut s = [2.0f32, 0.5, 1.0];
                s[k] = bad;
                expect_fail(
                    fx.ctx,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_scale{s:?}"),
                    || unsafe { rta_scale(fx.ctx, s[0], s[1], s[2]) },
                );
            }
        }
    });
}

// ----- singular matrices ---------------------------------------------------------------------

/// `m` given to load_matrix, mult_matrix and set_transform of every instance: all must fail.
fn expect_singular_everywhere(fx: &Fixture, m: &[f32; 12], what: &str) {
    let c = fx.ctx;
    expect_fail(
        c,
        RTA_ERROR_INVALID_ARGUMENT,
        &format!("rta_load_matrix({what})"),
        || unsafe { rta_load_matrix(c, m.as_ptr()) },
    );
    expect_fail(
        c,
        RTA_ERROR_INVALID_ARGUMENT,
        &format!("rta_mult_matrix({what})"),
        || unsafe { rta_mult_matrix(c, m.as_ptr()) },
    );
    for &i in &fx.inst {
        expect_fail(
            c,
            RTA_ERROR_INVALID_ARGUMENT,
            &format!("rta_set_transform({i}, {what})"),
            || unsafe { rta_set_transform(c, i, m.as_ptr()) },
        );
    }
}

#[test]
fn singular_matrix_zero_row() {
    check_no_effect(false, |fx| {
        for row in 0..3 {
            let mut m = GOOD_M;
            m[4 * row..4 * row + 3].fill(0.0);
            expect_singular_everywhere(fx, &m, &format!("row {row} zero"));
        }
        let mut m = [0.0f32; 12];
        expect_singular_everywhere(fx, &m, "all zero");
        m[3] = 1.0;
        m[7] = 2.0;
        m[11] = 3.0;
        expect_singular_everywhere(fx, &m, "translation only");
    });
}

#[test]
fn singular_matrix_equal_rows() {
    check_no_effect(false, |fx| {
        for (a, b) in [(0, 1), (0, 2), (1, 2), (1, 0)] {
            let mut m = GOOD_M;
            let src: [f32; 3] = m[4 * a..4 * a + 3].try_into().unwrap();
            m[4 * b..4 * b + 3].copy_from_slice(&src);
            expect_singular_everywhere(fx, &m, &format!("row {b} = row {a}"));
        }
        let m = [1.0, 2.0, 3.0, 0.0, 1.0, 2.0, 3.0, 5.0, 7.0, 8.0, 9.0, 0.0];
        expect_singular_everywhere(fx, &m, "rows 0 and 1 equal, translations differ");
    });
}

#[test]
fn singular_matrix_dependent_rows() {
    check_no_effect(false, |fx| {
        // Row 2 = 2 * row 0 - row 1; and a rank-one outer product.
        let m = [1.0, 2.0, 3.0, 0.0, 4.0, 5.0, 6.0, 0.0, -2.0, -1.0, 0.0, 0.0];
        expect_singular_everywhere(fx, &m, "row 2 = 2 row 0 - row 1");
        let m = [
            1.0, 2.0, 3.0, 0.0, 2.0, 4.0, 6.0, 1.0, -1.0, -2.0, -3.0, 2.0,
        ];
        expect_singular_everywhere(fx, &m, "rank one");
    });
}

#[test]
fn scale_with_a_zero_factor() {
    check_no_effect(false, |fx| {
        for s in [
            [0.0f32, 1.0, 1.0],
            [1.0, 0.0, 1.0],
            [1.0, 1.0, 0.0],
            [0.0, 0.0, 0.0],
            [-0.0, 2.0, 2.0],
            [2.0, 2.0, -0.0],
        ] {
            expect_fail(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                &format!("rta_scale{s:?}"),
                || unsafe { rta_scale(fx.ctx, s[0], s[1], s[2]) },
            );
        }
    });
}

#[test]
fn rotate_about_a_zero_axis() {
    check_no_effect(false, |fx| {
        for deg in [0.0f32, 30.0, 90.0, -720.0] {
            for a in [[0.0f32, 0.0, 0.0], [-0.0, 0.0, -0.0]] {
                expect_fail(
                    fx.ctx,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_rotate({deg}, {a:?})"),
                    || unsafe { rta_rotate(fx.ctx, deg, a[0], a[1], a[2]) },
                );
            }
        }
    });
}

/// The header promises "a rotation of `degrees` about the axis (ax, ay, az)" and the safe API
/// "any length but zero": a long or short but non-zero, finite axis is a valid rotation and
/// must place instances exactly like the unit axis.
#[test]
fn rotate_about_a_long_or_short_nonzero_axis() {
    let place = |axis: [f32; 3]| -> Result<Vec<[u32; 10]>, String> {
        let fx = fixture();
        let c = fx.ctx;
        let s = unsafe { rta_rotate(c, 90.0, axis[0], axis[1], axis[2]) };
        if s != RTA_OK {
            return Err(format!(
                "rta_rotate(90, {axis:?}) -> {s:?} {:?}",
                last_error(c)
            ));
        }
        instantiate(c, fx.obj_a);
        ok(c, unsafe { rta_end_frame(c) }, "end_frame");
        Ok(snapshot(c))
    };
    let want = place([0.0, 0.0, 1.0]).unwrap();
    let mut failures = Vec::new();
    for axis in [
        [0.0, 0.0, 1e10],
        [0.0, 0.0, 1e-10],
        [0.0, 0.0, 1e20],
        [0.0, 0.0, f32::MAX],
        [0.0, 0.0, 1e-25],
        [0.0, 0.0, f32::MIN_POSITIVE],
        [0.0, 0.0, 1e-45],
        [0.0, -1e-30, 1e30],
    ] {
        match place(axis) {
            Ok(got) => assert_same(&want, &got, &format!("rotation about {axis:?}")),
            Err(e) => failures.push(e),
        }
    }
    assert!(
        failures.is_empty(),
        "valid non-zero axes rejected:\n  {}",
        failures.join("\n  ")
    );
}

#[test]
#[should_panic(expected = "script update_vertices of its object")]
fn harness_detects_an_extra_triangle() {
    check_no_effect(true, |fx| unsafe {
        ok(
            fx.ctx,
            rta_push_triangles(fx.ctx, T2_XYZ.as_ptr(), 3, T2_IDX.as_ptr(), 1),
            "push",
        );
    });
}

#[test]
#[should_panic(expected = "frame committed after the failed call")]
fn harness_detects_a_changed_current_matrix() {
    check_no_effect(false, |fx| unsafe {
        ok(fx.ctx, rta_translate(fx.ctx, 0.0, 0.001, 0.0), "translate");
    });
}

#[test]
#[should_panic(expected = "statuses and ids after the failure")]
fn harness_detects_a_changed_stack_depth() {
    check_no_effect(false, |fx| unsafe {
        ok(fx.ctx, rta_push_matrix(fx.ctx), "push_matrix");
    });
}

#[test]
#[should_panic(expected = "frame committed after the failed call")]
fn harness_detects_a_lost_pending_update() {
    check_no_effect(false, |fx| unsafe {
        ok(
            fx.ctx,
            rta_update_vertices(fx.ctx, fx.obj_b, B_XYZ.as_ptr(), 4),
            "update",
        );
    });
}

#[test]
#[should_panic(expected = "id of the object opened around/after the failure")]
fn harness_detects_a_consumed_object_id() {
    check_no_effect(false, |fx| {
        build_object(fx.ctx, RTA_MOTION_STATIC, &T2_XYZ, &T2_IDX);
    });
}

#[test]
#[should_panic(expected = "committed frame right after the failed call")]
fn harness_detects_a_changed_committed_frame() {
    check_no_effect(false, |fx| unsafe {
        ok(fx.ctx, rta_remove_instance(fx.ctx, fx.inst[1]), "remove");
        ok(fx.ctx, rta_end_frame(fx.ctx), "end_frame");
    });
}

// ----- wrong state ---------------------------------------------------------------------------

#[test]
fn push_triangles_outside_an_object() {
    check_no_effect(false, |fx| {
        expect_fail(
            fx.ctx,
            RTA_ERROR_INVALID_OPERATION,
            "rta_push_triangles outside begin/end",
            || unsafe { rta_push_triangles(fx.ctx, T2_XYZ.as_ptr(), 3, T2_IDX.as_ptr(), 1) },
        );
        expect_fail(
            fx.ctx,
            RTA_ERROR_INVALID_OPERATION,
            "rta_push_triangles(NULL, 0, NULL, 0) outside begin/end",
            || unsafe { rta_push_triangles(fx.ctx, null(), 0, null(), 0) },
        );
    });
}

#[test]
fn end_object_without_begin() {
    check_no_effect(false, |fx| {
        expect_fail(
            fx.ctx,
            RTA_ERROR_INVALID_OPERATION,
            "rta_end_object without begin",
            || unsafe { rta_end_object(fx.ctx) },
        );
    });
}

#[test]
fn nested_begin_object() {
    check_no_effect(true, |fx| {
        for (accel, motion) in [
            (RTA_ACCEL_BVH, RTA_MOTION_DEFORMABLE),
            (RTA_ACCEL_AUTO, RTA_MOTION_STATIC),
        ] {
            let mut out = JUNK_ID;
            expect_fail(
                fx.ctx,
                RTA_ERROR_INVALID_OPERATION,
                "nested rta_begin_object",
                || unsafe { rta_begin_object(fx.ctx, accel, motion, &mut out) },
            );
            assert_eq!(out, JUNK_ID, "out_object written by a nested begin");
        }
    });
}

#[test]
fn end_frame_inside_an_object() {
    check_no_effect(true, |fx| {
        expect_fail(
            fx.ctx,
            RTA_ERROR_INVALID_OPERATION,
            "rta_end_frame with an object open",
            || unsafe { rta_end_frame(fx.ctx) },
        );
    });
}

#[test]
fn pop_matrix_on_an_empty_stack() {
    let prep = |fx: &Fixture| ok(fx.ctx, unsafe { rta_pop_matrix(fx.ctx) }, "prep pop");
    check_no_effect_after(&prep, false, &|fx| {
        for _ in 0..3 {
            expect_fail(
                fx.ctx,
                RTA_ERROR_INVALID_OPERATION,
                "rta_pop_matrix on an empty stack",
                || unsafe { rta_pop_matrix(fx.ctx) },
            );
        }
    });
    // Also with an object open (the stack is independent of it).
    check_no_effect_after(&prep, true, &|fx| {
        expect_fail(
            fx.ctx,
            RTA_ERROR_INVALID_OPERATION,
            "rta_pop_matrix on an empty stack, object open",
            || unsafe { rta_pop_matrix(fx.ctx) },
        );
    });
}

#[test]
fn update_vertices_of_a_static_object() {
    check_no_effect(false, |fx| {
        expect_fail(
            fx.ctx,
            RTA_ERROR_INVALID_OPERATION,
            "rta_update_vertices(static A)",
            || unsafe { rta_update_vertices(fx.ctx, fx.obj_a, QUAD_XYZ.as_ptr(), 4) },
        );
    });
}

#[test]
fn instantiate_the_open_object() {
    check_no_effect(true, |fx| {
        let mut out = JUNK_ID;
        expect_fail(
            fx.ctx,
            RTA_ERROR_INVALID_OPERATION,
            "rta_instantiate(open object)",
            || unsafe { rta_instantiate(fx.ctx, fx.open.get(), &mut out) },
        );
        assert_eq!(out, JUNK_ID, "out_instance written by a failed instantiate");
    });
}

#[test]
fn delete_the_open_object() {
    check_no_effect(true, |fx| {
        expect_fail(
            fx.ctx,
            RTA_ERROR_INVALID_OPERATION,
            "rta_delete_object(open object)",
            || unsafe { rta_delete_object(fx.ctx, fx.open.get()) },
        );
    });
}

#[test]
fn update_vertices_of_the_open_object() {
    check_no_effect(true, |fx| {
        // The 4 vertices it has so far, and the 7 it will have.
        for n in [4u32, 7] {
            let mut xyz = T1_XYZ.to_vec();
            xyz.extend_from_slice(&T2_XYZ);
            expect_fail(
                fx.ctx,
                RTA_ERROR_INVALID_OPERATION,
                &format!("rta_update_vertices(open object, {n} vertices)"),
                || unsafe { rta_update_vertices(fx.ctx, fx.open.get(), xyz.as_ptr(), n) },
            );
        }
    });
}

// ----- unknown and removed ids ---------------------------------------------------------------

/// As [`expect_fail`] with status UNKNOWN_ID: the message must name the id.
fn expect_unknown(ctx: *mut RtaContext, id: u32, what: &str, call: impl FnOnce() -> RtaStatus) {
    let msg = expect_fail(ctx, RTA_ERROR_UNKNOWN_ID, what, call);
    assert!(
        msg.contains(&id.to_string()),
        "{what}: message {msg:?} does not name id {id}"
    );
}

fn expect_unknown_object(fx: &Fixture, id: RtaObjectId, what: &str) {
    let c = fx.ctx;
    expect_unknown(
        c,
        id,
        &format!("rta_update_vertices({what} {id})"),
        || unsafe { rta_update_vertices(c, id, B_XYZ.as_ptr(), 4) },
    );
    expect_unknown(
        c,
        id,
        &format!("rta_update_vertices({what} {id}, NULL, 4)"),
        || unsafe { rta_update_vertices(c, id, null(), 4) },
    );
    expect_unknown(
        c,
        id,
        &format!("rta_delete_object({what} {id})"),
        || unsafe { rta_delete_object(c, id) },
    );
    let mut out = JUNK_ID;
    expect_unknown(c, id, &format!("rta_instantiate({what} {id})"), || unsafe {
        rta_instantiate(c, id, &mut out)
    });
    assert_eq!(out, JUNK_ID, "out_instance written by a failed instantiate");
}

fn expect_unknown_instance(fx: &Fixture, id: RtaInstanceId, what: &str) {
    let c = fx.ctx;
    expect_unknown(
        c,
        id,
        &format!("rta_set_transform({what} {id})"),
        || unsafe { rta_set_transform(c, id, GOOD_M.as_ptr()) },
    );
    expect_unknown(
        c,
        id,
        &format!("rta_remove_instance({what} {id})"),
        || unsafe { rta_remove_instance(c, id) },
    );
}

#[test]
fn unknown_object_id_never_issued() {
    check_no_effect(false, |fx| {
        // 2 is the id the next begin_object will issue.
        for id in [RTA_INVALID_ID, 2, 3, 1000, 0x7fff_ffff, 0xffff_fffe] {
            expect_unknown_object(fx, id, "never-issued object");
        }
    });
}

#[test]
fn unknown_instance_id_never_issued() {
    check_no_effect(false, |fx| {
        // 3 is the id the next instantiate will issue.
        for id in [RTA_INVALID_ID, 3, 4, 1000, 0x7fff_ffff, 0xffff_fffe] {
            expect_unknown_instance(fx, id, "never-issued instance");
        }
    });
}

#[test]
fn deleted_object_id() {
    for commit in [false, true] {
        let prep = move |fx: &Fixture| unsafe {
            ok(fx.ctx, rta_delete_object(fx.ctx, fx.obj_b), "prep delete B");
            if commit {
                ok(fx.ctx, rta_end_frame(fx.ctx), "prep end_frame");
            }
        };
        check_no_effect_after(&prep, false, &|fx| {
            expect_unknown_object(fx, fx.obj_b, "deleted object");
        });
        // With another object open.
        check_no_effect_after(&prep, true, &|fx| {
            expect_unknown_object(fx, fx.obj_b, "deleted object");
        });
    }
}

#[test]
fn removed_instance_id() {
    for commit in [false, true] {
        let prep = move |fx: &Fixture| unsafe {
            ok(
                fx.ctx,
                rta_remove_instance(fx.ctx, fx.inst[0]),
                "prep remove instance",
            );
            if commit {
                ok(fx.ctx, rta_end_frame(fx.ctx), "prep end_frame");
            }
        };
        check_no_effect_after(&prep, false, &|fx| {
            expect_unknown_instance(fx, fx.inst[0], "removed instance");
        });
    }
}

#[test]
fn instance_of_a_deleted_object() {
    for commit in [false, true] {
        let prep = move |fx: &Fixture| unsafe {
            ok(fx.ctx, rta_delete_object(fx.ctx, fx.obj_b), "prep delete B");
            if commit {
                ok(fx.ctx, rta_end_frame(fx.ctx), "prep end_frame");
            }
        };
        check_no_effect_after(&prep, false, &|fx| {
            expect_unknown_instance(fx, fx.inst[2], "instance of deleted object");
        });
    }
}

// ----- wrong vertex count --------------------------------------------------------------------

#[test]
fn update_vertices_with_the_wrong_vertex_count() {
    check_no_effect(false, |fx| {
        let xyz = [0.25f32; 3 * 8];
        for n in [0u32, 1, 3, 5, 8] {
            expect_fail(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                &format!("rta_update_vertices(B has 4, given {n})"),
                || unsafe { rta_update_vertices(fx.ctx, fx.obj_b, xyz.as_ptr(), n) },
            );
        }
        expect_fail(
            fx.ctx,
            RTA_ERROR_INVALID_ARGUMENT,
            "rta_update_vertices(B has 4, NULL, 0)",
            || unsafe { rta_update_vertices(fx.ctx, fx.obj_b, null(), 0) },
        );
    });
}

// ----- packets and flags ---------------------------------------------------------------------

fn expect_bad_packet(fx: &Fixture, p: &RtaPacket, what: &str) {
    let mut out = junk_packet_hit();
    let mut occ = [JUNK_BYTE; RTA_PACKET_MAX];
    expect_fail(
        fx.ctx,
        RTA_ERROR_INVALID_ARGUMENT,
        &format!("rta_trace_packet({what})"),
        || unsafe { rta_trace_packet(fx.ctx, p, &mut *out) },
    );
    assert!(packet_untouched(&out), "{what}: packet hits written");
    expect_fail(
        fx.ctx,
        RTA_ERROR_INVALID_ARGUMENT,
        &format!("rta_occluded_packet({what})"),
        || unsafe { rta_occluded_packet(fx.ctx, p, occ.as_mut_ptr()) },
    );
    assert!(
        occ.iter().all(|&b| b == JUNK_BYTE),
        "{what}: occlusion written"
    );
}

/// A full packet of rays that hit the fixture.
fn full_packet() -> Box<RtaPacket> {
    let rays: Vec<RtaRay> = (0..RTA_PACKET_MAX)
        .map(|i| down(-3.5 + 0.03 * i as f32, 0.1))
        .collect();
    packet_of(&rays, 0)
}

#[test]
fn packet_count_zero() {
    check_no_effect(false, |fx| {
        let mut p = full_packet();
        p.count = 0;
        expect_bad_packet(fx, &p, "count 0");
        p.flags = RTA_PACKET_COMMON_ORIGIN;
        expect_bad_packet(fx, &p, "count 0, common origin");
    });
}

#[test]
fn packet_count_over_max() {
    check_no_effect(false, |fx| {
        let mut p = full_packet();
        for n in [RTA_PACKET_MAX as u32 + 1, 1000, 0x8000_0000, u32::MAX] {
            p.count = n;
            expect_bad_packet(fx, &p, &format!("count {n}"));
        }
    });
}

#[test]
fn packet_unknown_flag_bits() {
    check_no_effect(false, |fx| {
        let mut p = full_packet();
        for flags in [2, 3, 4, 0x100, 0x8000_0000, 0xffff_fffe, u32::MAX] {
            p.flags = flags;
            expect_bad_packet(fx, &p, &format!("flags {flags:#x}"));
        }
    });
}

#[test]
fn trace_and_occluded_unknown_flag_bits() {
    check_no_effect(false, |fx| {
        let rays = [down(-3.0, 0.1), down(0.0, 0.0), down(100.0, 0.0)];
        for flags in [2, 3, 4, 0x100, 0x8000_0000, 0xffff_fffe, u32::MAX] {
            for n in [3usize, 0] {
                let mut hits = [JUNK_HIT; 3];
                expect_fail(
                    fx.ctx,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_trace(flags {flags:#x}, count {n})"),
                    || unsafe { rta_trace(fx.ctx, rays.as_ptr(), hits.as_mut_ptr(), n, flags) },
                );
                assert!(hits.iter().all(is_junk), "hits written with bad flags");
                let mut occ = [JUNK_BYTE; 3];
                expect_fail(
                    fx.ctx,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_occluded(flags {flags:#x}, count {n})"),
                    || unsafe { rta_occluded(fx.ctx, rays.as_ptr(), occ.as_mut_ptr(), n, flags) },
                );
                assert!(occ.iter().all(|&b| b == JUNK_BYTE));
            }
        }
    });
}

#[test]
fn packet_at_an_unaligned_address() {
    let fx = fixture();
    let rays: Vec<RtaRay> = probe_rays()
        .into_iter()
        .filter(|r| r.org_y.abs() < 1.2)
        .take(RTA_PACKET_MAX)
        .collect();
    assert_eq!(rays.len(), RTA_PACKET_MAX);
    let want = trace(fx.ctx, &rays);
    let want_occ = occluded(fx.ctx, &rays);
    assert!(want.iter().filter(|h| !is_miss(h)).count() > 30);
    for flags in [0, RTA_PACKET_COMMON_ORIGIN] {
        // Common origin only where it holds: every ray from the same point.
        let rays: Vec<RtaRay> = if flags == 0 {
            rays.clone()
        } else {
            rays.iter()
                .map(|r| {
                    let mut q = ray([0.0, 0.0, 10.0], [r.org_x, r.org_y, -10.0]);
                    q.tfar = 100.0;
                    q
                })
                .collect()
        };
        for n in [1usize, 7, RTA_PACKET_MAX] {
            let p = packet_of(&rays[..n], flags);
            let (aligned, aligned_occ) = unsafe { trace_packet_raw(fx.ctx, &*p, n) };
            if flags == 0 {
                for i in 0..n {
                    assert_eq!(
                        hit_bits(&aligned[i]),
                        hit_bits(&want[i]),
                        "packet vs rta_trace, ray {i}"
                    );
                }
                assert_eq!(aligned_occ, want_occ[..n], "packet vs rta_occluded");
            }
            let bytes = unsafe {
                std::slice::from_raw_parts(
                    &*p as *const RtaPacket as *const u8,
                    size_of::<RtaPacket>(),
                )
            };
            let mut buf = vec![0u8; size_of::<RtaPacket>() + 16];
            for shift in 1..4 {
                // An address that is `shift` bytes past a 4-byte boundary.
                let base = buf.as_ptr() as usize;
                let off = (4 - base % 4) % 4 + shift;
                buf[off..off + bytes.len()].copy_from_slice(bytes);
                let q = unsafe { buf.as_ptr().add(off) } as *const RtaPacket;
                assert_ne!(q as usize % 4, 0);
                let (got, got_occ) = unsafe { trace_packet_raw(fx.ctx, q, n) };
                for i in 0..n {
                    assert_eq!(
                        hit_bits(&got[i]),
                        hit_bits(&aligned[i]),
                        "unaligned (+{shift}) vs aligned packet, flags {flags}, count {n}, ray {i}"
                    );
                }
                assert_eq!(got_occ, aligned_occ, "unaligned occlusion, +{shift}");
                // And the occlusion output at an odd address.
                let mut obuf = [JUNK_BYTE; RTA_PACKET_MAX + 1];
                let s = unsafe { rta_occluded_packet(fx.ctx, q, obuf.as_mut_ptr().add(1)) };
                ok(fx.ctx, s, "rta_occluded_packet, odd output address");
                assert_eq!(obuf[1..=n], aligned_occ[..]);
            }
        }
    }
}

// ----- degenerate input is accepted ----------------------------------------------------------

#[test]
fn degenerate_triangles_accepted_never_hit() {
    let fx = fixture();
    let c = fx.ctx;
    #[rustfmt::skip]
    let xyz: [f32; 33] = [
        0.0, 0.0, 0.0, // 0: a point
        0.5, 0.5, 0.0, 0.5, 0.5, 0.0, 0.5, 0.5, 0.0, // 1-3: three equal vertices
        -1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, // 4-6: collinear, distinct
        1.0, -1.0, 0.0, // 7: (7, 7, 4) has two equal vertices
        3.0, 5.0, 0.0, 4.0, 5.0, 0.0, 3.0, 6.0, 0.0, // 8-10: a proper triangle, off the lines
    ];
    #[rustfmt::skip]
    let idx: [u32; 15] = [
        0, 0, 0,
        1, 2, 3,
        4, 5, 6,
        7, 7, 4,
        8, 9, 10,
    ];
    let mut obj = JUNK_ID;
    unsafe {
        ok(
            c,
            rta_begin_object(c, RTA_ACCEL_AUTO, RTA_MOTION_STATIC, &mut obj),
            "begin",
        );
        // Numbered in push order across pushes: 0..=3 degenerate, 4 proper.
        ok(
            c,
            rta_push_triangles(c, xyz.as_ptr(), 11, idx.as_ptr(), 3),
            "push degenerate triangles",
        );
        ok(
            c,
            rta_push_triangles(c, xyz.as_ptr(), 11, idx[9..].as_ptr(), 2),
            "push degenerate + proper",
        );
        ok(c, rta_end_object(c), "end_object");
    }
    // An object of nothing but a degenerate triangle.
    let point_obj = build_object(c, RTA_MOTION_DEFORMABLE, &[7.0, 7.0, 7.0], &[0, 0, 0]);
    let line_obj = build_object(
        c,
        RTA_MOTION_STATIC,
        &[-7.0, 0.0, 0.0, 0.0, 0.0, 0.0, 7.0, 0.0, 0.0],
        &[0, 1, 2],
    );
    unsafe {
        ok(c, rta_load_identity(c), "load_identity");
        ok(c, rta_translate(c, 0.0, 20.0, 0.0), "translate");
    }
    let inst = instantiate(c, obj);
    instantiate(c, point_obj);
    instantiate(c, line_obj);
    ok(c, unsafe { rta_end_frame(c) }, "end_frame");
    // A vertex update keeps the point degenerate.
    ok(
        c,
        unsafe { rta_update_vertices(c, point_obj, [7.0f32, 7.5, 7.0].as_ptr(), 1) },
        "update point",
    );
    ok(c, unsafe { rta_end_frame(c) }, "end_frame");

    let y = 20.0;
    let mut rays = Vec::new();
    // Straight down and obliquely through the points and along the segments.
    for (px, py) in [
        (0.0, 0.0),
        (0.5, 0.5),
        (-1.0, -1.0),
        (-0.5, -0.5),
        (0.25, 0.25),
        (1.0, 1.0),
        (1.0, -1.0),
        (0.0, -1.0),
        (-5.0, 0.0),
        (6.9, -20.0),
        (7.0, -12.5),
    ] {
        let (px, py) = (px, py + y);
        rays.push(down(px, py));
        rays.push(ray([px - 1.0, py - 2.0, 10.0], [0.1, 0.2, -1.0]));
        rays.push(ray([px, py, -10.0], [0.0, 0.0, 1.0]));
    }
    // In the plane z = 0, along the collinear triangles' lines.
    rays.push(ray([-5.0, -5.0 + y, 0.0], [1.0, 1.0, 0.0]));
    rays.push(ray([1.0, -1.0 + y, 0.0], [-1.0, 1.0, 0.0]));
    rays.push(ray([-20.0, y, 0.0], [1.0, 0.0, 0.0]));
    // The point object (at (7, 7.5, 7) + y), straight at it.
    rays.push(ray([7.0, 7.5 + y, 20.0], [0.0, 0.0, -1.0]));
    rays.push(ray([0.0, 7.5 + y, 7.0], [1.0, 0.0, 0.0]));
    let hits = trace(c, &rays);
    let occ = occluded(c, &rays);
    let (phits, pocc) = trace_packets(c, &rays);
    for (i, r) in rays.iter().enumerate() {
        assert!(
            is_miss(&hits[i]),
            "ray {r:?} hit a degenerate triangle: {:?}",
            hits[i]
        );
        assert!(is_miss(&phits[i]), "packet ray {r:?} hit: {:?}", phits[i]);
        assert_eq!(
            (occ[i], pocc[i]),
            (0, 0),
            "ray {r:?} occluded by a degenerate triangle"
        );
    }
    // The proper triangle is hit as prim 4.
    let good = [down(3.25, 5.25 + y)];
    let h = trace(c, &good)[0];
    assert_eq!(
        (h.prim_id, h.object_id, h.instance_id),
        (4, obj, inst),
        "{h:?}"
    );
    assert_eq!(occluded(c, &good), [1]);
}

/// Rays that cannot hit anything, each aimed so that its sensible counterpart would hit the
/// fixture's instance at x = -3.
fn degenerate_rays() -> Vec<(&'static str, RtaRay)> {
    let good = down(-3.0, 0.1);
    let with = |f: &dyn Fn(&mut RtaRay)| {
        let mut r = good;
        f(&mut r);
        r
    };
    vec![
        (
            "zero direction",
            with(&|r| (r.dir_x, r.dir_y, r.dir_z) = (0.0, 0.0, 0.0)),
        ),
        (
            "negative zero direction",
            with(&|r| (r.dir_x, r.dir_y, r.dir_z) = (-0.0, 0.0, -0.0)),
        ),
        (
            "NaN direction",
            with(&|r| (r.dir_x, r.dir_y, r.dir_z) = (NAN, NAN, NAN)),
        ),
        ("NaN direction z", with(&|r| r.dir_z = NAN)),
        ("NaN direction x", with(&|r| r.dir_x = NAN)),
        ("infinite direction", with(&|r| r.dir_z = -INF)),
        (
            "NaN origin",
            with(&|r| (r.org_x, r.org_y, r.org_z) = (NAN, NAN, NAN)),
        ),
        ("NaN origin x", with(&|r| r.org_x = NAN)),
        ("NaN origin z", with(&|r| r.org_z = NAN)),
        ("infinite origin z", with(&|r| r.org_z = INF)),
        ("tnear > tfar", with(&|r| (r.tnear, r.tfar) = (20.0, 5.0))),
        (
            "tnear > tfar, both around the hit",
            with(&|r| (r.tnear, r.tfar) = (10.5, 9.5)),
        ),
        (
            "tnear == tfar at the hit",
            with(&|r| (r.tnear, r.tfar) = (10.0, 10.0)),
        ),
        ("tfar = -inf", with(&|r| r.tfar = -INF)),
        ("tnear = +inf", with(&|r| r.tnear = INF)),
        ("NaN tnear", with(&|r| r.tnear = NAN)),
        ("NaN tfar", with(&|r| r.tfar = NAN)),
        (
            "everything NaN",
            with(&|r| {
                *r = RtaRay {
                    org_x: NAN,
                    org_y: NAN,
                    org_z: NAN,
                    tnear: NAN,
                    dir_x: NAN,
                    dir_y: NAN,
                    dir_z: NAN,
                    tfar: NAN,
                }
            }),
        ),
    ]
}

#[test]
fn degenerate_rays_miss_in_trace() {
    let fx = fixture();
    let good = down(-3.0, 0.1);
    assert!(!is_miss(&trace(fx.ctx, &[good])[0]), "the counterpart hits");
    for (what, r) in degenerate_rays() {
        for flags in [0, RTA_TRACE_COHERENT] {
            let mut h = [JUNK_HIT];
            let s = unsafe { rta_trace(fx.ctx, &r, h.as_mut_ptr(), 1, flags) };
            ok(fx.ctx, s, &format!("rta_trace({what})"));
            assert!(is_miss(&h[0]), "{what}: {:?}", h[0]);
        }
    }
    // Mixed with good rays in one call.
    let mut rays: Vec<RtaRay> = degenerate_rays().into_iter().map(|x| x.1).collect();
    rays.push(good);
    let hits = trace(fx.ctx, &rays);
    assert!(hits[..rays.len() - 1].iter().all(is_miss));
    assert!(!is_miss(&hits[rays.len() - 1]));
}

#[test]
fn degenerate_rays_miss_in_occluded() {
    let fx = fixture();
    let good = down(-3.0, 0.1);
    assert_eq!(
        occluded(fx.ctx, &[good]),
        [1],
        "the counterpart is occluded"
    );
    for (what, r) in degenerate_rays() {
        for flags in [0, RTA_TRACE_COHERENT] {
            let mut o = [JUNK_BYTE];
            let s = unsafe { rta_occluded(fx.ctx, &r, o.as_mut_ptr(), 1, flags) };
            ok(fx.ctx, s, &format!("rta_occluded({what})"));
            assert_eq!(o[0], 0, "{what}");
        }
    }
}

#[test]
fn degenerate_rays_miss_in_packets() {
    let fx = fixture();
    let good = down(-3.0, 0.1);
    let degenerate = degenerate_rays();
    // Alone, and interleaved with good rays.
    for (what, r) in &degenerate {
        let (h, o) = trace_packets(fx.ctx, &[*r]);
        assert!(is_miss(&h[0]), "packet of one {what}: {:?}", h[0]);
        assert_eq!(o[0], 0, "occluded packet of one {what}");
    }
    let mut rays = Vec::new();
    for (_, r) in &degenerate {
        rays.push(*r);
        rays.push(good);
    }
    let want = trace(fx.ctx, &[good])[0];
    let (hits, occ) = trace_packets(fx.ctx, &rays);
    for (i, h) in hits.iter().enumerate() {
        if i % 2 == 0 {
            assert!(
                is_miss(h),
                "{} in a mixed packet: {h:?}",
                degenerate[i / 2].0
            );
            assert_eq!(
                occ[i],
                0,
                "{} occluded in a mixed packet",
                degenerate[i / 2].0
            );
        } else {
            assert_eq!(
                hit_bits(h),
                hit_bits(&want),
                "good ray {i} in a mixed packet"
            );
            assert_eq!(occ[i], 1, "good ray {i} in a mixed packet");
        }
    }
    // With RTA_PACKET_COMMON_ORIGIN: every ray really starts at the same point.
    let o = [0.0f32, 0.0, 10.0];
    let aimed = ray(o, [-3.0, 0.1, -10.0]);
    let mut late = aimed;
    (late.tnear, late.tfar) = (5.0, 2.0);
    let mut nan_t = aimed;
    nan_t.tfar = NAN;
    let rays = [
        aimed,
        ray(o, [0.0, 0.0, 0.0]),
        aimed,
        ray(o, [NAN, 0.1, -10.0]),
        late,
        nan_t,
        ray(o, [-3.0, INF, -10.0]),
        aimed,
    ];
    let want = trace(fx.ctx, &[aimed])[0];
    assert!(!is_miss(&want));
    let p = packet_of(&rays, RTA_PACKET_COMMON_ORIGIN);
    let (hits, occ) = unsafe { trace_packet_raw(fx.ctx, &*p, rays.len()) };
    for (i, h) in hits.iter().enumerate() {
        if [0, 2, 7].contains(&i) {
            assert_eq!(hit_bits(h), hit_bits(&want), "common origin, good ray {i}");
            assert_eq!(occ[i], 1, "common origin, good ray {i}");
        } else {
            assert!(is_miss(h), "common origin, degenerate ray {i}: {h:?}");
            assert_eq!(occ[i], 0, "common origin, degenerate ray {i}");
        }
    }
    // A common origin that is NaN: nothing hits.
    let rays: Vec<RtaRay> = (0..5)
        .map(|i| ray([NAN, NAN, NAN], [-3.0, 0.1 * i as f32, -10.0]))
        .collect();
    let p = packet_of(&rays, RTA_PACKET_COMMON_ORIGIN);
    let (hits, occ) = unsafe { trace_packet_raw(fx.ctx, &*p, rays.len()) };
    assert!(hits.iter().all(is_miss), "NaN common origin: {hits:?}");
    assert!(occ.iter().all(|&b| b == 0), "NaN common origin occluded");
}

// ----- errors are per thread -----------------------------------------------------------------

/// A context pointer to hand to another thread (the API is thread-safe).
#[derive(Clone, Copy)]
struct SendCtx(*mut RtaContext);
unsafe impl Send for SendCtx {}

#[test]
fn errors_are_per_thread_with_a_context() {
    let fx = fixture();
    let a_msg = expect_fail(fx.ctx, RTA_ERROR_INVALID_OPERATION, "A: pop", || unsafe {
        rta_pop_matrix(fx.ctx);
        rta_pop_matrix(fx.ctx)
    });
    let c = SendCtx(fx.ctx);
    let b_msg = std::thread::spawn(move || {
        let c = c;
        assert_eq!(last_error(c.0), "", "thread B sees thread A's failure");
        let b = expect_fail(c.0, RTA_ERROR_UNKNOWN_ID, "B: remove", || unsafe {
            rta_remove_instance(c.0, 4242)
        });
        assert_eq!(last_error(c.0), b);
        b
    })
    .join()
    .unwrap();
    assert_ne!(a_msg, b_msg);
    assert_eq!(
        last_error(fx.ctx),
        a_msg,
        "thread A sees thread B's failure"
    );
}

#[test]
fn errors_are_per_thread_without_a_context() {
    let a_msg = expect_fail_null("A: rta_end_frame(NULL)", || unsafe {
        rta_end_frame(null_mut())
    });
    let b_msg = std::thread::spawn(|| {
        assert_eq!(last_error(null()), "", "thread B sees thread A's failure");
        let ctx = rta_context_new(1_000_000);
        assert!(ctx.is_null());
        let b = last_error(null());
        assert_readable(&b, "B: rta_context_new(1000000)");
        b
    })
    .join()
    .unwrap();
    assert_ne!(a_msg, b_msg);
    assert_eq!(
        last_error(null()),
        a_msg,
        "thread A sees thread B's failure"
    );
}
