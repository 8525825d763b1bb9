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
//!
//! Every snapshot of the committed frame traces the probe rays through all four tracing calls
//! (`rta_trace`, `rta_occluded` and both packet calls) and requires them to agree bitwise, so
//! "identical results" holds for each of them.
//!
//! `docs/BAD_INPUT.md` lists every (entry point, kind of bad input) pair with the status it
//! returns and the test here that checks it.
//!
//! Allocation failures are provoked with a global allocator that refuses large requests on
//! demand; those tests run the failing call in a child process (this test binary, running the
//! ignored test `oom_child`), so that an abort is reported as a failure instead of killing the
//! whole run.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::ffi::{c_char, CStr};
use std::mem::size_of;
use std::process::Command;
use std::ptr::{null, null_mut};
use std::sync::atomic::{AtomicUsize, Ordering};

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
const JUNK_COUNT: u64 = 0xa5a5_a5a5_a5a5_a5a5;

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

fn hit_miss() -> RtaHit {
    RtaHit {
        t: INF,
        u: 0.0,
        v: 0.0,
        ng_x: 0.0,
        ng_y: 0.0,
        ng_z: 0.0,
        prim_id: RTA_INVALID_ID,
        object_id: RTA_INVALID_ID,
        instance_id: RTA_INVALID_ID,
    }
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

fn trace_with(ctx: *const RtaContext, rays: &[RtaRay], flags: u32) -> Vec<RtaHit> {
    let mut hits = vec![JUNK_HIT; rays.len()];
    // SAFETY: both arrays hold rays.len() elements.
    let s = unsafe { rta_trace(ctx, rays.as_ptr(), hits.as_mut_ptr(), rays.len(), flags) };
    ok(ctx, s, &format!("rta_trace(flags {flags})"));
    hits
}

fn occluded_with(ctx: *const RtaContext, rays: &[RtaRay], flags: u32) -> Vec<u8> {
    let mut out = vec![JUNK_BYTE; rays.len()];
    // SAFETY: both arrays hold rays.len() elements.
    let s = unsafe { rta_occluded(ctx, rays.as_ptr(), out.as_mut_ptr(), rays.len(), flags) };
    ok(ctx, s, &format!("rta_occluded(flags {flags})"));
    out
}

/// Traces `rays` with both packet calls, `RTA_PACKET_MAX` at a time, and requires bitwise the
/// results `rta_trace` and `rta_occluded` gave (`hits`, `occ`).
fn assert_packets_agree(
    ctx: *const RtaContext,
    rays: &[RtaRay],
    hits: &[RtaHit],
    occ: &[u8],
    what: &str,
) {
    for (k, chunk) in rays.chunks(RTA_PACKET_MAX).enumerate() {
        let (ph, po) = trace_packets(ctx, chunk);
        for (j, (h, o)) in ph.iter().zip(&po).enumerate() {
            let i = k * RTA_PACKET_MAX + j;
            assert_eq!(
                hit_bits(h),
                hit_bits(&hits[i]),
                "{what}: rta_trace_packet and rta_trace disagree on ray {i} {:?}",
                rays[i]
            );
            assert_eq!(
                *o, occ[i],
                "{what}: rta_occluded_packet and rta_occluded disagree on ray {i} {:?}",
                rays[i]
            );
        }
    }
}

/// Why `h` is not a well-formed result for `r`, if it is not: a miss is `t = INFINITY` with
/// every id `RTA_INVALID_ID`; a hit has a finite `t` inside `(tnear, tfar)`, finite barycentrics
/// inside the triangle, a normal without NaN or infinity, and valid ids.
fn malformed(h: &RtaHit, r: &RtaRay) -> Option<String> {
    let ids = [h.prim_id, h.object_id, h.instance_id];
    if ids.iter().all(|&i| i == RTA_INVALID_ID) {
        return (h.t != INF).then(|| format!("a miss with t = {}", h.t));
    }
    if ids.contains(&RTA_INVALID_ID) {
        return Some("some ids are RTA_INVALID_ID, some are not".into());
    }
    if !(h.t.is_finite() && h.t > r.tnear && h.t < r.tfar) {
        return Some(format!("t = {} outside ({}, {})", h.t, r.tnear, r.tfar));
    }
    let (u, v) = (h.u, h.v);
    if !(u.is_finite() && v.is_finite() && u >= 0.0 && v >= 0.0 && u + v <= 1.0 + 1e-4) {
        return Some(format!("barycentrics ({u}, {v}) outside the triangle"));
    }
    if ![h.ng_x, h.ng_y, h.ng_z].iter().all(|c| c.is_finite()) {
        return Some("a NaN or infinite normal".into());
    }
    None
}

/// Results of the four tracing calls for the same rays.
struct Traced {
    hits: Vec<RtaHit>,
    occ: Vec<u8>,
    packet_hits: Vec<RtaHit>,
    packet_occ: Vec<u8>,
}

/// Traces `rays` through all four tracing calls (and `RTA_TRACE_COHERENT`) and requires every
/// result to be well formed, `RTA_TRACE_COHERENT` to change nothing, and each call's occlusion
/// to match the same kind of call's closest hits. Whether single rays and packets agree is
/// left to the caller (see [`disagreements`]).
fn trace_all(ctx: *const RtaContext, rays: &[RtaRay], what: &str) -> Traced {
    let hits = trace_with(ctx, rays, 0);
    let occ = occluded_with(ctx, rays, 0);
    let coherent = trace_with(ctx, rays, RTA_TRACE_COHERENT);
    let coherent_occ = occluded_with(ctx, rays, RTA_TRACE_COHERENT);
    if let Some(i) = (0..rays.len()).find(|&i| coherent_occ[i] != occ[i]) {
        panic!(
            "{what}: rta_occluded with RTA_TRACE_COHERENT: ray {i} {:?}: {} against {} (closest hit {:?})",
            rays[i], coherent_occ[i], occ[i], hits[i]
        );
    }
    let (mut packet_hits, mut packet_occ) = (Vec::new(), Vec::new());
    for chunk in rays.chunks(RTA_PACKET_MAX) {
        let (h, o) = trace_packets(ctx, chunk);
        packet_hits.extend(h);
        packet_occ.extend(o);
    }
    for (i, r) in rays.iter().enumerate() {
        // Bit for bit, or a tie: the same distance on another triangle (coincident surfaces,
        // or huge ones met at f32::MAX, may give either; packets visit leaves in another order).
        let tie = !is_miss(&hits[i]) && coherent[i].t.to_bits() == hits[i].t.to_bits();
        assert!(
            tie || hit_bits(&coherent[i]) == hit_bits(&hits[i]),
            "{what}: RTA_TRACE_COHERENT changed ray {i}: {:?} against {:?}",
            coherent[i],
            hits[i]
        );
        for (call, h, o) in [
            ("rta_trace", &hits[i], occ[i]),
            ("rta_trace_packet", &packet_hits[i], packet_occ[i]),
        ] {
            if let Some(why) = malformed(h, r) {
                panic!("{what}: {call}, ray {i} {r:?}: {why}: {h:?}");
            }
            assert_eq!(
                o,
                !is_miss(h) as u8,
                "{what}: occlusion of ray {i} {r:?} disagrees with the closest hit of {call} {h:?}"
            );
        }
    }
    Traced {
        hits,
        occ,
        packet_hits,
        packet_occ,
    }
}

/// Rays on which the packet calls and the single-ray calls disagree: on occlusion, on the
/// closest distance, or on the hit when the distances are not a tie (coincident surfaces may
/// give either one).
fn disagreements(t: &Traced) -> Vec<usize> {
    (0..t.hits.len())
        .filter(|&i| {
            let (s, p) = (&t.hits[i], &t.packet_hits[i]);
            let tie = s.t.to_bits() == p.t.to_bits();
            t.occ[i] != t.packet_occ[i] || !tie || (hit_bits(s) != hit_bits(p) && is_miss(s))
        })
        .collect()
}

/// [`trace_all`], and single rays and packets must agree (bitwise, up to ties). Returns the
/// closest hits.
fn trace_all_sane(ctx: *const RtaContext, rays: &[RtaRay], what: &str) -> Vec<RtaHit> {
    let t = trace_all(ctx, rays, what);
    if let Some(&i) = disagreements(&t).first() {
        panic!(
            "{what}: ray {i} {:?}: rta_trace gives {:?}, rta_trace_packet {:?}",
            rays[i], t.hits[i], t.packet_hits[i]
        );
    }
    t.hits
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
    assert_packets_agree(ctx, &rays, &hits, &occ, "probe rays");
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
    let mut stats = junk_stats();
    let stats_out = &mut stats as *mut RtaObjectStats;
    let mut count = JUNK_COUNT;
    let count_out = &mut count as *mut u64;
    let mut frame_stats: RtaFrameStats = unsafe { std::mem::zeroed() };
    frame_stats.frame = JUNK_COUNT;
    let frame_out = &mut frame_stats as *mut RtaFrameStats;
    let mut built = [JUNK_COUNT; 2];
    let (nodes_out, refs_out) = (&mut built[0] as *mut u64, &mut built[1] as *mut u64);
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
            (
                "rta_object_set_build",
                Box::new(|| rta_object_set_build(n, fx.obj_b, RTA_BUILD_MORTON)),
            ),
            (
                "rta_object_set_update",
                Box::new(|| rta_object_set_update(n, fx.obj_b, RTA_UPDATE_REBUILD)),
            ),
            (
                "rta_object_set_rebuild_threshold",
                Box::new(|| rta_object_set_rebuild_threshold(n, fx.obj_b, 2.0)),
            ),
            (
                "rta_object_stats",
                Box::new(move || rta_object_stats(n, 0, stats_out)),
            ),
            (
                "rta_object_background_failures",
                Box::new(move || rta_object_background_failures(n, 0, count_out)),
            ),
            (
                "rta_object_set_lazy_build",
                Box::new(|| rta_object_set_lazy_build(n, fx.obj_b, 0)),
            ),
            (
                "rta_object_built_so_far",
                Box::new(move || rta_object_built_so_far(n, 0, nodes_out, refs_out)),
            ),
            (
                "rta_object_set_grid_options",
                Box::new(|| rta_object_set_grid_options(n, fx.obj_b, 0.0, RTA_GRID_DEFAULT)),
            ),
            (
                "rta_trace_masked",
                Box::new(move || rta_trace_masked(n, rays.as_ptr(), h, 3, 0, 1)),
            ),
            (
                "rta_occluded_masked",
                Box::new(move || rta_occluded_masked(n, rays.as_ptr(), o, 3, 0, 1)),
            ),
            (
                "rta_trace_packet_masked",
                Box::new(|| rta_trace_packet_masked(n, &*packet, po, 1)),
            ),
            (
                "rta_occluded_packet_masked",
                Box::new(|| rta_occluded_packet_masked(n, &*packet, o, 1)),
            ),
            (
                "rta_set_instance_mask",
                Box::new(|| rta_set_instance_mask(n, fx.inst[0], 0)),
            ),
            (
                "rta_object_set_filter",
                Box::new(|| rta_object_set_filter(n, fx.obj_a, None, null_mut())),
            ),
            (
                "rta_set_error_callback",
                Box::new(move || rta_set_error_callback(n, None, null_mut())),
            ),
            (
                "rta_set_instance_object",
                Box::new(|| rta_set_instance_object(n, fx.inst[0], fx.obj_b)),
            ),
            (
                "rta_replace_triangles",
                Box::new(|| {
                    rta_replace_triangles(n, fx.obj_b, QUAD_XYZ.as_ptr(), 4, QUAD_IDX.as_ptr(), 2)
                }),
            ),
            (
                "rta_frame_stats",
                Box::new(move || rta_frame_stats(n, frame_out)),
            ),
        ]
    };
    assert_eq!(calls.len(), 39, "every entry point that takes a context");
    for (name, call) in &calls {
        expect_fail_null(&format!("{name}(NULL, ...)"), call);
    }
    drop(calls);
    assert!(hits.iter().all(is_junk), "hits written with a NULL context");
    assert_eq!(
        built, [JUNK_COUNT; 2],
        "built counts written with a NULL context"
    );
    assert!(
        occ.iter().all(|&b| b == JUNK_BYTE),
        "occlusion written with a NULL context"
    );
    assert!(
        packet_untouched(&pout),
        "packet hits written with a NULL context"
    );
    assert_eq!(out_id, JUNK_ID, "out id written with a NULL context");
    assert_eq!(
        frame_stats.frame, JUNK_COUNT,
        "frame stats written with a NULL context"
    );
    assert!(is_junk_stats(&stats), "stats written with a NULL context");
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

/// Grid options are for grid objects: the fixture's BVH objects refuse them, and a grid
/// object refuses unknown flags and a density that is negative, infinite or NaN; nothing
/// changes either way.
#[test]
fn grid_options_of_another_engine_or_out_of_range() {
    check_no_effect(false, |fx| {
        for obj in [fx.obj_a, fx.obj_b] {
            let msg = expect_fail(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                "rta_object_set_grid_options(BVH object)",
                || unsafe { rta_object_set_grid_options(fx.ctx, obj, 2.0, RTA_GRID_DEFAULT) },
            );
            assert!(msg.contains("RTA_ACCEL_GRID"), "{msg}");
        }
    });
    let ctx = common::Ctx::new(1);
    let grid = ctx.add_mesh(
        RTA_ACCEL_GRID,
        RTA_MOTION_STATIC,
        &common::torus(8, 4, 2.0, 0.5),
    );
    for (density, flags) in [
        (-1.0, RTA_GRID_DEFAULT),
        (f32::NAN, RTA_GRID_DEFAULT),
        (f32::INFINITY, 0),
        (1.0, 4),
        (1.0, u32::MAX),
    ] {
        let s = unsafe { rta_object_set_grid_options(ctx.0, grid, density, flags) };
        assert_eq!(s, RTA_ERROR_INVALID_ARGUMENT, "{density} {flags}");
        assert!(!last_error(ctx.0).is_empty());
    }
    ctx.ok(
        unsafe { rta_object_set_grid_options(ctx.0, grid, 0.5, RTA_GRID_MAILBOX) },
        "valid options",
    );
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
    for build in [RTA_BUILD_DEFAULT, RTA_BUILD_MORTON] {
        expect_unknown(
            c,
            id,
            &format!("rta_object_set_build({what} {id}, {build})"),
            || unsafe { rta_object_set_build(c, id, build) },
        );
    }
    for update in [RTA_UPDATE_DEFAULT, RTA_UPDATE_REFIT_OR_REBUILD] {
        expect_unknown(
            c,
            id,
            &format!("rta_object_set_update({what} {id}, {update})"),
            || unsafe { rta_object_set_update(c, id, update) },
        );
    }
    expect_unknown(
        c,
        id,
        &format!("rta_object_set_rebuild_threshold({what} {id}, 2)"),
        || unsafe { rta_object_set_rebuild_threshold(c, id, 2.0) },
    );
    let mut stats = junk_stats();
    expect_unknown(
        c,
        id,
        &format!("rta_object_stats({what} {id})"),
        || unsafe { rta_object_stats(c, id, &mut stats) },
    );
    assert!(is_junk_stats(&stats), "stats written by a failed call");
    let mut count = JUNK_COUNT;
    expect_unknown(
        c,
        id,
        &format!("rta_object_background_failures({what} {id})"),
        || unsafe { rta_object_background_failures(c, id, &mut count) },
    );
    assert_eq!(count, JUNK_COUNT, "count written by a failed call");
    expect_unknown(
        c,
        id,
        &format!("rta_object_set_lazy_build({what} {id}, 0)"),
        || unsafe { rta_object_set_lazy_build(c, id, 0) },
    );
    expect_unknown(
        c,
        id,
        &format!("rta_object_set_grid_options({what} {id}, 0, default)"),
        || unsafe { rta_object_set_grid_options(c, id, 0.0, RTA_GRID_DEFAULT) },
    );
    let mut built = [JUNK_COUNT; 2];
    let [nodes, refs] = &mut built;
    expect_unknown(
        c,
        id,
        &format!("rta_object_built_so_far({what} {id})"),
        || unsafe { rta_object_built_so_far(c, id, nodes, refs) },
    );
    assert_eq!(built, [JUNK_COUNT; 2], "counts written by a failed call");
}

fn junk_stats() -> RtaObjectStats {
    RtaObjectStats {
        accel: JUNK_ID,
        build: JUNK_ID,
        update: JUNK_ID,
        triangles: JUNK_ID,
        last_update_ms: -1.0,
        sah_cost: -1.0,
        sah_cost_at_build: -1.0,
        memory_bytes: 0x5a5a_5a5a,
    }
}

fn is_junk_stats(s: &RtaObjectStats) -> bool {
    let j = junk_stats();
    (s.accel, s.build, s.update, s.triangles, s.memory_bytes)
        == (j.accel, j.build, j.update, j.triangles, j.memory_bytes)
        && s.last_update_ms.to_bits() == j.last_update_ms.to_bits()
        && s.sah_cost.to_bits() == j.sah_cost.to_bits()
        && s.sah_cost_at_build.to_bits() == j.sah_cost_at_build.to_bits()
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

#[test]
fn errors_are_per_thread_with_a_context() {
    let fx = fixture();
    let a_msg = expect_fail(fx.ctx, RTA_ERROR_INVALID_OPERATION, "A: pop", || unsafe {
        rta_pop_matrix(fx.ctx);
        rta_pop_matrix(fx.ctx)
    });
    // The context crosses to thread B by shared reference, as `RtaContext` is `Sync`; the entry
    // points only ever make a shared reference of the pointer they are given.
    let shared: &RtaContext = unsafe { &*fx.ctx };
    let b_msg = std::thread::scope(|s| {
        s.spawn(|| {
            let c = shared as *const RtaContext as *mut RtaContext;
            assert_eq!(last_error(c), "", "thread B sees thread A's failure");
            let b = expect_fail(c, RTA_ERROR_UNKNOWN_ID, "B: remove", || unsafe {
                rta_remove_instance(c, 4242)
            });
            assert_eq!(last_error(c), b);
            b
        })
        .join()
        .unwrap()
    });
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

// ----- contexts, versions ---------------------------------------------------------------------

#[test]
fn context_new_with_too_many_build_threads() {
    let fx = fixture();
    let fx_sentinel = arm(fx.ctx);
    for n in [1025u32, 4096, 0x8000_0000, u32::MAX] {
        let sentinel = expect_fail_null("rta_end_frame(NULL)", || unsafe {
            rta_end_frame(null_mut())
        });
        let ctx = rta_context_new(n);
        let msg = last_error(null());
        assert!(ctx.is_null(), "rta_context_new({n}) gave a context");
        assert_readable(&msg, &format!("rta_context_new({n})"));
        assert_ne!(msg, sentinel, "rta_context_new({n}) left the old message");
        assert!(
            msg.contains(&n.to_string()),
            "rta_context_new({n}): message {msg:?} does not name the count"
        );
    }
    // Failures without a context are not reported through a live one, which still works.
    assert_eq!(last_error(fx.ctx), fx_sentinel);
    ok(fx.ctx, unsafe { rta_end_frame(fx.ctx) }, "end_frame");
}

#[test]
fn version_is_static_and_matches_the_header() {
    let fx = fixture();
    let sentinel = arm(fx.ctx);
    let null_sentinel = arm_null();
    let p = rta_version();
    assert!(!p.is_null(), "rta_version returned NULL");
    assert_eq!(p, rta_version(), "rta_version is not static storage");
    let want = format!("{RTA_VERSION_MAJOR}.{RTA_VERSION_MINOR}.{RTA_VERSION_PATCH}");
    assert_eq!(cstr(p, "rta_version"), want);
    // It is not a failing call: no error is touched.
    assert_eq!(last_error(fx.ctx), sentinel);
    assert_eq!(last_error(null()), null_sentinel);
}

// ----- huge (finite) coordinates --------------------------------------------------------------

/// Triangles with coordinates up to 1e30 and f32::MAX in magnitude, all at z < -4, below
/// everything the fixture places (so the fixture's hits stay the closest). Includes a cloud of
/// 120 random huge triangles so that the builder really bins them.
fn huge_mesh() -> (Vec<f32>, Vec<u32>) {
    const MAX: f32 = f32::MAX;
    const MIN: f32 = f32::MIN;
    #[rustfmt::skip]
    let mut xyz: Vec<f32> = vec![
        -1e30, -1e30, -5.0, 1e30, -1e30, -5.0, 0.0, 1e30, -5.0, // under the whole probe area
        MIN, MIN, -6.0, MAX, MIN, -6.0, 0.0, MAX, -6.0, // the largest finite triangle
        0.0, 0.0, -7.0, 1e30, 0.0, -7.0, 0.0, 1.0, -7.0, // a needle, huge in x only
        -1.0, -1.0, -1e30, 1.0, -1.0, -1e30, 0.0, 1.0, MIN, // far below
        -3e38, 5.0, -8.0, 3e38, 5.0, -8.0, 0.0, 5.0, -3e38, // vertical, huge both ways
    ];
    let mut rng = common::Rng(0x5eed_1e30);
    for k in 0..360 {
        let s = if k % 2 == 0 { 1e30 } else { MAX };
        xyz.push(rng.range(-1.0, 1.0) * s);
        xyz.push(rng.range(-1.0, 1.0) * s);
        xyz.push(-10.0 - rng.f32() * s);
    }
    let idx = (0..(xyz.len() / 3) as u32).collect();
    (xyz, idx)
}

/// The probe rays, then rays from huge origins, with huge directions and toward huge geometry.
fn huge_rays() -> Vec<RtaRay> {
    let mut rays = probe_rays();
    for x in [0.0, 1e6, 1e15, 1e20, 1e29, 5e29, 1e30, -3e38, f32::MAX] {
        for y in [0.0, 0.5, -1e29, 1e20] {
            rays.push(down(x, y));
            rays.push(ray([x, y, -4.5], [0.0, 0.0, -1.0]));
            rays.push(ray([x, y, f32::MAX], [0.0, 0.0, -1.0]));
            rays.push(ray([x, y, 10.0], [1e30, -1e30, -1e30]));
            rays.push(ray([x, y, 10.0], [f32::MAX, f32::MAX, -f32::MAX]));
            rays.push(ray([x, y, -1e30], [0.0, 0.0, 1.0]));
            rays.push(ray([x, y, 10.0], [-1e-30, 1e-30, -1.0]));
        }
    }
    rays.push(ray([f32::MIN, f32::MIN, f32::MIN], [1.0, 1.0, 1.0]));
    rays.push(ray([f32::MAX, f32::MAX, f32::MAX], [-1.0, -1.0, -1.0]));
    rays
}

/// Requires every probe ray that hit something in `before` to give bitwise the same hit in
/// `after` (the huge geometry lies behind all of it).
fn assert_fixture_hits_kept(before: &[RtaHit], after: &[RtaHit], what: &str) {
    for (i, h) in before.iter().enumerate() {
        if !is_miss(h) {
            assert_eq!(
                hit_bits(h),
                hit_bits(&after[i]),
                "{what}: probe ray {i} {:?} no longer gives its hit",
                probe_rays()[i]
            );
        }
    }
}

#[test]
fn huge_coordinates_in_push_triangles_are_accepted() {
    let fx = fixture();
    let c = fx.ctx;
    ok(c, unsafe { rta_end_frame(c) }, "end_frame");
    let before = trace(c, &probe_rays());
    let (xyz, idx) = huge_mesh();
    let (nv, nt) = ((xyz.len() / 3) as u32, (idx.len() / 3) as u32);
    unsafe { ok(c, rta_load_identity(c), "load_identity") };
    let builds = [
        RTA_BUILD_DEFAULT,
        RTA_BUILD_SWEEP_SAH,
        RTA_BUILD_BINNED_SAH,
        RTA_BUILD_SPATIAL_MEDIAN,
        RTA_BUILD_MORTON,
    ];
    let motions = [RTA_MOTION_STATIC, RTA_MOTION_DEFORMABLE, RTA_MOTION_DYNAMIC];
    for (motion, build) in motions.iter().flat_map(|&m| builds.map(|b| (m, b))) {
        let mut id = JUNK_ID;
        unsafe {
            ok(
                c,
                rta_begin_object(c, RTA_ACCEL_BVH, motion, &mut id),
                "begin",
            );
            let s = rta_object_set_build(c, id, build);
            ok(c, s, &format!("rta_object_set_build(open object, {build})"));
            // In two pushes: the huge ones, then a normal triangle numbered after them.
            let s = rta_push_triangles(c, xyz.as_ptr(), nv, idx.as_ptr(), nt);
            ok(c, s, "rta_push_triangles with coordinates up to f32::MAX");
            let small = [9.0f32, 9.0, -4.2, 10.0, 9.0, -4.2, 9.0, 10.0, -4.2];
            let s = rta_push_triangles(c, small.as_ptr(), 3, [0u32, 1, 2].as_ptr(), 1);
            ok(c, s, "rta_push_triangles after the huge push");
            ok(c, rta_end_object(c), "rta_end_object of huge triangles");
        }
        instantiate(c, id);
    }
    ok(
        c,
        unsafe { rta_end_frame(c) },
        "rta_end_frame with huge objects",
    );
    let after = trace_all_sane(c, &huge_rays(), "huge triangles");
    assert_fixture_hits_kept(&before, &after, "huge triangles added");
    // The normal triangle after the huge push is hit as prim nt.
    let h = trace(c, &[down(9.25, 9.25)])[0];
    assert_eq!((h.prim_id, h.t), (nt, 14.2), "{h:?}");
}

#[test]
fn huge_coordinates_in_update_vertices_are_accepted() {
    let fx = fixture();
    let c = fx.ctx;
    // A dynamic object (rebuilt on update) beside the deformable B (refitted), placed rotated
    // and scaled so that huge object-space coordinates overflow to infinity in world space.
    let d = build_object(c, RTA_MOTION_DYNAMIC, &B_XYZ, &B_IDX);
    unsafe {
        ok(c, rta_load_identity(c), "load_identity");
        ok(c, rta_translate(c, -2.0, 4.0, 0.0), "translate");
        ok(c, rta_rotate(c, 45.0, 0.0, 0.0, 1.0), "rotate");
        ok(c, rta_scale(c, 2.0, 2.0, 2.0), "scale");
    }
    instantiate(c, d);
    // And one object per other builder and update strategy, placed like D.
    let mut others = Vec::new();
    for (build, update) in [
        (RTA_BUILD_SWEEP_SAH, RTA_UPDATE_REFIT),
        (RTA_BUILD_SPATIAL_MEDIAN, RTA_UPDATE_REBUILD),
        (RTA_BUILD_MORTON, RTA_UPDATE_REFIT_OR_REBUILD),
        (RTA_BUILD_BINNED_SAH, RTA_UPDATE_ASYNC_REBUILD),
    ] {
        let o = build_object(c, RTA_MOTION_DEFORMABLE, &B_XYZ, &B_IDX);
        unsafe {
            ok(c, rta_object_set_build(c, o, build), "set_build");
            ok(c, rta_object_set_update(c, o, update), "set_update");
        }
        instantiate(c, o);
        others.push(o);
    }
    ok(c, unsafe { rta_end_frame(c) }, "end_frame");
    let before = trace(c, &probe_rays());
    let rays = huge_rays();
    trace_all_sane(c, &rays, "before the huge update");
    const MAX: f32 = f32::MAX;
    // Object-space z <= -10 keeps both below the static A instances in world space.
    #[rustfmt::skip]
    let updates: [[f32; 12]; 3] = [
        [-MAX, -MAX, -10.0, MAX, -MAX, -10.0, -MAX, MAX, -MAX, MAX, MAX, -1e30],
        [-1e30, -1e30, -10.0, 1e30, -1e30, -10.0, -1e30, 1e30, -1e30, 1e30, 1e30, -11.0],
        [0.0, 0.0, -10.0, 1e30, 0.0, -10.0, 0.0, 1.0, -10.0, MAX, 1.0, -10.0],
    ];
    for (k, xyz) in updates.iter().enumerate() {
        for &obj in [fx.obj_b, d].iter().chain(&others) {
            ok(
                c,
                unsafe { rta_update_vertices(c, obj, xyz.as_ptr(), 4) },
                &format!("rta_update_vertices({obj}) with huge coordinates, set {k}"),
            );
        }
        ok(
            c,
            unsafe { rta_end_frame(c) },
            "end_frame after huge update",
        );
        let after = trace_all_sane(c, &rays, &format!("huge update {k}"));
        // Only A's instances are certain to keep their hits; B and D moved.
        for (i, h) in before.iter().enumerate() {
            if h.object_id == fx.obj_a {
                assert_eq!(
                    hit_bits(h),
                    hit_bits(&after[i]),
                    "huge update {k}: probe ray {i} lost its hit on A"
                );
            }
        }
    }
    // And back to ordinary coordinates: B is hit where B_XYZ2 puts it, as in a fresh fixture.
    for &obj in [fx.obj_b, d].iter().chain(&others) {
        ok(
            c,
            unsafe { rta_update_vertices(c, obj, B_XYZ2.as_ptr(), 4) },
            "update back",
        );
    }
    ok(c, unsafe { rta_end_frame(c) }, "end_frame");
    trace_all_sane(c, &rays, "after updating back");
    let want = fixture();
    ok(want.ctx, unsafe { rta_end_frame(want.ctx) }, "end_frame");
    let (got, want) = (snapshot(c), snapshot(want.ctx));
    for (i, w) in want.iter().enumerate() {
        if w[7] == fx.obj_b {
            assert_eq!(&got[i], w, "probe ray {i} on B after updating back");
        }
    }
}

#[test]
fn huge_translations_are_accepted() {
    let fx = fixture();
    let c = fx.ctx;
    ok(c, unsafe { rta_end_frame(c) }, "end_frame");
    let before = trace(c, &probe_rays());
    let mut far = Vec::new();
    for t in [
        [1e30f32, 0.0, 0.0],
        [f32::MAX, 0.0, 0.0],
        [f32::MIN, f32::MAX, f32::MIN],
        [0.0, 0.0, -1e30],
    ] {
        unsafe {
            ok(c, rta_load_identity(c), "load_identity");
            ok(
                c,
                rta_translate(c, t[0], t[1], t[2]),
                &format!("rta_translate{t:?}"),
            );
        }
        far.push((t, instantiate(c, fx.obj_a)));
    }
    // The same through load_matrix, mult_matrix and set_transform.
    let mut m = GOOD_M;
    (m[3], m[7], m[11]) = (-1e30, f32::MAX, -f32::MAX);
    unsafe {
        ok(c, rta_load_matrix(c, m.as_ptr()), "rta_load_matrix(huge t)");
        instantiate(c, fx.obj_a);
        ok(c, rta_load_identity(c), "load_identity");
        ok(c, rta_mult_matrix(c, m.as_ptr()), "rta_mult_matrix(huge t)");
        instantiate(c, fx.obj_b);
        let s = rta_set_transform(c, fx.inst[2], m.as_ptr());
        ok(c, s, "rta_set_transform(huge t)");
    }
    ok(c, unsafe { rta_end_frame(c) }, "end_frame");
    let mut rays = huge_rays();
    // Straight down onto each far instance, from 10 above its translation.
    for (t, _) in &far {
        rays.push(ray([t[0], t[1] + 0.5, t[2] + 10.0], [0.0, 0.0, -1.0]));
    }
    // Well formed; whether rta_trace and the packets agree here is
    // `rays_touching_a_box_are_never_culled`.
    let hits = trace_all(c, &rays, "huge translations").hits;
    // Except B's instance, moved away above, every probe hit stays.
    let kept: Vec<RtaHit> = before
        .iter()
        .map(|h| {
            if h.instance_id == fx.inst[2] {
                hit_miss()
            } else {
                *h
            }
        })
        .collect();
    assert_fixture_hits_kept(&kept, &hits[..before.len()], "instances far away added");
}

/// Scales and matrices whose entries are huge but whose matrix, inverse and column lengths are
/// still finite in single precision are accepted and place instances that trace sanely.
#[test]
fn huge_but_representable_scales_and_rotations_are_accepted() {
    type Op = fn(*mut RtaContext) -> RtaStatus;
    let ops: [(&str, Op); 7] = [
        ("rta_scale(1e10, 1e10, 1e10)", |c| unsafe {
            rta_scale(c, 1e10, 1e10, 1e10)
        }),
        ("rta_scale(1e19, 1, 1)", |c| unsafe {
            rta_scale(c, 1e19, 1.0, 1.0)
        }),
        ("rta_scale(-1e12, 1e12, 1e12)", |c| unsafe {
            rta_scale(c, -1e12, 1e12, 1e12)
        }),
        ("rta_scale(1, 1e-19, 1)", |c| unsafe {
            rta_scale(c, 1.0, 1e-19, 1.0)
        }),
        ("rta_rotate(1e30, z)", |c| unsafe {
            rta_rotate(c, 1e30, 0.0, 0.0, 1.0)
        }),
        ("rta_rotate(-f32::MAX, (1, 2, 3))", |c| unsafe {
            rta_rotate(c, -f32::MAX, 1.0, 2.0, 3.0)
        }),
        ("rta_rotate(1e10, x)", |c| unsafe {
            rta_rotate(c, 1e10, 1.0, 0.0, 0.0)
        }),
    ];
    for (what, f) in ops {
        let fx = fixture();
        let c = fx.ctx;
        ok(c, unsafe { rta_load_identity(c) }, "load_identity");
        ok(c, f(c), what);
        let inst = instantiate(c, fx.obj_a);
        ok(c, unsafe { rta_end_frame(c) }, "end_frame");
        let mut rays = huge_rays();
        rays.extend((0..64).map(|k| {
            let a = k as f32 * 0.1;
            ray([0.0, 0.0, 0.0], [a.cos(), a.sin(), 0.3 * a.sin()])
        }));
        // Well formed; agreement of the calls: `rays_touching_a_box_are_never_culled`.
        let hits = trace_all(c, &rays, what).hits;
        for (i, h) in hits.iter().enumerate() {
            if h.instance_id == inst {
                let n = (h.ng_x * h.ng_x + h.ng_y * h.ng_y + h.ng_z * h.ng_z).sqrt();
                assert!(
                    (n - 1.0).abs() < 1e-4,
                    "{what}: ray {i} hit with normal of length {n}: {h:?}"
                );
            }
        }
    }
}

/// A scale or matrix whose linear part has entries too large (or too small) for its column
/// lengths, determinant or inverse to be finite and non-zero in single precision is rejected,
/// like a singular one, and changes nothing. Huge translations are fine (see above).
#[test]
fn scales_and_matrices_that_overflow_are_rejected() {
    check_no_effect(false, |fx| {
        let c = fx.ctx;
        for s in [
            [1e30f32, 1e30, 1e30],
            [1e30, 1.0, 1.0],
            [1.0, 1.0, f32::MAX],
            [f32::MIN, 1.0, 1.0],
            [1e20, 1.0, 1.0],
            [1e-30, 1e-30, 1e-30],
        ] {
            expect_fail(
                c,
                RTA_ERROR_INVALID_ARGUMENT,
                &format!("rta_scale{s:?}"),
                || unsafe { rta_scale(c, s[0], s[1], s[2]) },
            );
        }
        let diag =
            |a: f32, b: f32, cc: f32| [a, 0.0, 0.0, 0.0, 0.0, b, 0.0, 0.0, 0.0, 0.0, cc, 0.0];
        let mut shear = diag(1.0, 1.0, 1.0);
        shear[1] = 1e30;
        for (what, m) in [
            ("diag(1e30, 1e30, 1e30)", diag(1e30, 1e30, 1e30)),
            (
                "diag(1e30, 1e-30, 1) (determinant 1)",
                diag(1e30, 1e-30, 1.0),
            ),
            ("diag(f32::MAX, 1, 1)", diag(f32::MAX, 1.0, 1.0)),
            ("shear by 1e30", shear),
        ] {
            expect_singular_everywhere(fx, &m, what);
        }
    });
}

/// Each factor is fine, the product is not: rejected, and the current matrix stays.
#[test]
fn matrix_products_that_overflow_are_rejected() {
    let prep = |fx: &Fixture| unsafe {
        ok(fx.ctx, rta_load_identity(fx.ctx), "load_identity");
        ok(
            fx.ctx,
            rta_translate(fx.ctx, f32::MAX, 0.0, 0.0),
            "translate(MAX)",
        );
    };
    check_no_effect_after(&prep, false, &|fx| {
        let c = fx.ctx;
        expect_fail(
            c,
            RTA_ERROR_INVALID_ARGUMENT,
            "rta_translate(f32::MAX, 0, 0) after translate(f32::MAX, 0, 0)",
            || unsafe { rta_translate(c, f32::MAX, 0.0, 0.0) },
        );
        let m = [
            1.0f32,
            0.0,
            0.0,
            f32::MAX,
            0.0,
            1.0,
            0.0,
            0.0,
            0.0,
            0.0,
            1.0,
            0.0,
        ];
        expect_fail(
            c,
            RTA_ERROR_INVALID_ARGUMENT,
            "rta_mult_matrix(translation f32::MAX) after translate(f32::MAX, 0, 0)",
            || unsafe { rta_mult_matrix(c, m.as_ptr()) },
        );
        // A scale is fine on its own; a translation after it still overflows.
        expect_fail(
            c,
            RTA_ERROR_INVALID_ARGUMENT,
            "rta_scale(2, 1, 1) then translate, after translate(f32::MAX)",
            || unsafe {
                let s = rta_scale(c, 2.0, 1.0, 1.0);
                assert_eq!(s, RTA_OK, "scale alone is fine");
                let r = rta_translate(c, f32::MAX, 0.0, 0.0);
                // Undo the scale so that the harness sees no change.
                assert_eq!(rta_scale(c, 0.5, 1.0, 1.0), RTA_OK);
                r
            },
        );
    });
    let prep = |fx: &Fixture| unsafe {
        ok(fx.ctx, rta_scale(fx.ctx, 1e10, 1e10, 1e10), "scale(1e10)");
    };
    check_no_effect_after(&prep, false, &|fx| {
        let c = fx.ctx;
        expect_fail(
            c,
            RTA_ERROR_INVALID_ARGUMENT,
            "rta_scale(1e10) after scale(1e10): entries 1e20",
            || unsafe { rta_scale(c, 1e10, 1e10, 1e10) },
        );
        let m = [
            1e10f32, 0.0, 0.0, 0.0, 0.0, 1e10, 0.0, 0.0, 0.0, 0.0, 1e10, 0.0,
        ];
        expect_fail(
            c,
            RTA_ERROR_INVALID_ARGUMENT,
            "rta_mult_matrix(diag 1e10) after scale(1e10)",
            || unsafe { rta_mult_matrix(c, m.as_ptr()) },
        );
    });
}

/// Hits on finite, accepted triangles with edges of 1e10, 1e15, 1e19 and 1e-12 have the unit
/// normal (0, 0, 1) (from rta_trace; the other calls agree with it). The squared length of the cross product
/// (v1 - v0) x (v2 - v0) overflows (or underflows) single precision for edges beyond about
/// 1e10 (below about 1e-11), so the normal must not be normalised from it directly.
#[test]
fn hits_on_very_large_or_small_triangles_have_unit_normals() {
    let mut failures = Vec::new();
    for s in [1e10f32, 1e15, 1e19, 1e-12] {
        let ctx = rta_context_new(1);
        assert!(!ctx.is_null());
        let obj = build_object(
            ctx,
            RTA_MOTION_STATIC,
            &[0.0, 0.0, 0.0, s, 0.0, 0.0, 0.0, s, 0.0],
            &[0, 1, 2],
        );
        instantiate(ctx, obj);
        ok(ctx, unsafe { rta_end_frame(ctx) }, "end_frame");
        let rays = [ray([0.25 * s, 0.25 * s, 1.0], [0.0, 0.0, -1.0])];
        let h = trace_all_sane(ctx, &rays, &format!("triangle of size {s}"))[0];
        assert_eq!((h.prim_id, h.t), (0, 1.0), "size {s}: {h:?}");
        let n = [h.ng_x, h.ng_y, h.ng_z];
        if n != [0.0, 0.0, 1.0] {
            failures.push(format!("size {s}: normal {n:?}"));
        }
        unsafe { rta_context_free(ctx) };
    }
    assert!(
        failures.is_empty(),
        "hits without a unit normal:\n  {}",
        failures.join("\n  ")
    );
}

// ----- counts that overflow allocation sizes --------------------------------------------------

/// Counts whose arrays no address space holds: the largest ones, and the first whose byte
/// size for elements of `T` exceeds `isize::MAX`.
fn absurd_counts<T>() -> [usize; 4] {
    [
        usize::MAX,
        usize::MAX / 8,
        isize::MAX as usize / size_of::<T>() + 1,
        isize::MAX as usize + 1,
    ]
}

#[test]
fn trace_count_that_overflows_allocation_sizes() {
    check_no_effect(false, |fx| {
        let c = fx.ctx;
        let rays = [down(-3.0, 0.1), down(0.0, 0.0), down(100.0, 0.0)];
        for n in absurd_counts::<RtaRay>() {
            for flags in [0, RTA_TRACE_COHERENT] {
                let mut hits = [JUNK_HIT; 3];
                let (r, h) = (rays.as_ptr(), hits.as_mut_ptr());
                for (what, rp, hp) in [
                    ("rays, hits", r, h),
                    ("NULL, NULL", null(), null_mut()),
                    ("rays, NULL", r, null_mut()),
                    ("NULL, hits", null(), h),
                ] {
                    expect_fail(
                        c,
                        RTA_ERROR_INVALID_ARGUMENT,
                        &format!("rta_trace({what}, count {n}, flags {flags})"),
                        || unsafe { rta_trace(c, rp, hp, n, flags) },
                    );
                }
                assert!(hits.iter().all(is_junk), "count {n}: hits written");
            }
        }
    });
}

#[test]
fn occluded_count_that_overflows_allocation_sizes() {
    check_no_effect(false, |fx| {
        let c = fx.ctx;
        let rays = [down(-3.0, 0.1), down(0.0, 0.0), down(100.0, 0.0)];
        for n in absurd_counts::<RtaRay>() {
            for flags in [0, RTA_TRACE_COHERENT] {
                let mut occ = [JUNK_BYTE; 3];
                let (r, o) = (rays.as_ptr(), occ.as_mut_ptr());
                for (what, rp, op) in [
                    ("rays, occluded", r, o),
                    ("NULL, NULL", null(), null_mut()),
                    ("rays, NULL", r, null_mut()),
                    ("NULL, occluded", null(), o),
                ] {
                    expect_fail(
                        c,
                        RTA_ERROR_INVALID_ARGUMENT,
                        &format!("rta_occluded({what}, count {n}, flags {flags})"),
                        || unsafe { rta_occluded(c, rp, op, n, flags) },
                    );
                }
                assert!(occ.iter().all(|&b| b == JUNK_BYTE), "count {n}: written");
            }
        }
    });
}

/// rta_trace(ctx, NULL, NULL, 3, flags) and rta_occluded(ctx, NULL, NULL, 3, flags), with and
/// without `RTA_TRACE_COHERENT`, fail with `RTA_ERROR_INVALID_ARGUMENT` and a message naming
/// the NULL pointer, and change nothing. Two NULL arrays also "overlap" (both at address 0), so
/// the NULL checks must run before the overlap check for the message to say what is wrong.
#[test]
fn null_rays_and_output_together() {
    check_no_effect(false, |fx| {
        let c = fx.ctx;
        for flags in [0, RTA_TRACE_COHERENT] {
            expect_fail_null_ptr(
                c,
                RTA_ERROR_INVALID_ARGUMENT,
                "rta_trace(NULL, NULL, count 3)",
                || unsafe { rta_trace(c, null(), null_mut(), 3, flags) },
            );
            expect_fail_null_ptr(
                c,
                RTA_ERROR_INVALID_ARGUMENT,
                "rta_occluded(NULL, NULL, count 3)",
                || unsafe { rta_occluded(c, null(), null_mut(), 3, flags) },
            );
        }
    });
}

#[test]
fn push_triangles_counts_near_u32_max_with_null_arrays() {
    check_no_effect(true, |fx| {
        let c = fx.ctx;
        let xyz = T2_XYZ.as_ptr();
        let idx = T2_IDX.as_ptr();
        for (xp, nv, ip, nt) in [
            (null(), u32::MAX, null(), u32::MAX),
            (null(), u32::MAX, idx, 1),
            (null(), u32::MAX - 1, null(), 0),
            (null(), 0x8000_0000, idx, 1),
            (xyz, 3, null(), u32::MAX),
            (null(), 0, null(), u32::MAX),
            (xyz, 3, null(), 0x5555_5556),
        ] {
            let what = format!(
                "rta_push_triangles({}, {nv}, {}, {nt})",
                if xp.is_null() { "NULL" } else { "xyz" },
                if ip.is_null() { "NULL" } else { "indices" }
            );
            expect_fail_null_ptr(c, RTA_ERROR_INVALID_ARGUMENT, &what, || unsafe {
                rta_push_triangles(c, xp, nv, ip, nt)
            });
        }
        for n in [u32::MAX, u32::MAX / 3, 0x8000_0000] {
            expect_fail_null_ptr(
                c,
                RTA_ERROR_INVALID_ARGUMENT,
                &format!("rta_update_vertices(B, NULL, {n})"),
                || unsafe { rta_update_vertices(c, fx.obj_b, null(), n) },
            );
        }
    });
}

// ----- overlapping and misaligned arrays ------------------------------------------------------

/// 4-byte words per element.
const RAY_WORDS: usize = size_of::<RtaRay>() / 4;
const HIT_WORDS: usize = size_of::<RtaHit>() / 4;

fn overlap_rays() -> Vec<RtaRay> {
    vec![
        down(-3.0, 0.1),
        down(0.0, 0.0),
        down(100.0, 0.0),
        down(2.6, -0.4),
        down(-2.5, 0.5),
        down(0.3, 0.3),
        down(3.0, -0.5),
        down(-3.5, -0.5),
    ]
}

#[test]
fn overlapping_rays_and_hits_in_trace() {
    check_no_effect(false, |fx| {
        let c = fx.ctx;
        let rays = overlap_rays();
        let n = rays.len();
        let want = trace(c, &rays);
        let (rw, hw) = (RAY_WORDS * n, HIT_WORDS * n);
        // Word offsets of the rays and of the hits within one buffer.
        let overlapping = [
            ("hits == rays", 0, 0),
            ("hits one word into the rays", 0, 1),
            ("hits on the last word of the rays", 0, rw - 1),
            ("rays one word into the hits", 1, 0),
            ("rays on the last word of the hits", hw - 1, 0),
            ("rays inside the hits", HIT_WORDS, 0),
        ];
        for (what, ray_at, hit_at) in overlapping {
            for flags in [0, RTA_TRACE_COHERENT] {
                let mut buf = vec![0u32; rw + hw + 16];
                let p = buf.as_mut_ptr();
                unsafe {
                    std::ptr::copy_nonoverlapping(rays.as_ptr(), p.add(ray_at).cast(), n);
                }
                let before = buf.clone();
                let p = buf.as_mut_ptr();
                let msg = expect_fail(
                    c,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_trace with {what}"),
                    || unsafe {
                        rta_trace(
                            c,
                            p.add(ray_at) as *const RtaRay,
                            p.add(hit_at) as *mut RtaHit,
                            n,
                            flags,
                        )
                    },
                );
                assert!(msg.contains("overlap"), "{what}: message {msg:?}");
                assert!(buf == before, "{what}: the buffer was written");
            }
        }
        // Adjacent, either order: accepted, same hits as separate arrays.
        for (what, ray_at, hit_at) in [
            ("hits right after the rays", 0, rw),
            ("rays right after the hits", hw, 0),
        ] {
            let mut buf = vec![0u32; rw + hw + 16];
            let p = buf.as_mut_ptr();
            let s = unsafe {
                std::ptr::copy_nonoverlapping(rays.as_ptr(), p.add(ray_at).cast(), n);
                rta_trace(
                    c,
                    p.add(ray_at) as *const RtaRay,
                    p.add(hit_at) as *mut RtaHit,
                    n,
                    0,
                )
            };
            ok(c, s, what);
            let got: Vec<RtaHit> = (0..n)
                .map(|i| unsafe { p.add(hit_at).cast::<RtaHit>().add(i).read() })
                .collect();
            for i in 0..n {
                assert_eq!(hit_bits(&got[i]), hit_bits(&want[i]), "{what}: ray {i}");
            }
        }
    });
}

#[test]
fn overlapping_rays_and_output_in_occluded() {
    check_no_effect(false, |fx| {
        let c = fx.ctx;
        let rays = overlap_rays();
        let n = rays.len();
        let want = occluded(c, &rays);
        let rb = size_of::<RtaRay>() * n;
        // Byte offsets of the rays (kept 4-aligned) and of the output.
        let overlapping = [
            ("output == rays", 0, 0),
            ("output on the last byte of the rays", 0, rb - 1),
            ("output in the middle of the rays", 0, 37),
            ("rays 4 bytes into the output", 4, 0),
        ];
        for (what, ray_at, out_at) in overlapping {
            for flags in [0, RTA_TRACE_COHERENT] {
                let mut buf = vec![0u32; (rb + n) / 4 + 16];
                let p = buf.as_mut_ptr().cast::<u8>();
                unsafe {
                    std::ptr::copy_nonoverlapping(rays.as_ptr(), p.add(ray_at).cast(), n);
                }
                let before = buf.clone();
                let p = buf.as_mut_ptr().cast::<u8>();
                let msg = expect_fail(
                    c,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_occluded with {what}"),
                    || unsafe {
                        rta_occluded(c, p.add(ray_at) as *const RtaRay, p.add(out_at), n, flags)
                    },
                );
                assert!(msg.contains("overlap"), "{what}: message {msg:?}");
                assert!(buf == before, "{what}: the buffer was written");
            }
        }
        for (what, ray_at, out_at) in [
            ("output right after the rays", 0, rb),
            ("rays right after the output", 8, 0),
        ] {
            let mut buf = vec![0u32; (rb + n) / 4 + 16];
            let p = buf.as_mut_ptr().cast::<u8>();
            let s = unsafe {
                std::ptr::copy_nonoverlapping(rays.as_ptr(), p.add(ray_at).cast(), n);
                rta_occluded(c, p.add(ray_at) as *const RtaRay, p.add(out_at), n, 0)
            };
            ok(c, s, what);
            let got = unsafe { std::slice::from_raw_parts(p.add(out_at), n) };
            assert_eq!(got, &want[..], "{what}");
        }
    });
}

/// Packets are read in full before anything is written, so outputs that overlap the packet
/// are accepted and give the results of separate buffers.
#[test]
fn packet_outputs_overlapping_the_packet() {
    let fx = fixture();
    let c = fx.ctx;
    let rays = overlap_rays();
    let (want, want_occ) = trace_packets(c, &rays);
    assert!(want.iter().any(|h| !is_miss(h)) && want.iter().any(is_miss));
    let n = rays.len();
    let size = size_of::<RtaPacket>().max(size_of::<RtaPacketHit>());
    for at in [0usize, 8, 4 * 256] {
        let mut buf = vec![0u32; size / 4 + 256];
        let p = buf.as_mut_ptr();
        let packet = packet_of(&rays, 0);
        unsafe {
            std::ptr::copy_nonoverlapping(&*packet, p.cast::<RtaPacket>(), 1);
            let s = rta_trace_packet(c, p.cast(), p.add(at / 4).cast());
            ok(
                c,
                s,
                &format!("rta_trace_packet, output at byte {at} of the packet"),
            );
            let out = p.add(at / 4).cast::<RtaPacketHit>().read_unaligned();
            for (i, w) in want.iter().enumerate().take(n) {
                assert_eq!(
                    hit_bits(&packet_hit(&out, i)),
                    hit_bits(w),
                    "output at byte {at}: ray {i}"
                );
            }
            std::ptr::copy_nonoverlapping(&*packet, p.cast::<RtaPacket>(), 1);
            let o = p.cast::<u8>().add(at);
            let s = rta_occluded_packet(c, p.cast(), o);
            ok(c, s, &format!("rta_occluded_packet, output at byte {at}"));
            assert_eq!(std::slice::from_raw_parts(o, n), &want_occ[..], "at {at}");
        }
    }
}

/// An odd address inside `buf` holding `bytes`.
fn at_odd_address(buf: &mut Vec<u8>, bytes: &[u8]) -> *mut u8 {
    buf.clear();
    buf.resize(bytes.len() + 16, 0);
    let base = buf.as_ptr() as usize;
    let off = (4 - base % 4) % 4 + 1;
    buf[off..off + bytes.len()].copy_from_slice(bytes);
    unsafe { buf.as_mut_ptr().add(off) }
}

fn bytes_of<T>(v: &[T]) -> &[u8] {
    // SAFETY: plain old data, read as bytes.
    unsafe { std::slice::from_raw_parts(v.as_ptr().cast(), std::mem::size_of_val(v)) }
}

#[test]
fn misaligned_arrays_are_rejected() {
    check_no_effect(true, |fx| {
        let c = fx.ctx;
        let rays = overlap_rays();
        let n = rays.len();
        let (mut b1, mut b2) = (Vec::new(), Vec::new());
        let expect_misaligned = |what: &str, call: &dyn Fn() -> RtaStatus| {
            let msg = expect_fail(c, RTA_ERROR_INVALID_ARGUMENT, what, call);
            assert!(msg.contains("align"), "{what}: message {msg:?}");
        };
        let r = at_odd_address(&mut b1, bytes_of(&rays)) as *const RtaRay;
        let mut hits = vec![JUNK_HIT; n];
        let mut occ = vec![JUNK_BYTE; n];
        let (hp, op) = (hits.as_mut_ptr(), occ.as_mut_ptr());
        expect_misaligned("rta_trace(rays at an odd address)", &|| unsafe {
            rta_trace(c, r, hp, n, 0)
        });
        expect_misaligned("rta_occluded(rays at an odd address)", &|| unsafe {
            rta_occluded(c, r, op, n, 0)
        });
        let h = at_odd_address(&mut b2, bytes_of(&hits)) as *mut RtaHit;
        expect_misaligned("rta_trace(hits at an odd address)", &|| unsafe {
            rta_trace(c, rays.as_ptr(), h, n, 0)
        });
        assert!(hits.iter().all(is_junk) && occ.iter().all(|&b| b == JUNK_BYTE));
        assert!(b2
            .iter()
            .all(|&b| b == 0 || bytes_of(&[JUNK_HIT]).contains(&b)));
        let x = at_odd_address(&mut b1, bytes_of(&T2_XYZ)) as *const f32;
        expect_misaligned("rta_push_triangles(xyz at an odd address)", &|| unsafe {
            rta_push_triangles(c, x, 3, T2_IDX.as_ptr(), 1)
        });
        let i = at_odd_address(&mut b2, bytes_of(&T2_IDX)) as *const u32;
        expect_misaligned(
            "rta_push_triangles(indices at an odd address)",
            &|| unsafe { rta_push_triangles(c, T2_XYZ.as_ptr(), 3, i, 1) },
        );
        let x = at_odd_address(&mut b1, bytes_of(&B_XYZ)) as *const f32;
        expect_misaligned(
            "rta_update_vertices(B, xyz at an odd address)",
            &|| unsafe { rta_update_vertices(c, fx.obj_b, x, 4) },
        );
    });
}

/// Matrices are read and ids and occlusion flags written without alignment demands: the same
/// session with every such pointer at an odd address gives the same ids and frame.
#[test]
fn misaligned_matrices_ids_and_occlusion_output_are_accepted() {
    let session = |odd: bool| -> (Vec<u32>, Vec<[u32; 10]>, Vec<u8>) {
        let fx = fixture();
        let c = fx.ctx;
        let mut buf = Vec::new();
        let mut m = |v: &[f32; 12]| -> *const f32 {
            if odd {
                at_odd_address(&mut buf, bytes_of(v)) as *const f32
            } else {
                v.as_ptr()
            }
        };
        let mut ids = Vec::new();
        let mut idbuf = vec![0u8; 16];
        let base = idbuf.as_ptr() as usize;
        let off = if odd {
            (4 - base % 4) % 4 + 1
        } else {
            (4 - base % 4) % 4
        };
        let out = unsafe { idbuf.as_mut_ptr().add(off) } as *mut u32;
        unsafe {
            ok(c, rta_load_matrix(c, m(&GOOD_M)), "load_matrix");
            ok(c, rta_mult_matrix(c, m(&GOOD_M)), "mult_matrix");
            ok(
                c,
                rta_set_transform(c, fx.inst[1], m(&GOOD_M)),
                "set_transform",
            );
            let s = rta_begin_object(c, RTA_ACCEL_BVH, RTA_MOTION_STATIC, out);
            ok(c, s, "begin_object");
            ids.push(out.read_unaligned());
            let s = rta_push_triangles(c, T2_XYZ.as_ptr(), 3, T2_IDX.as_ptr(), 1);
            ok(c, s, "push");
            ok(c, rta_end_object(c), "end_object");
            ok(c, rta_instantiate(c, ids[0], out), "instantiate");
            ids.push(out.read_unaligned());
            ok(c, rta_end_frame(c), "end_frame");
        }
        let rays = probe_rays();
        let mut obuf = vec![JUNK_BYTE; rays.len() + 8];
        let o = unsafe { obuf.as_mut_ptr().add(if odd { 1 } else { 0 }) };
        let s = unsafe { rta_occluded(c, rays.as_ptr(), o, rays.len(), 0) };
        ok(c, s, "rta_occluded");
        let occ = unsafe { std::slice::from_raw_parts(o, rays.len()) }.to_vec();
        (ids, snapshot(c), occ)
    };
    let (ids, frame, occ) = session(false);
    let (odd_ids, odd_frame, odd_occ) = session(true);
    assert_eq!(ids, odd_ids, "ids written at an odd address");
    assert_same(
        &frame,
        &odd_frame,
        "frame built from matrices at odd addresses",
    );
    assert_eq!(occ, odd_occ, "occlusion written at an odd address");
}

// ----- the matrix stack's depth -----------------------------------------------------------------

#[test]
fn push_matrix_over_the_depth_limit() {
    // Fill the stack to its limit of 1024 with the matrix the fixture saved, so that the
    // script's pops still restore it.
    let prep = |fx: &Fixture| {
        ok(fx.ctx, unsafe { rta_pop_matrix(fx.ctx) }, "pop");
        for k in 0..1024 {
            ok(
                fx.ctx,
                unsafe { rta_push_matrix(fx.ctx) },
                &format!("push {k}"),
            );
        }
    };
    check_no_effect_after(&prep, false, &|fx| {
        for _ in 0..3 {
            expect_fail(
                fx.ctx,
                RTA_ERROR_INVALID_OPERATION,
                "rta_push_matrix on a full stack (1024 saved)",
                || unsafe { rta_push_matrix(fx.ctx) },
            );
        }
    });
    // The same with an object open.
    check_no_effect_after(&prep, true, &|fx| {
        expect_fail(
            fx.ctx,
            RTA_ERROR_INVALID_OPERATION,
            "rta_push_matrix on a full stack, object open",
            || unsafe { rta_push_matrix(fx.ctx) },
        );
    });
}

// ----- degenerate triangles made by vertex updates ----------------------------------------------

#[test]
fn vertex_updates_that_make_triangles_degenerate() {
    let fx = fixture();
    let c = fx.ctx;
    // A fan of four triangles around (0, 0, 0) in z = 0, spanning [-1, 1]^2.
    #[rustfmt::skip]
    let fan: [f32; 15] = [
        0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0,
    ];
    let idx = [0u32, 1, 2, 0, 2, 3, 0, 3, 4, 0, 4, 1];
    let def = build_object(c, RTA_MOTION_DEFORMABLE, &fan, &idx);
    let dynm = build_object(c, RTA_MOTION_DYNAMIC, &fan, &idx);
    // Each placed plainly at y = 20 and mirrored and rotated at y = 24.
    let mut places = Vec::new();
    for (k, obj) in [def, dynm].into_iter().enumerate() {
        let x = 4.0 * k as f32;
        unsafe {
            ok(c, rta_load_identity(c), "load_identity");
            ok(c, rta_translate(c, x, 20.0, 0.0), "translate");
            places.push(([x, 20.0], instantiate(c, obj)));
            ok(c, rta_load_identity(c), "load_identity");
            ok(c, rta_translate(c, x, 24.0, 0.0), "translate");
            ok(c, rta_rotate(c, 30.0, 1.0, 1.0, 0.0), "rotate");
            ok(c, rta_scale(c, -1.0, 1.0, 1.0), "mirror");
            places.push(([x, 24.0], instantiate(c, obj)));
        }
    }
    ok(c, unsafe { rta_end_frame(c) }, "end_frame");
    // Rays at each placement: down through the fan's four triangles, and from one common
    // origin above it (for RTA_PACKET_COMMON_ORIGIN).
    let rays_at = |p: [f32; 2]| -> Vec<RtaRay> {
        let mut r = Vec::new();
        for (dx, dy) in [
            (0.3, 0.3),
            (-0.3, 0.3),
            (-0.3, -0.3),
            (0.3, -0.3),
            (0.01, 0.02),
        ] {
            r.push(down(p[0] + dx, p[1] + dy));
            r.push(ray([p[0], p[1], 5.0], [dx, dy, -5.0]));
        }
        r
    };
    let all: Vec<RtaRay> = places.iter().flat_map(|(p, _)| rays_at(*p)).collect();
    let hits = trace_all_sane(c, &all, "proper fans");
    assert!(hits.iter().all(|h| !is_miss(h)), "every fan ray hits first");
    #[rustfmt::skip]
    let collapses: [(&str, [f32; 15]); 4] = [
        ("a point", [0.5, 0.5, 0.0, 0.5, 0.5, 0.0, 0.5, 0.5, 0.0, 0.5, 0.5, 0.0, 0.5, 0.5, 0.0]),
        ("a line through the centre", [
            0.0, 0.0, 0.0, 1.0, 1.0, 0.0, -1.0, -1.0, 0.0, 0.5, 0.5, 0.0, -0.5, -0.5, 0.0,
        ]),
        ("a vertical segment", [
            0.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.5, 0.0, 0.0, -0.5, 0.0, 0.0, 0.0,
        ]),
        ("the origin, exactly", [0.0; 15]),
    ];
    for (what, xyz) in collapses {
        for obj in [def, dynm] {
            ok(
                c,
                unsafe { rta_update_vertices(c, obj, xyz.as_ptr(), 5) },
                &format!("update to {what}"),
            );
        }
        ok(c, unsafe { rta_end_frame(c) }, "end_frame");
        let hits = trace_all_sane(c, &all, &format!("fans collapsed to {what}"));
        for (i, h) in hits.iter().enumerate() {
            assert!(is_miss(h), "{what}: ray {i} {:?} hit {h:?}", all[i]);
        }
        // Common-origin packets at each placement.
        for (p, _) in &places {
            let rays: Vec<RtaRay> = rays_at(*p).into_iter().skip(1).step_by(2).collect();
            let pk = packet_of(&rays, RTA_PACKET_COMMON_ORIGIN);
            let (h, o) = unsafe { trace_packet_raw(c, &*pk, rays.len()) };
            assert!(h.iter().all(is_miss), "{what}: common-origin packet hit");
            assert!(o.iter().all(|&b| b == 0), "{what}: common-origin occluded");
        }
    }
    // Back to the proper fan: the refitted and the rebuilt structures recover.
    for obj in [def, dynm] {
        ok(
            c,
            unsafe { rta_update_vertices(c, obj, fan.as_ptr(), 5) },
            "update back",
        );
    }
    ok(c, unsafe { rta_end_frame(c) }, "end_frame");
    let again = trace_all_sane(c, &all, "fans restored");
    for i in 0..all.len() {
        assert_eq!(hit_bits(&again[i]), hit_bits(&hits[i]), "restored ray {i}");
    }
}

// ----- a failed rta_end_frame keeps the committed frame and the pending edits --------------------

#[test]
fn failed_end_frame_keeps_pending_instance_edits() {
    // Uncommitted edits of every kind, on top of the fixture's pending update of B.
    let prep = |fx: &Fixture| unsafe {
        let c = fx.ctx;
        ok(c, rta_set_transform(c, fx.inst[1], GOOD_M.as_ptr()), "move");
        ok(c, rta_remove_instance(c, fx.inst[0]), "remove");
        // A rebuild with another builder, requested for the next frame, and a new strategy.
        ok(
            c,
            rta_object_set_build(c, fx.obj_b, RTA_BUILD_MORTON),
            "set_build",
        );
        let s = rta_object_set_update(c, fx.obj_b, RTA_UPDATE_REBUILD);
        ok(c, s, "set_update");
        let i = instantiate(c, fx.obj_b);
        assert_eq!(i, 3);
    };
    let fail = |fx: &Fixture| {
        let c = fx.ctx;
        let rays = probe_rays();
        let before = (trace(c, &rays), occluded(c, &rays));
        for _ in 0..3 {
            expect_fail(
                c,
                RTA_ERROR_INVALID_OPERATION,
                "rta_end_frame with an object open and edits pending",
                || unsafe { rta_end_frame(c) },
            );
        }
        // Still the old frame, through every tracing call (the pending edits are not in it).
        let after = trace_all_sane(c, &rays, "after the failed end_frame");
        for (i, (a, b)) in after.iter().zip(&before.0).enumerate() {
            assert_eq!(hit_bits(a), hit_bits(b), "ray {i}");
        }
        assert_eq!(occluded(c, &rays), before.1);
        assert!(after.iter().any(|h| h.instance_id == fx.inst[0]));
        assert!(!after.iter().any(|h| h.instance_id == 3));
    };
    check_no_effect_after(&prep, true, &fail);
    // And the edits were applied by the script's end_frame: the removed instance is gone and
    // the new one is there.
    let out = scenario(&prep, true, Some(&fail));
    let hits_on = |i: u32| out.probes.iter().filter(|p| p[8] == i).count();
    assert_eq!(hits_on(0), 0, "the removed instance is still hit");
    assert!(
        hits_on(3) > 10,
        "the new instance is hit {} times",
        hits_on(3)
    );
}

// ----- a failed rta_update_vertices keeps the pending update ------------------------------------

#[test]
fn failed_update_vertices_keeps_the_pending_update() {
    // A dynamic object D (id 2) beside the deformable B, both with an update pending.
    let prep = |fx: &Fixture| unsafe {
        let c = fx.ctx;
        let d = build_object(c, RTA_MOTION_DYNAMIC, &B_XYZ, &B_IDX);
        assert_eq!(d, 2);
        ok(c, rta_push_matrix(c), "push");
        ok(c, rta_load_identity(c), "load_identity");
        ok(c, rta_translate(c, -2.5, 3.0, 0.0), "translate");
        instantiate(c, d);
        ok(c, rta_pop_matrix(c), "pop");
        ok(c, rta_end_frame(c), "end_frame");
        ok(c, rta_update_vertices(c, d, B_XYZ2.as_ptr(), 4), "update D");
    };
    let fail = |fx: &Fixture| {
        let c = fx.ctx;
        let mut buf = Vec::new();
        let odd = at_odd_address(&mut buf, bytes_of(&B_XYZ)) as *const f32;
        let eight = [0.25f32; 24];
        for obj in [fx.obj_b, 2] {
            for n in [0u32, 3, 5, 8] {
                expect_fail(
                    c,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_update_vertices({obj}, {n} of 4 vertices)"),
                    || unsafe { rta_update_vertices(c, obj, eight.as_ptr(), n) },
                );
            }
            for (k, bad) in [(0, NAN), (5, INF), (11, -INF), (7, NAN)] {
                let mut xyz = B_XYZ;
                xyz[k] = bad;
                expect_fail(
                    c,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_update_vertices({obj}) with xyz[{k}] = {bad}"),
                    || unsafe { rta_update_vertices(c, obj, xyz.as_ptr(), 4) },
                );
            }
            for (what, p, n) in [
                ("NULL, 4", null(), 4u32),
                ("NULL, 0xFFFFFFFF", null(), u32::MAX),
                ("xyz at an odd address, 4", odd, 4),
            ] {
                expect_fail(
                    c,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_update_vertices({obj}, {what})"),
                    || unsafe { rta_update_vertices(c, obj, p, n) },
                );
            }
        }
    };
    check_no_effect_after(&prep, false, &fail);
    // Directly: after the failures, end_frame applies exactly the pending B_XYZ2 to both.
    let run = |with_failures: bool| {
        let fx = fixture();
        prep(&fx);
        if with_failures {
            fail(&fx);
        }
        ok(fx.ctx, unsafe { rta_end_frame(fx.ctx) }, "end_frame");
        snapshot(fx.ctx)
    };
    let (got, want) = (run(true), run(false));
    assert_same(&want, &got, "frame after the failed updates");
    // ... and that frame has B and D where B_XYZ2 puts them, not where B_XYZ did.
    let fx = fixture();
    prep(&fx);
    let old = snapshot(fx.ctx);
    let moved = (0..got.len())
        .filter(|&i| got[i][7] != fx.obj_a && got[i] != old[i])
        .count();
    assert!(
        moved > 20,
        "the pending updates moved only {moved} probe hits"
    );
    for obj in [fx.obj_b, 2] {
        assert!(got.iter().any(|p| p[7] == obj), "object {obj} not hit");
    }
}

// ----- failed allocations (in a child process) ------------------------------------------------

/// Allocations of at least this many bytes fail while it is below `usize::MAX`; only the
/// child processes of the `allocation_failure_*` tests lower it.
static FAIL_ALLOCS_FROM: AtomicUsize = AtomicUsize::new(usize::MAX);

/// The system allocator, refusing large requests on demand.
struct FailingAlloc;

// SAFETY: forwards to `System`, or returns NULL (a valid allocation failure).
unsafe impl GlobalAlloc for FailingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() >= FAIL_ALLOCS_FROM.load(Ordering::Relaxed) {
            return null_mut();
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if layout.size() >= FAIL_ALLOCS_FROM.load(Ordering::Relaxed) {
            return null_mut();
        }
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, p: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size >= FAIL_ALLOCS_FROM.load(Ordering::Relaxed) {
            return null_mut();
        }
        unsafe { System.realloc(p, layout, new_size) }
    }
    unsafe fn dealloc(&self, p: *mut u8, layout: Layout) {
        unsafe { System.dealloc(p, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: FailingAlloc = FailingAlloc;

/// Every allocation of 1 MiB or more fails inside the armed section.
const BIG_ALLOC: usize = 1 << 20;

/// Runs `f` with allocations of `BIG_ALLOC` bytes or more failing, on every thread.
fn with_big_allocations_failing<T>(f: impl FnOnce() -> T) -> T {
    struct Disarm;
    impl Drop for Disarm {
        fn drop(&mut self) {
            FAIL_ALLOCS_FROM.store(usize::MAX, Ordering::SeqCst);
        }
    }
    FAIL_ALLOCS_FROM.store(BIG_ALLOC, Ordering::SeqCst);
    let _disarm = Disarm;
    f()
}

/// A flat n x n grid at z = -20, under everything else: 2 (n - 1)^2 triangles.
fn grid(n: u32, z: f32) -> (Vec<f32>, Vec<u32>) {
    let mut xyz = Vec::new();
    let mut idx = Vec::new();
    let step = |k: u32| k as f32 / (n - 1) as f32;
    for j in 0..n {
        for i in 0..n {
            xyz.extend([-8.0 + 16.0 * step(i), -10.0 + 20.0 * step(j), z]);
        }
    }
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let a = j * n + i;
            idx.extend([a, a + 1, a + n, a + 1, a + n + 1, a + n]);
        }
    }
    (xyz, idx)
}

/// 300 x 300: 90000 vertices (over 1 MiB as f32 triples), 178802 triangles.
const GRID_N: u32 = 300;

const OOM_CASE_VAR: &str = "RTANIM_API_MISUSE_OOM_CASE";

/// Runs one allocation-failure case in a child process and requires it to pass; an abort
/// (the process killed instead of the call returning RTA_ERROR_OUT_OF_MEMORY) fails the test.
fn run_oom_case(case: &str) {
    let exe = std::env::current_exe().expect("test binary path");
    let out = Command::new(exe)
        .args([
            "oom_child",
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(OOM_CASE_VAR, case)
        .output()
        .expect("start the child process");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        if let Some(sig) = out.status.signal() {
            panic!(
                "{case}: the process was killed by signal {sig} (6 is SIGABRT) instead of the \
                 call failing with RTA_ERROR_OUT_OF_MEMORY\n--- child stderr\n{stderr}"
            );
        }
    }
    assert!(
        out.status.success(),
        "{case}: child failed ({})\n--- child stdout\n{stdout}\n--- child stderr\n{stderr}",
        out.status
    );
    assert!(
        stdout.contains(&format!("oom case {case}: done")),
        "{case}: the child did not run the case\n{stdout}"
    );
}

#[test]
#[ignore = "run as a child process by the allocation_failure_* tests"]
fn oom_child() {
    // Run by hand (or with --include-ignored) it has nothing to do.
    let Ok(case) = std::env::var(OOM_CASE_VAR) else {
        return;
    };
    match case.as_str() {
        "push_triangles" => oom_push_triangles(),
        "update_vertices" => oom_update_vertices(),
        "instantiate" => oom_instantiate(),
        "end_object" => oom_end_object(),
        "end_frame" => oom_end_frame(),
        _ => panic!("unknown case {case}"),
    }
    println!("oom case {case}: done");
}

fn oom_push_triangles() {
    let (xyz, idx) = grid(GRID_N, -20.0);
    let (nv, nt) = ((xyz.len() / 3) as u32, (idx.len() / 3) as u32);
    // Many triangles over three vertices: the vertices fit, the triangles do not; neither
    // may be half appended.
    let many: Vec<u32> = [0u32, 1, 2].repeat(200_000);
    check_no_effect(true, |fx| {
        let c = fx.ctx;
        with_big_allocations_failing(|| {
            expect_fail(
                c,
                RTA_ERROR_OUT_OF_MEMORY,
                "rta_push_triangles(90000 vertices) with allocations failing",
                || unsafe { rta_push_triangles(c, xyz.as_ptr(), nv, idx.as_ptr(), nt) },
            );
            expect_fail(
                c,
                RTA_ERROR_OUT_OF_MEMORY,
                "rta_push_triangles(3 vertices, 200000 triangles) with allocations failing",
                || unsafe { rta_push_triangles(c, T2_XYZ.as_ptr(), 3, many.as_ptr(), 200_000) },
            );
        });
    });
}

fn oom_update_vertices() {
    let (xyz, idx) = grid(GRID_N, -20.0);
    let (moved, _) = grid(GRID_N, -19.0);
    let nv = (xyz.len() / 3) as u32;
    // The grid (id 2) is built and committed by the prep, in both sessions.
    let prep = |fx: &Fixture| {
        let g = build_object(fx.ctx, RTA_MOTION_DEFORMABLE, &xyz, &idx);
        assert_eq!(g, 2);
        instantiate(fx.ctx, g);
        ok(fx.ctx, unsafe { rta_end_frame(fx.ctx) }, "end_frame");
    };
    check_no_effect_after(&prep, false, &|fx| {
        let c = fx.ctx;
        with_big_allocations_failing(|| {
            expect_fail(
                c,
                RTA_ERROR_OUT_OF_MEMORY,
                "rta_update_vertices(grid, 90000 vertices) with allocations failing",
                || unsafe { rta_update_vertices(c, 2, moved.as_ptr(), nv) },
            );
        });
    });
}

fn oom_instantiate() {
    let fx = fixture();
    let c = fx.ctx;
    let before = snapshot(c);
    let sentinel = arm(c);
    let (mut n_ok, mut failure) = (0u32, None);
    with_big_allocations_failing(|| {
        for _ in 0..1_000_000 {
            let mut id = JUNK_ID;
            let s = unsafe { rta_instantiate(c, fx.obj_a, &mut id) };
            if s != RTA_OK {
                failure = Some((s, id, last_error(c)));
                break;
            }
            n_ok += 1;
        }
    });
    let (s, id, msg) = failure.expect("rta_instantiate never failed with allocations failing");
    assert_eq!(
        s, RTA_ERROR_OUT_OF_MEMORY,
        "after {n_ok} instances: {msg:?}"
    );
    assert_readable(&msg, "rta_instantiate out of memory");
    assert_ne!(msg, sentinel);
    assert_eq!(id, JUNK_ID, "out_instance written by a failed instantiate");
    // No id was used up, and the committed frame is as it was.
    assert_eq!(instantiate(c, fx.obj_a), 3 + n_ok);
    assert_same(&before, &snapshot(c), "committed frame");
}

fn oom_end_object() {
    let (xyz, idx) = grid(GRID_N, -20.0);
    let (nv, nt) = ((xyz.len() / 3) as u32, (idx.len() / 3) as u32);
    let fx = fixture();
    let c = fx.ctx;
    let before = snapshot(c);
    let mut id = JUNK_ID;
    unsafe {
        let s = rta_begin_object(c, RTA_ACCEL_BVH, RTA_MOTION_DEFORMABLE, &mut id);
        ok(c, s, "begin");
        let s = rta_push_triangles(c, xyz.as_ptr(), nv, idx.as_ptr(), nt);
        ok(c, s, "push the grid");
    }
    with_big_allocations_failing(|| {
        expect_fail(
            c,
            RTA_ERROR_OUT_OF_MEMORY,
            "rta_end_object(grid) with allocations failing",
            || unsafe { rta_end_object(c) },
        );
    });
    assert_same(&before, &snapshot(c), "committed frame");
    // Nothing changed: the object is still open with all its triangles.
    ok(
        c,
        unsafe { rta_end_object(c) },
        "end_object after the failure",
    );
    // Untransformed (the fixture leaves a rotation current), so that the ray at the grid's
    // (+x, +y) corner finds its last triangle.
    ok(c, unsafe { rta_load_identity(c) }, "load_identity");
    instantiate(c, id);
    ok(c, unsafe { rta_end_frame(c) }, "end_frame");
    let h = trace(c, &[down(7.99, 9.99)])[0];
    assert_eq!((h.object_id, h.prim_id), (id, nt - 1), "{h:?}");
}

fn oom_end_frame() {
    let (xyz, idx) = grid(GRID_N, -20.0);
    let (moved, _) = grid(GRID_N, -19.0);
    let nv = (xyz.len() / 3) as u32;
    let fx = fixture();
    let c = fx.ctx;
    let g = build_object(c, RTA_MOTION_DEFORMABLE, &xyz, &idx);
    // Untransformed (the fixture leaves a rotation current), under everything else.
    ok(c, unsafe { rta_load_identity(c) }, "load_identity");
    instantiate(c, g);
    ok(c, unsafe { rta_end_frame(c) }, "end_frame");
    let s = unsafe { rta_update_vertices(c, g, moved.as_ptr(), nv) };
    ok(c, s, "update the grid");
    let before = snapshot(c);
    with_big_allocations_failing(|| {
        expect_fail(
            c,
            RTA_ERROR_OUT_OF_MEMORY,
            "rta_end_frame(refit of the grid) with allocations failing",
            || unsafe { rta_end_frame(c) },
        );
    });
    assert_same(&before, &snapshot(c), "committed frame");
    // The updates are still pending and apply now.
    ok(
        c,
        unsafe { rta_end_frame(c) },
        "end_frame after the failure",
    );
    let h = trace(c, &[down(7.5, -9.5)])[0];
    assert_eq!((h.object_id, h.t), (g, 29.0), "{h:?}");
    let want = fixture();
    ok(want.ctx, unsafe { rta_end_frame(want.ctx) }, "end_frame");
    let (got, want) = (snapshot(c), snapshot(want.ctx));
    for (i, w) in want.iter().enumerate() {
        if w[7] == fx.obj_b {
            assert_eq!(
                &got[i], w,
                "probe ray {i} on B: its pending update was lost"
            );
        }
    }
}

#[test]
fn allocation_failure_in_push_triangles() {
    run_oom_case("push_triangles");
}

#[test]
fn allocation_failure_in_update_vertices() {
    run_oom_case("update_vertices");
}

#[test]
fn allocation_failure_in_instantiate() {
    run_oom_case("instantiate");
}

// A build that runs out of memory: the 300 x 300 grid's build needs buffers of several MiB
// (the triangle list, primitive bounds, references, nodes), and every one is allocated
// fallibly. Fixed in issue 5; before, rta_end_object aborted (SIGABRT) in
// `Arc<[T]>::from(&[T])` for the triangles, and took the object out of the scene before
// building.
#[test]
fn allocation_failure_in_end_object() {
    run_oom_case("end_object");
}

// An update that runs out of memory: the copy of the grid's 90000 pending vertices, the refit's
// copy of the tree, the frame's instance list and the top level are all allocated fallibly.
// Fixed in issue 5; before, rta_end_frame aborted (SIGABRT) in `Vec::clone` of the pending
// vertices.
#[test]
fn allocation_failure_in_end_frame() {
    run_oom_case("end_frame");
}

// ----- object settings: builder, update strategy, rebuild threshold, statistics ----------------

#[test]
fn bad_build_and_update_enum_values() {
    check_no_effect(true, |fx| {
        let c = fx.ctx;
        // The open object takes a builder; built objects take both.
        for obj in [fx.obj_a, fx.obj_b, fx.open.get()] {
            for v in [5u32, 6, 255, 0x100, 0x8000_0000, u32::MAX] {
                expect_fail(
                    c,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_object_set_build({obj}, {v:#x})"),
                    || unsafe { rta_object_set_build(c, obj, v) },
                );
                if obj != fx.open.get() {
                    expect_fail(
                        c,
                        RTA_ERROR_INVALID_ARGUMENT,
                        &format!("rta_object_set_update({obj}, {v:#x})"),
                        || unsafe { rta_object_set_update(c, obj, v) },
                    );
                }
            }
        }
        // A bad value is reported as such even for an id that does not exist.
        expect_fail(
            c,
            RTA_ERROR_INVALID_ARGUMENT,
            "rta_object_set_build(unknown id, 0xffffffff)",
            || unsafe { rta_object_set_build(c, SENTINEL_OBJECT - 1, u32::MAX) },
        );
    });
}

#[test]
fn object_settings_of_the_open_object() {
    check_no_effect(true, |fx| {
        let c = fx.ctx;
        let id = fx.open.get();
        expect_fail(
            c,
            RTA_ERROR_INVALID_OPERATION,
            "rta_object_set_update(open object)",
            || unsafe { rta_object_set_update(c, id, RTA_UPDATE_REBUILD) },
        );
        expect_fail(
            c,
            RTA_ERROR_INVALID_OPERATION,
            "rta_object_set_rebuild_threshold(open object)",
            || unsafe { rta_object_set_rebuild_threshold(c, id, 2.0) },
        );
        let mut stats = junk_stats();
        expect_fail(
            c,
            RTA_ERROR_INVALID_OPERATION,
            "rta_object_stats(open object)",
            || unsafe { rta_object_stats(c, id, &mut stats) },
        );
        assert!(is_junk_stats(&stats), "stats written by a failed call");
        let mut count = JUNK_COUNT;
        expect_fail(
            c,
            RTA_ERROR_INVALID_OPERATION,
            "rta_object_background_failures(open object)",
            || unsafe { rta_object_background_failures(c, id, &mut count) },
        );
        assert_eq!(count, JUNK_COUNT, "count written by a failed call");
        let mut built = [JUNK_COUNT; 2];
        let [nodes, refs] = &mut built;
        expect_fail(
            c,
            RTA_ERROR_INVALID_OPERATION,
            "rta_object_built_so_far(open object)",
            || unsafe { rta_object_built_so_far(c, id, nodes, refs) },
        );
        assert_eq!(built, [JUNK_COUNT; 2], "counts written by a failed call");
    });
}

#[test]
fn non_finite_or_too_small_rebuild_threshold() {
    check_no_effect(false, |fx| {
        let c = fx.ctx;
        for obj in [fx.obj_a, fx.obj_b] {
            for f in [NAN, INF, -INF, 0.999_999, 0.5, 0.0, -0.0, -1.0, f32::MIN] {
                expect_fail(
                    c,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_object_set_rebuild_threshold({obj}, {f})"),
                    || unsafe { rta_object_set_rebuild_threshold(c, obj, f) },
                );
            }
        }
    });
}

/// Huge (finite) thresholds are valid factors: accepted, and a refit-or-rebuild object with
/// one never rebuilds because of it.
#[test]
fn huge_rebuild_threshold_is_accepted() {
    let fx = fixture();
    let c = fx.ctx;
    let s = unsafe { rta_object_set_update(c, fx.obj_b, RTA_UPDATE_REFIT_OR_REBUILD) };
    ok(c, s, "set_update");
    for f in [1.0f32, 1e30, f32::MAX] {
        let s = unsafe { rta_object_set_rebuild_threshold(c, fx.obj_b, f) };
        ok(c, s, &format!("rta_object_set_rebuild_threshold(B, {f})"));
    }
    ok(c, unsafe { rta_end_frame(c) }, "end_frame");
    trace_all_sane(c, &probe_rays(), "after a huge rebuild threshold");
}

#[test]
fn null_out_stats() {
    check_no_effect(false, |fx| {
        for obj in [fx.obj_a, fx.obj_b] {
            expect_fail_null_ptr(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                "rta_object_stats(obj, NULL)",
                || unsafe { rta_object_stats(fx.ctx, obj, null_mut()) },
            );
            expect_fail_null_ptr(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                "rta_object_background_failures(obj, NULL)",
                || unsafe { rta_object_background_failures(fx.ctx, obj, null_mut()) },
            );
            let mut n = JUNK_COUNT;
            expect_fail_null_ptr(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                "rta_object_built_so_far(obj, &nodes, NULL)",
                || unsafe { rta_object_built_so_far(fx.ctx, obj, &mut n, null_mut()) },
            );
            expect_fail_null_ptr(
                fx.ctx,
                RTA_ERROR_INVALID_ARGUMENT,
                "rta_object_built_so_far(obj, NULL, &refs)",
                || unsafe { rta_object_built_so_far(fx.ctx, obj, null_mut(), &mut n) },
            );
            assert_eq!(n, JUNK_COUNT, "a count written by a failed call");
        }
    });
}

/// Lazy builds are for engines that have them (the kd-tree), and take 0 or 1.
#[test]
fn lazy_build_of_an_engine_without_it_or_not_a_flag() {
    check_no_effect(false, |fx| {
        for obj in [fx.obj_a, fx.obj_b] {
            let s = unsafe { rta_object_set_lazy_build(fx.ctx, obj, 1) };
            assert_eq!(s, RTA_ERROR_INVALID_ARGUMENT);
            let msg = last_error(fx.ctx);
            assert!(msg.contains("RTA_ACCEL_KDTREE"), "{msg}");
            for v in [2, 255, u32::MAX] {
                expect_fail(
                    fx.ctx,
                    RTA_ERROR_INVALID_ARGUMENT,
                    &format!("rta_object_set_lazy_build(obj, {v})"),
                    || unsafe { rta_object_set_lazy_build(fx.ctx, obj, v) },
                );
            }
        }
    });
}

/// Update strategies make no sense for a static object, which is never updated: all but the
/// default are refused, and nothing changes.
#[test]
fn update_strategy_of_a_static_object_is_refused() {
    check_no_effect(false, |fx| {
        let c = fx.ctx;
        // A static object is never updated: only the default is accepted.
        for u in [RTA_UPDATE_REFIT, RTA_UPDATE_ASYNC_REBUILD] {
            let msg = expect_fail(
                c,
                RTA_ERROR_INVALID_ARGUMENT,
                "set_update(static A)",
                || unsafe { rta_object_set_update(c, fx.obj_a, u) },
            );
            assert!(msg.contains("static"), "{msg}");
        }
        ok(
            c,
            unsafe { rta_object_set_update(c, fx.obj_a, RTA_UPDATE_DEFAULT) },
            "set_update(A, default)",
        );
        ok(
            c,
            unsafe { rta_object_set_rebuild_threshold(c, fx.obj_a, 3.0) },
            "set_rebuild_threshold(A)",
        );
        let mut st = junk_stats();
        ok(
            c,
            unsafe { rta_object_stats(c, fx.obj_a, &mut st) },
            "stats(A)",
        );
        assert_eq!(st.update, RTA_UPDATE_DEFAULT, "static object's update");
        expect_fail(
            c,
            RTA_ERROR_INVALID_OPERATION,
            "rta_update_vertices(static A) after set_update",
            || unsafe { rta_update_vertices(c, fx.obj_a, QUAD_XYZ.as_ptr(), 4) },
        );
    });
}

#[test]
fn stats_written_at_an_odd_address() {
    let fx = fixture();
    let c = fx.ctx;
    let mut want = junk_stats();
    ok(
        c,
        unsafe { rta_object_stats(c, fx.obj_b, &mut want) },
        "stats",
    );
    let mut buf = vec![0u8; size_of::<RtaObjectStats>() + 16];
    let base = buf.as_ptr() as usize;
    let off = (8 - base % 8) % 8 + 1;
    let p = unsafe { buf.as_mut_ptr().add(off) } as *mut RtaObjectStats;
    ok(
        c,
        unsafe { rta_object_stats(c, fx.obj_b, p) },
        "stats, odd address",
    );
    let got = unsafe { p.read_unaligned() };
    assert_eq!(
        (got.accel, got.build, got.update, got.triangles),
        (want.accel, want.build, want.update, want.triangles)
    );
    assert_eq!(got.memory_bytes, want.memory_bytes);
    assert_eq!(got.sah_cost.to_bits(), want.sah_cost.to_bits());
}

// ----- single rays and packets on box faces and at huge distances ------------------------------

/// Rays that touch a box are never culled by it: rta_trace, rta_trace_packet, rta_occluded and
/// rta_occluded_packet (also with `RTA_TRACE_COHERENT`) find the hit at the expected `t`, and
/// the answer does not depend on the sign of a zero direction component. The quad (-1,-1,0),
/// (1,-1,0), (1,1,0), (-1,1,0), with these rays, all straight along z:
/// - on each face of its box, with +0.0 and -0.0 in the other two components (e.g. from
///   (1, 0.3, 10)): a slab test with the huge stand-in reciprocal of a zero component would
///   give the slab [-x, 0] or [0, x] by the sign of the zero and cull one of them, so such axes
///   are decided by containment of the origin (`RayPre::parallel`);
/// - translated by (1e30, 0, 0) and by (f32::MAX, 0, 0), whose world box rounding made zero
///   wide, from (1e30, 0.5, 10) (or f32::MAX): exactly on the box, at t = 10;
/// - scaled by (1e19, 1, 1), from (0, 0.5, -1e30), at t = 1e30: with a finite stand-in
///   reciprocal, the slab of a zero component would end at the origin's offset from the box
///   face times that reciprocal, which a hit this far away can exceed.
#[test]
fn rays_touching_a_box_are_never_culled() {
    let mut failures = Vec::new();
    let mut check = |what: &str, place: &dyn Fn(*mut RtaContext), rays: &[(RtaRay, f32)]| {
        let ctx = rta_context_new(1);
        assert!(!ctx.is_null());
        let quad = build_object(ctx, RTA_MOTION_STATIC, &QUAD_XYZ, &QUAD_IDX);
        unsafe { ok(ctx, rta_load_identity(ctx), "load_identity") };
        place(ctx);
        instantiate(ctx, quad);
        ok(ctx, unsafe { rta_end_frame(ctx) }, "end_frame");
        let only: Vec<RtaRay> = rays.iter().map(|r| r.0).collect();
        let t = trace_all(ctx, &only, what);
        for (i, (r, want)) in rays.iter().enumerate() {
            let (s, p) = (&t.hits[i], &t.packet_hits[i]);
            if s.t != *want || p.t != *want {
                failures.push(format!(
                    "{what}, ray {r:?}: want t = {want}; rta_trace t = {}, rta_trace_packet t = {}",
                    s.t, p.t
                ));
            }
        }
        unsafe { rta_context_free(ctx) };
    };
    // On each face of the quad's box, with +0.0 and -0.0 in the other two components.
    let on_faces: Vec<(RtaRay, f32)> = [(0.3, 1.0), (1.0, 0.3), (0.3, -1.0), (-1.0, 0.3)]
        .iter()
        .flat_map(|&(x, y)| [0.0f32, -0.0].map(|z0| (ray([x, y, 10.0], [z0, z0, -1.0]), 10.0)))
        .collect();
    check("quad, rays on its box faces", &|_| {}, &on_faces);
    for x in [1e30f32, f32::MAX] {
        check(
            &format!("quad translated by ({x:e}, 0, 0)"),
            &|c| ok(c, unsafe { rta_translate(c, x, 0.0, 0.0) }, "translate"),
            &[(ray([x, 0.5, 10.0], [0.0, 0.0, -1.0]), 10.0)],
        );
    }
    check(
        "quad scaled by (1e19, 1, 1)",
        &|c| ok(c, unsafe { rta_scale(c, 1e19, 1.0, 1.0) }, "scale"),
        &[(ray([0.0, 0.5, -1e30], [0.0, 0.0, 1.0]), 1e30)],
    );
    assert!(
        failures.is_empty(),
        "rays that touch the geometry missed:\n  {}",
        failures.join("\n  ")
    );
}
