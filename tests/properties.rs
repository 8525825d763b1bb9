//! Property tests of the C API, called exactly as C calls it (`rtanim::ffi::rta_*`).
//!
//! 1. Model-based (`model_based_call_sequences`): random sequences of C calls (objects begun,
//!    pushed and ended with valid and invalid data, vertex updates of the right and wrong size
//!    on static, deformable and dynamic objects, deletions, builders and update strategies,
//!    instances, transforms valid, singular and non-finite, the matrix stack including pops of
//!    an empty one, frames committed inside an object or not, ids never issued, deleted or
//!    still open) run against the library and against a small Rust model of the scene. The
//!    model predicts every call's status exactly (where two faults coincide, either status).
//!    After every call that is not a successful `rta_end_frame`, the committed frame must trace
//!    bit for bit as it did right after the last commit (a failed call changes nothing, and
//!    edits take effect only at `rta_end_frame`); after every commit, the frame must agree
//!    with a double-precision brute force over the model's world-space triangles, through
//!    `rta_trace`, `rta_trace_packet`, `rta_occluded` and `rta_occluded_packet`.
//! 2. Random meshes (`random_meshes_agree_with_brute_force`, `updated_meshes_...`): lattice and
//!    continuous triangle soups, height fields, flat grids, with zero-area and coincident
//!    triangles, instanced once or twice, every builder, refitted or rebuilt after vertex
//!    updates (including a collapse to one point), against random rays (axis-parallel ones
//!    with `+0.0`/`-0.0` components, cut intervals, origins on lattice planes, rays through
//!    mesh vertices and edges) and the same brute force; watertightness through the interior
//!    vertices and edges of grids.
//!
//! Comparisons use the tolerance rules of tests/common (see [`Class`] for the rays where
//! rounding legitimately decides). Random meshes include zero-area triangles with three
//! distinct collinear corners, and random rays have intervals that start before the origin
//! (down to `tnear = -inf`) or lie wholly behind it.
//!
//! Case counts are modest (the file runs in a few seconds); `PROPTEST_CASES` overrides them for
//! longer runs.

mod common;

use std::collections::BTreeMap;

use common::Rng;
use common::*;
use proptest::collection::vec;
use proptest::prelude::*;
use rtanim::ffi::RtaStatus::{self, *};
use rtanim::ffi::*;

fn config(default_cases: u32) -> ProptestConfig {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default_cases);
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

// ----- double-precision 3x4 matrices (the model's) ------------------------------------------

type M64 = [f64; 12];
const ID64: M64 = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0];

fn m64(m: &[f32; 12]) -> M64 {
    let mut r = [0.0; 12];
    for (a, b) in r.iter_mut().zip(m) {
        *a = *b as f64;
    }
    r
}

/// `a * b` for affine 3x4 row-major matrices.
fn mul(a: &M64, b: &M64) -> M64 {
    let mut r = [0.0; 12];
    for i in 0..3 {
        for j in 0..4 {
            let mut s = if j == 3 { a[4 * i + 3] } else { 0.0 };
            for k in 0..3 {
                s += a[4 * i + k] * b[4 * k + j];
            }
            r[4 * i + j] = s;
        }
    }
    r
}

fn xf(m: &M64, p: [f32; 3]) -> [f64; 3] {
    let q = [p[0] as f64, p[1] as f64, p[2] as f64];
    let r = |i: usize| m[4 * i] * q[0] + m[4 * i + 1] * q[1] + m[4 * i + 2] * q[2] + m[4 * i + 3];
    [r(0), r(1), r(2)]
}

fn det3(m: &M64) -> f64 {
    m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8])
        + m[2] * (m[4] * m[9] - m[5] * m[8])
}

fn translation64(t: [f32; 3]) -> M64 {
    let mut m = ID64;
    m[3] = t[0] as f64;
    m[7] = t[1] as f64;
    m[11] = t[2] as f64;
    m
}

fn scale64(s: [f32; 3]) -> M64 {
    let mut m = ID64;
    m[0] = s[0] as f64;
    m[5] = s[1] as f64;
    m[10] = s[2] as f64;
    m
}

/// Rotation by `deg` degrees about `axis` (normalized here), counter-clockwise looking down
/// the axis, as glRotate.
fn rotation64(deg: f32, axis: [f32; 3]) -> M64 {
    let a = [axis[0] as f64, axis[1] as f64, axis[2] as f64];
    let l = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    let (x, y, z) = (a[0] / l, a[1] / l, a[2] / l);
    let (s, c) = (deg as f64).to_radians().sin_cos();
    let k = 1.0 - c;
    [
        c + x * x * k,
        x * y * k - z * s,
        x * z * k + y * s,
        0.0,
        y * x * k + z * s,
        c + y * y * k,
        y * z * k - x * s,
        0.0,
        z * x * k - y * s,
        z * y * k + x * s,
        c + z * z * k,
        0.0,
    ]
}

/// An upper bound on the condition number of the linear part (Frobenius norms of it and of
/// its inverse).
fn condition(m: &M64) -> f64 {
    let d = det3(m);
    if d == 0.0 {
        return f64::INFINITY;
    }
    let a = |i: usize, j: usize| m[4 * i + j];
    let mut inv = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            let (r0, r1) = ((j + 1) % 3, (j + 2) % 3);
            let (c0, c1) = ((i + 1) % 3, (i + 2) % 3);
            inv[3 * i + j] = (a(r0, c0) * a(r1, c1) - a(r0, c1) * a(r1, c0)) / d;
        }
    }
    let f = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let lin: Vec<f64> = (0..3).flat_map(|i| (0..3).map(move |j| a(i, j))).collect();
    f(&lin) * f(&inv)
}

/// Whether the library should accept a matrix as a transform. The library judges singularity
/// in single precision (determinant relative to the column lengths, and a finite inverse), so
/// matrices close to its threshold may go either way: `Unsure` accepts both answers, and the
/// model then follows what the library did.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Usable {
    Yes,
    No,
    Unsure,
}

fn usable(m: &M64) -> Usable {
    if m.iter().any(|x| !x.is_finite()) {
        return Usable::No;
    }
    if m.iter().any(|x| x.abs() > 1e18) {
        return Usable::Unsure;
    }
    let col = |j: usize| (m[j] * m[j] + m[4 + j] * m[4 + j] + m[8 + j] * m[8 + j]).sqrt();
    let norms = col(0) * col(1) * col(2);
    if norms == 0.0 {
        return Usable::No;
    }
    let r = det3(m).abs() / norms;
    if r < 1e-8 {
        Usable::No
    } else if r < 1e-4 || !(1e-18..=1e18).contains(&norms) {
        Usable::Unsure
    } else {
        Usable::Yes
    }
}

fn usable_statuses(u: Usable) -> Vec<RtaStatus> {
    match u {
        Usable::Yes => vec![RTA_OK],
        Usable::No => vec![RTA_ERROR_INVALID_ARGUMENT],
        Usable::Unsure => vec![RTA_OK, RTA_ERROR_INVALID_ARGUMENT],
    }
}

/// A rotation about `axis` by `deg`, scaled per axis by `s`, then translated by `t`; in f32.
fn placement(axis: [f32; 3], deg: f32, s: [f32; 3], t: [f32; 3]) -> [f32; 12] {
    let r = rotation64(deg, axis);
    let mut m = [0.0f32; 12];
    for i in 0..3 {
        for j in 0..3 {
            m[4 * i + j] = (r[4 * i + j] * s[j] as f64) as f32;
        }
        m[4 * i + 3] = t[i];
    }
    m
}

// ----- geometry helpers -----------------------------------------------------------------------

/// Exactly zero area in object space (double precision; exact for lattice coordinates).
fn degenerate(v: [[f32; 3]; 3]) -> bool {
    let d = |a: [f32; 3], b: [f32; 3]| {
        [
            b[0] as f64 - a[0] as f64,
            b[1] as f64 - a[1] as f64,
            b[2] as f64 - a[2] as f64,
        ]
    };
    let (e1, e2) = (d(v[0], v[1]), d(v[0], v[2]));
    let n = [
        e1[1] * e2[2] - e1[2] * e2[1],
        e1[2] * e2[0] - e1[0] * e2[2],
        e1[0] * e2[1] - e1[1] * e2[0],
    ];
    n == [0.0; 3]
}

/// Twice the area over the longest edge squared: 0 for degenerate, about 0.87 at best.
fn shape_quality64(v: [[f64; 3]; 3]) -> f64 {
    let d = |a: [f64; 3], b: [f64; 3]| [0, 1, 2].map(|k| b[k] - a[k]);
    let (e1, e2, e3) = (d(v[0], v[1]), d(v[0], v[2]), d(v[1], v[2]));
    let n = [
        e1[1] * e2[2] - e1[2] * e2[1],
        e1[2] * e2[0] - e1[0] * e2[2],
        e1[0] * e2[1] - e1[1] * e2[0],
    ];
    let l2 = |e: [f64; 3]| e[0] * e[0] + e[1] * e[1] + e[2] * e[2];
    let longest = l2(e1).max(l2(e2)).max(l2(e3));
    if longest == 0.0 {
        0.0
    } else {
        l2(n).sqrt() / longest
    }
}

/// Reference triangles of one instance of a mesh; zero-area triangles are left out, since the
/// library never hits them (a hit on one then fails the comparison).
fn ref_tris(verts: &[[f32; 3]], tris: &[[u32; 3]], m: &M64, inst: u32, out: &mut Vec<RefTri>) {
    for (p, t) in tris.iter().enumerate() {
        let v = [
            verts[t[0] as usize],
            verts[t[1] as usize],
            verts[t[2] as usize],
        ];
        if !degenerate(v) {
            out.push(([xf(m, v[0]), xf(m, v[1]), xf(m, v[2])], p as u32, inst));
        }
    }
}

fn world_bounds(tris: &[RefTri]) -> Option<([f32; 3], [f32; 3])> {
    if tris.is_empty() {
        return None;
    }
    let pts: Vec<[f32; 3]> = tris
        .iter()
        .flat_map(|t| t.0.iter().map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]))
        .collect();
    Some(bounds(&pts))
}

/// No NaN anywhere; hits inside their interval with finite fields; misses well-formed.
fn assert_well_formed(label: &str, rays: &[RtaRay], hits: &[RtaHit]) {
    for (i, (r, h)) in rays.iter().zip(hits).enumerate() {
        let f = [h.t, h.u, h.v, h.ng_x, h.ng_y, h.ng_z];
        assert!(
            f.iter().all(|x| !x.is_nan()),
            "{label}: ray {i} {r:?}: NaN in hit {h:?}"
        );
        if h.instance_id != RTA_INVALID_ID {
            assert!(
                f.iter().all(|x| x.is_finite()),
                "{label}: ray {i} {r:?}: non-finite field in hit {h:?}"
            );
            assert!(
                h.t > r.tnear && h.t < r.tfar,
                "{label}: ray {i} {r:?}: hit t={} outside ({}, {})",
                h.t,
                r.tnear,
                r.tfar
            );
            assert!(h.prim_id != RTA_INVALID_ID && h.object_id != RTA_INVALID_ID);
        } else {
            assert!(
                h.t == f32::INFINITY
                    && h.prim_id == RTA_INVALID_ID
                    && h.object_id == RTA_INVALID_ID,
                "{label}: ray {i}: malformed miss {h:?}"
            );
        }
    }
}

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

/// Packets must give the same closest distance as single rays, bit for bit (README: each ray of
/// a packet is traced as a single ray would be, and exact ties go to the lowest instance); the
/// primitive may differ only where distances tie exactly. This holds for every ray, those
/// aimed exactly at mesh vertices included (through the corner of a transformed instance, say).
fn assert_packets_match(label: &str, rays: &[RtaRay], single: &[RtaHit], packed: &[RtaHit]) {
    for (i, ((r, s), p)) in rays.iter().zip(single).zip(packed).enumerate() {
        assert_eq!(
            s.t.to_bits(),
            p.t.to_bits(),
            "{label}: ray {i} {r:?}: packet t {} vs single t {} ({p:?} vs {s:?})",
            p.t,
            s.t
        );
        assert!(
            s.instance_id == p.instance_id && (s.prim_id == p.prim_id || s.t == p.t),
            "{label}: ray {i} {r:?}: packet {p:?} vs single {s:?}"
        );
    }
}

/// How a ray is compared with the brute force.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Class {
    /// With `compare` / `compare_occlusion`, all such rays together (so under their 0.1% cap
    /// on near-edge disagreements, which assumes rays that meet edges only by chance).
    Plain,
    /// Aimed exactly at a mesh vertex or edge: compared one by one.
    Exact,
    /// Some triangle meets the ray within rounding of `tnear` or `tfar` (an origin exactly on a
    /// surface, say), its closest distance is ill-conditioned (see [`imprecise`]), or a
    /// triangle near it is so ill-conditioned that `compare`'s capped tolerance does not cover
    /// it (`beyond_tolerance_cap`: the soups a few ulps of the coordinates across): rounding
    /// decides, in the library as in the reference, so only well-formedness is checked.
    Boundary,
}

/// Whether a reference triangle meets `r` within rounding of either end of its interval, or
/// so close to the origin that single precision cannot give its distance to the relative
/// 1e-4 that `compare` asks for (the distance's absolute error is a few ulps of the
/// coordinates).
fn at_interval_end(tris: &[RefTri], r: &RtaRay) -> bool {
    let dl = (r.dir_x * r.dir_x + r.dir_y * r.dir_y + r.dir_z * r.dir_z).sqrt();
    let ol = r.org_x.abs().max(r.org_y.abs()).max(r.org_z.abs());
    if !(dl > 0.0 && dl.is_finite()) {
        return false;
    }
    let meets = |lo: f32, hi: f32| {
        let mut q = *r;
        q.tnear = lo;
        q.tfar = hi;
        brute_closest_with(tris, &q, EDGE).is_some()
    };
    let tol = 1e-5 * (1.0 + ol) / dl;
    let near =
        |t: f32| t.is_finite() && meets(t - tol * (1.0 + t.abs()), t + tol * (1.0 + t.abs()));
    let origin = 1e-2 * (1.0 + ol) / dl;
    near(r.tnear) || near(r.tfar) || meets(-origin, origin)
}

/// Whether single precision cannot be expected to give the reference's closest distance to
/// the relative 1e-4 that `compare` asks for: the distance's absolute error is a few ulps of
/// the coordinates divided by |cos| between the ray and the triangle's normal, so hits that
/// graze their triangle (|cos| < 0.01), or whose distance from the origin times |cos| is below
/// 2% of the coordinates' magnitude, are left to the well-formedness checks.
fn imprecise(tris: &[RefTri], r: &RtaRay) -> bool {
    // The closest hit, and the closest within the near-edge allowance (which may be another).
    [0.0, EDGE].iter().any(|&slack| {
        let Some((w, inst)) = brute_closest_with(tris, r, slack) else {
            return false;
        };
        let t = tris
            .iter()
            .find(|t| t.1 == w.prim && t.2 == inst)
            .unwrap()
            .0;
        let e1 = [0, 1, 2].map(|k| t[1][k] - t[0][k]);
        let e2 = [0, 1, 2].map(|k| t[2][k] - t[0][k]);
        let n = [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ];
        let d = [r.dir_x as f64, r.dir_y as f64, r.dir_z as f64];
        let dot = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
        let nl = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        let dl = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let cos = (dot / (nl * dl)).abs();
        let scale = 1.0
            + [r.org_x, r.org_y, r.org_z]
                .iter()
                .fold(0.0f64, |m, &x| m.max(x.abs() as f64));
        cos < 0.01 || w.t.abs() * dl * cos < 0.02 * scale
    })
}

fn classify(tris: &[RefTri], rays: &[RtaRay], exact_edge: &[bool]) -> Vec<Class> {
    rays.iter()
        .enumerate()
        .map(|(i, r)| {
            if at_interval_end(tris, r) || imprecise(tris, r) || beyond_tolerance_cap(tris, r) {
                Class::Boundary
            } else if exact_edge.get(i).copied().unwrap_or(false) {
                Class::Exact
            } else {
                Class::Plain
            }
        })
        .collect()
}

/// `compare` by class.
fn compare_classes(
    label: &str,
    tris: &[RefTri],
    rays: &[RtaRay],
    hits: &[RtaHit],
    class: &[Class],
) {
    let (mut pr, mut ph) = (Vec::new(), Vec::new());
    for (i, (r, h)) in rays.iter().zip(hits).enumerate() {
        match class[i] {
            Class::Plain => {
                pr.push(*r);
                ph.push(*h);
            }
            Class::Exact => {
                compare(
                    &format!("{label}, ray {i} through a vertex or edge"),
                    tris,
                    std::slice::from_ref(r),
                    std::slice::from_ref(h),
                );
            }
            Class::Boundary => {}
        }
    }
    compare(label, tris, &pr, &ph);
}

/// `compare_occlusion` by class.
fn compare_occlusion_classes(
    label: &str,
    tris: &[RefTri],
    rays: &[RtaRay],
    occ: &[u8],
    class: &[Class],
) {
    let (mut pr, mut po) = (Vec::new(), Vec::new());
    for (i, (r, &o)) in rays.iter().zip(occ).enumerate() {
        assert!(o <= 1, "{label}: ray {i} occlusion value {o}");
        match class[i] {
            Class::Plain => {
                pr.push(*r);
                po.push(o);
            }
            Class::Exact => {
                compare_occlusion(
                    &format!("{label}, ray {i} through a vertex or edge"),
                    tris,
                    std::slice::from_ref(r),
                    &[o],
                );
            }
            Class::Boundary => {}
        }
    }
    compare_occlusion(label, tris, &pr, &po);
}

/// Traces `rays` every way the API offers and checks all answers against the brute force over
/// `tris` (see [`Class`]; `exact_edge` marks rays aimed exactly at mesh vertices or edges).
/// Returns the single-ray hits.
fn check_against_reference(
    label: &str,
    ctx: &Ctx,
    tris: &[RefTri],
    rays: &[RtaRay],
    exact_edge: &[bool],
) -> Vec<RtaHit> {
    let class = classify(tris, rays, exact_edge);
    let single = ctx.trace(rays);
    assert_well_formed(&format!("{label}: rta_trace"), rays, &single);
    compare_classes(&format!("{label}: rta_trace"), tris, rays, &single, &class);
    for size in [rays.len().clamp(1, RTA_PACKET_MAX), 7] {
        let what = format!("{label}: rta_trace_packet x{size}");
        let packed = ctx.trace_packets(rays, size);
        assert_well_formed(&what, rays, &packed);
        compare_classes(&what, tris, rays, &packed, &class);
        assert_packets_match(&what, rays, &single, &packed);
    }
    // Shadow rays: the same rays, and the same cut before or after their closest hit (each set
    // compared on its own, so that one near-edge ray does not count twice).
    let mut cut = Vec::new();
    let mut cut_exact = Vec::new();
    for (i, (r, h)) in rays.iter().zip(&single).enumerate() {
        if h.t.is_finite() {
            let mut c = *r;
            c.tfar = h.t * [0.5, 0.9, 1.1, 2.0][i % 4];
            cut.push(c);
            cut_exact.push(class[i] == Class::Exact);
        }
    }
    let cut_class = classify(tris, &cut, &cut_exact);
    for (set, cls, name) in [(rays, &class, "rays"), (&cut[..], &cut_class, "cut rays")] {
        if set.is_empty() {
            continue;
        }
        let occ = ctx.occluded(set);
        compare_occlusion_classes(
            &format!("{label}: rta_occluded, {name}"),
            tris,
            set,
            &occ,
            cls,
        );
        for size in [set.len().clamp(1, RTA_PACKET_MAX), 5] {
            let what = format!("{label}: rta_occluded_packet x{size}, {name}");
            let occ_p = ctx.occluded_packets(set, size);
            compare_occlusion_classes(&what, tris, set, &occ_p, cls);
            // The same answers as single rays.
            for (i, r) in set.iter().enumerate() {
                assert_eq!(
                    occ[i], occ_p[i],
                    "{what}: ray {i} {r:?} differs from rta_occluded"
                );
            }
        }
        if name == "rays" {
            // Occlusion agrees with closest hit on the uncut rays.
            for (i, h) in single.iter().enumerate() {
                assert_eq!(
                    occ[i] == 1,
                    h.instance_id != RTA_INVALID_ID,
                    "{label}: ray {i} {:?}: rta_occluded {} but rta_trace {h:?}",
                    rays[i],
                    occ[i]
                );
            }
        }
    }
    single
}

// ----- part 1: the model -----------------------------------------------------------------------

#[derive(Clone, Debug)]
struct MObj {
    motion: u32,
    /// The engine asked for (`RTA_ACCEL_*`; AUTO is the BVH).
    accel: u32,
    verts: Vec<[f32; 3]>,
    tris: Vec<[u32; 3]>,
}

#[derive(Default)]
struct Model {
    /// Built, live objects by id (vertices as last given: pending updates are applied here at
    /// once, since the committed frame is a separate snapshot).
    objects: BTreeMap<u32, MObj>,
    open: Option<(u32, MObj)>,
    /// Every object id ever issued, in order (deleted and open ones included).
    issued_objects: Vec<u32>,
    /// Live instances: object and object-to-world matrix.
    instances: BTreeMap<u32, (u32, M64)>,
    issued_instances: Vec<u32>,
    current: M64,
    stack: Vec<M64>,
    /// The committed frame: world triangles, and the object of each instance.
    committed: Vec<RefTri>,
    committed_obj: BTreeMap<u32, u32>,
}

/// An id argument: one issued before (counted from the latest, modulo their number), the k-th
/// issued (counted from the first; for scripted sequences), or one never issued.
#[derive(Clone, Debug)]
enum Sel {
    Issued(usize),
    First(usize),
    Raw(u32),
}

#[derive(Clone, Debug)]
struct Soup {
    verts: Vec<[f32; 3]>,
    tris: Vec<[u32; 3]>,
}

#[derive(Clone, Debug)]
enum Flaw {
    None,
    IndexPast {
        tri: usize,
        corner: usize,
        past: u32,
    },
    IndexMax {
        tri: usize,
        corner: usize,
    },
    NonFinite {
        vert: usize,
        coord: usize,
        val: f32,
    },
}

#[derive(Clone, Debug)]
enum Upd {
    /// New positions for some vertices, the rest unchanged.
    Move {
        seed: u64,
    },
    TooMany,
    TooFew,
    NonFinite {
        seed: u64,
        vert: usize,
        val: f32,
    },
}

#[derive(Clone, Debug)]
enum Op {
    Begin {
        accel: u32,
        motion: u32,
    },
    Push {
        soup: Soup,
        flaw: Flaw,
    },
    End,
    /// Begin, push, end: three calls, each checked as its own op.
    Build {
        accel: u32,
        motion: u32,
        soup: Soup,
    },
    Update {
        obj: Sel,
        upd: Upd,
    },
    Delete {
        obj: Sel,
    },
    /// `rta_object_set_build`, `rta_object_set_update`, `rta_object_set_rebuild_threshold`:
    /// they change how the structure is made, never what is hit.
    SetBuild {
        obj: Sel,
        build: u32,
    },
    SetUpdate {
        obj: Sel,
        update: u32,
    },
    SetThreshold {
        obj: Sel,
        factor: f32,
    },
    Instantiate {
        obj: Sel,
    },
    SetTransform {
        inst: Sel,
        m: [f32; 12],
    },
    Remove {
        inst: Sel,
    },
    LoadIdentity,
    LoadMatrix([f32; 12]),
    MultMatrix([f32; 12]),
    Translate([f32; 3]),
    Rotate(f32, [f32; 3]),
    Scale([f32; 3]),
    PushMatrix,
    PopMatrix,
    EndFrame,
}

struct Harness {
    ctx: Ctx,
    m: Model,
    seed: u64,
    frames: u64,
    /// Rays of the last commit and their results then (hit bits and occlusion).
    rays: Vec<RtaRay>,
    snap: Vec<[u32; 10]>,
}

const JUNK: u32 = 0x5a5a_5a5a;

fn lattice_point(rng: &mut Rng) -> [f32; 3] {
    let mut c = || ((rng.u64() % 33) as i32 - 16) as f32 / 8.0;
    [c(), c(), c()]
}

impl Harness {
    fn new(seed: u64) -> Self {
        let mut h = Harness {
            ctx: Ctx::new(1),
            m: Model {
                current: ID64,
                ..Default::default()
            },
            seed,
            frames: 0,
            rays: Vec::new(),
            snap: Vec::new(),
        };
        // The initial (empty) frame.
        h.rays = h.frame_rays();
        h.snap = h.snapshot();
        for s in &h.snap {
            assert_eq!(
                s[8], RTA_INVALID_ID,
                "the empty initial frame hit something"
            );
        }
        h
    }

    fn obj_id(&self, s: &Sel) -> u32 {
        match s {
            Sel::Issued(k) if !self.m.issued_objects.is_empty() => {
                let n = self.m.issued_objects.len();
                self.m.issued_objects[n - 1 - k % n]
            }
            Sel::First(k) => self.m.issued_objects.get(*k).copied().unwrap_or(1_000_000),
            Sel::Issued(_) => 1_000_000,
            Sel::Raw(x) => *x,
        }
    }

    fn inst_id(&self, s: &Sel) -> u32 {
        match s {
            Sel::Issued(k) if !self.m.issued_instances.is_empty() => {
                let n = self.m.issued_instances.len();
                self.m.issued_instances[n - 1 - k % n]
            }
            Sel::First(k) => self
                .m
                .issued_instances
                .get(*k)
                .copied()
                .unwrap_or(1_000_000),
            Sel::Issued(_) => 1_000_000,
            Sel::Raw(x) => *x,
        }
    }

    /// Status the library must give for an object id argument (before anything else).
    fn obj_status(&self, id: u32) -> RtaStatus {
        if self.m.open.as_ref().is_some_and(|o| o.0 == id) {
            RTA_ERROR_INVALID_OPERATION
        } else if self.m.objects.contains_key(&id) {
            RTA_OK
        } else {
            RTA_ERROR_UNKNOWN_ID
        }
    }

    /// Checks a call's status against the allowed ones (any of `errs`; OK when empty).
    fn check_status(&self, what: &str, got: RtaStatus, errs: &[RtaStatus]) {
        let ok = if errs.is_empty() {
            got == RTA_OK
        } else {
            errs.contains(&got)
        };
        let msg = last_error(self.ctx.0);
        assert!(
            ok,
            "{what}: status {got:?}, model expects {:?} (rta_last_error: {msg:?})",
            if errs.is_empty() { &[RTA_OK][..] } else { errs }
        );
        if got != RTA_OK {
            assert!(
                !msg.trim().is_empty(),
                "{what}: failed with {got:?} but rta_last_error is empty"
            );
        }
    }

    fn new_id(&self, what: &str, id: u32, issued: &[u32]) {
        assert!(
            id != RTA_INVALID_ID && id != JUNK,
            "{what}: returned id {id:#x}"
        );
        assert!(!issued.contains(&id), "{what}: id {id} was issued before");
        assert!(
            id < 1_000_000,
            "{what}: id {id} collides with the test's unknown ids"
        );
    }

    fn matrix_op(
        &mut self,
        what: &str,
        pre_errs: Vec<RtaStatus>,
        factor: Option<M64>,
        call: impl FnOnce(*mut RtaContext) -> RtaStatus,
    ) {
        // `factor` is what the current matrix is post-multiplied by (None: the op fails first).
        let (errs, next) = match (pre_errs.is_empty(), factor) {
            (true, Some(f)) => {
                let p = mul(&self.m.current, &f);
                let u = usable(&p);
                (
                    if u == Usable::Yes {
                        vec![]
                    } else {
                        usable_statuses(u)
                    },
                    Some(p),
                )
            }
            _ => (pre_errs, None),
        };
        let s = call(self.ctx.0);
        self.check_status(what, s, &errs);
        if s == RTA_OK {
            self.m.current = next.expect("OK only when the model has a product");
        }
    }

    /// Runs one op (a `Build` runs three), checks statuses and the committed frame.
    fn step(&mut self, op: &Op, at: usize) {
        if let Op::Build {
            accel,
            motion,
            soup,
        } = op
        {
            self.step(
                &Op::Begin {
                    accel: *accel,
                    motion: *motion,
                },
                at,
            );
            self.step(
                &Op::Push {
                    soup: soup.clone(),
                    flaw: Flaw::None,
                },
                at,
            );
            self.step(&Op::End, at);
            return;
        }
        let what = format!("op {at} {op:?}");
        let c = self.ctx.0;
        let mut committed = false;
        match op {
            Op::Build { .. } => unreachable!(),
            Op::Begin { accel, motion } => {
                let mut errs = vec![];
                if *accel > RTA_ACCEL_GRID || *motion > RTA_MOTION_DYNAMIC {
                    errs.push(RTA_ERROR_INVALID_ARGUMENT);
                }
                if self.m.open.is_some() {
                    errs.push(RTA_ERROR_INVALID_OPERATION);
                }
                let mut id = JUNK;
                let s = unsafe { rta_begin_object(c, *accel, *motion, &mut id) };
                self.check_status(&what, s, &errs);
                if s == RTA_OK {
                    self.new_id(&what, id, &self.m.issued_objects);
                    self.m.issued_objects.push(id);
                    self.m.open = Some((
                        id,
                        MObj {
                            motion: *motion,
                            accel: *accel,
                            verts: vec![],
                            tris: vec![],
                        },
                    ));
                }
            }
            Op::Push { soup, flaw } => {
                let mut xyz: Vec<f32> = soup.verts.iter().flatten().copied().collect();
                let mut idx: Vec<u32> = soup.tris.iter().flatten().copied().collect();
                let (nv, nt) = (soup.verts.len(), soup.tris.len());
                let flawed = match *flaw {
                    Flaw::None => false,
                    Flaw::IndexPast { tri, corner, past } if nt > 0 => {
                        idx[3 * (tri % nt) + corner] = nv as u32 + past;
                        true
                    }
                    Flaw::IndexMax { tri, corner } if nt > 0 => {
                        idx[3 * (tri % nt) + corner] = u32::MAX;
                        true
                    }
                    Flaw::NonFinite { vert, coord, val } if nv > 0 => {
                        xyz[3 * (vert % nv) + coord] = val;
                        true
                    }
                    _ => false,
                };
                let mut errs = vec![];
                if self.m.open.is_none() {
                    errs.push(RTA_ERROR_INVALID_OPERATION);
                }
                if flawed {
                    errs.push(RTA_ERROR_INVALID_ARGUMENT);
                }
                let s = unsafe {
                    rta_push_triangles(c, xyz.as_ptr(), nv as u32, idx.as_ptr(), nt as u32)
                };
                self.check_status(&what, s, &errs);
                if s == RTA_OK {
                    let o = &mut self.m.open.as_mut().unwrap().1;
                    let base = o.verts.len() as u32;
                    o.verts.extend_from_slice(&soup.verts);
                    o.tris.extend(
                        soup.tris
                            .iter()
                            .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
                    );
                }
            }
            Op::End => {
                let errs = if self.m.open.is_none() {
                    vec![RTA_ERROR_INVALID_OPERATION]
                } else {
                    vec![]
                };
                let s = unsafe { rta_end_object(c) };
                self.check_status(&what, s, &errs);
                if s == RTA_OK {
                    let (id, o) = self.m.open.take().unwrap();
                    self.m.objects.insert(id, o);
                }
            }
            Op::Update { obj, upd } => {
                let id = self.obj_id(obj);
                let st = self.obj_status(id);
                let mut errs = vec![];
                let mut xyz: Vec<[f32; 3]> = vec![[0.0; 3]; 3];
                if st != RTA_OK {
                    errs.push(st);
                } else {
                    let o = &self.m.objects[&id];
                    let n = o.verts.len();
                    let moved = |seed: u64| -> Vec<[f32; 3]> {
                        let mut rng = Rng(seed);
                        o.verts
                            .iter()
                            .map(|&p| {
                                if rng.u64() & 1 == 0 {
                                    lattice_point(&mut rng)
                                } else {
                                    p
                                }
                            })
                            .collect()
                    };
                    if o.motion == RTA_MOTION_STATIC {
                        errs.push(RTA_ERROR_INVALID_OPERATION);
                    }
                    match *upd {
                        Upd::Move { seed } => xyz = moved(seed),
                        Upd::TooMany => {
                            xyz = o.verts.clone();
                            xyz.push([0.0; 3]);
                            errs.push(RTA_ERROR_INVALID_ARGUMENT);
                        }
                        Upd::TooFew => {
                            xyz = o.verts.clone();
                            if xyz.pop().is_none() {
                                xyz = vec![[1.0; 3]];
                            }
                            errs.push(RTA_ERROR_INVALID_ARGUMENT);
                        }
                        Upd::NonFinite { seed, vert, val } => {
                            xyz = moved(seed);
                            if n > 0 {
                                xyz[vert % n][vert % 3] = val;
                                errs.push(RTA_ERROR_INVALID_ARGUMENT);
                            }
                        }
                    }
                }
                let s = unsafe {
                    rta_update_vertices(c, id, xyz.as_ptr() as *const f32, xyz.len() as u32)
                };
                self.check_status(&what, s, &errs);
                if s == RTA_OK {
                    self.m.objects.get_mut(&id).unwrap().verts = xyz;
                }
            }
            Op::Delete { obj } => {
                let id = self.obj_id(obj);
                let st = self.obj_status(id);
                let errs = if st == RTA_OK { vec![] } else { vec![st] };
                let s = unsafe { rta_delete_object(c, id) };
                self.check_status(&what, s, &errs);
                if s == RTA_OK {
                    self.m.objects.remove(&id);
                    self.m.instances.retain(|_, v| v.0 != id);
                }
            }
            Op::SetBuild { obj, build } => {
                let id = self.obj_id(obj);
                // The open object may be given a builder (it applies at rta_end_object).
                let open = self.m.open.as_ref().filter(|o| o.0 == id).map(|o| &o.1);
                let st = if open.is_some() {
                    RTA_OK
                } else {
                    self.obj_status(id)
                };
                let mut errs = if st == RTA_OK { vec![] } else { vec![st] };
                // Each engine takes the default and its own builders.
                let accel = open
                    .or_else(|| self.m.objects.get(&id))
                    .map_or(RTA_ACCEL_BVH, |o| o.accel);
                let supported = *build == RTA_BUILD_DEFAULT
                    || match accel {
                        RTA_ACCEL_KDTREE => {
                            *build == RTA_BUILD_KD_EXACT_SAH || *build == RTA_BUILD_KD_BINNED_SAH
                        }
                        RTA_ACCEL_GRID => {
                            *build == RTA_BUILD_GRID_BOUNDS || *build == RTA_BUILD_GRID_OVERLAP
                        }
                        _ => *build <= RTA_BUILD_MORTON,
                    };
                if !supported {
                    errs.push(RTA_ERROR_INVALID_ARGUMENT);
                }
                let s = unsafe { rta_object_set_build(c, id, *build) };
                self.check_status(&what, s, &errs);
            }
            Op::SetUpdate { obj, update } => {
                let id = self.obj_id(obj);
                let st = self.obj_status(id);
                let mut errs = if st == RTA_OK { vec![] } else { vec![st] };
                // A static object takes only the default (it is never updated).
                let is_static = st == RTA_OK && self.m.objects[&id].motion == RTA_MOTION_STATIC;
                // kd-trees and grids only rebuild.
                let rebuilds_only = st == RTA_OK
                    && [RTA_ACCEL_KDTREE, RTA_ACCEL_GRID].contains(&self.m.objects[&id].accel);
                if *update > RTA_UPDATE_ASYNC_REBUILD
                    || (is_static && *update != RTA_UPDATE_DEFAULT)
                    || (rebuilds_only
                        && *update != RTA_UPDATE_DEFAULT
                        && *update != RTA_UPDATE_REBUILD)
                {
                    errs.push(RTA_ERROR_INVALID_ARGUMENT);
                }
                let s = unsafe { rta_object_set_update(c, id, *update) };
                self.check_status(&what, s, &errs);
            }
            Op::SetThreshold { obj, factor } => {
                let id = self.obj_id(obj);
                let st = self.obj_status(id);
                let mut errs = if st == RTA_OK { vec![] } else { vec![st] };
                if !(factor.is_finite() && *factor >= 1.0) {
                    errs.push(RTA_ERROR_INVALID_ARGUMENT);
                }
                let s = unsafe { rta_object_set_rebuild_threshold(c, id, *factor) };
                self.check_status(&what, s, &errs);
            }
            Op::Instantiate { obj } => {
                let id = self.obj_id(obj);
                let st = self.obj_status(id);
                let errs = if st == RTA_OK { vec![] } else { vec![st] };
                let mut inst = JUNK;
                let s = unsafe { rta_instantiate(c, id, &mut inst) };
                self.check_status(&what, s, &errs);
                if s == RTA_OK {
                    self.new_id(&what, inst, &self.m.issued_instances);
                    self.m.issued_instances.push(inst);
                    self.m.instances.insert(inst, (id, self.m.current));
                }
            }
            Op::SetTransform { inst, m } => {
                let id = self.inst_id(inst);
                let known = self.m.instances.contains_key(&id);
                // Two faults at once (unknown id and unusable matrix): either status will do.
                let errs = match (known, usable(&m64(m))) {
                    (true, Usable::Yes) => vec![],
                    (true, Usable::No) => vec![RTA_ERROR_INVALID_ARGUMENT],
                    (true, Usable::Unsure) => vec![RTA_OK, RTA_ERROR_INVALID_ARGUMENT],
                    (false, Usable::Yes) => vec![RTA_ERROR_UNKNOWN_ID],
                    (false, _) => vec![RTA_ERROR_UNKNOWN_ID, RTA_ERROR_INVALID_ARGUMENT],
                };
                let s = unsafe { rta_set_transform(c, id, m.as_ptr()) };
                self.check_status(&what, s, &errs);
                if s == RTA_OK {
                    self.m.instances.get_mut(&id).unwrap().1 = m64(m);
                }
            }
            Op::Remove { inst } => {
                let id = self.inst_id(inst);
                let errs = if self.m.instances.contains_key(&id) {
                    vec![]
                } else {
                    vec![RTA_ERROR_UNKNOWN_ID]
                };
                let s = unsafe { rta_remove_instance(c, id) };
                self.check_status(&what, s, &errs);
                if s == RTA_OK {
                    self.m.instances.remove(&id);
                }
            }
            Op::LoadIdentity => {
                let s = unsafe { rta_load_identity(c) };
                self.check_status(&what, s, &[]);
                self.m.current = ID64;
            }
            Op::LoadMatrix(m) => {
                let u = usable(&m64(m));
                let errs = if u == Usable::Yes {
                    vec![]
                } else {
                    usable_statuses(u)
                };
                let s = unsafe { rta_load_matrix(c, m.as_ptr()) };
                self.check_status(&what, s, &errs);
                if s == RTA_OK {
                    self.m.current = m64(m);
                }
            }
            Op::MultMatrix(m) => {
                let u = usable(&m64(m));
                let pre = if u == Usable::No {
                    vec![RTA_ERROR_INVALID_ARGUMENT]
                } else {
                    vec![]
                };
                let mm = *m;
                if u == Usable::Unsure {
                    // Either answer for the factor itself; follow the library.
                    let before = self.m.current;
                    let s = unsafe { rta_mult_matrix(c, mm.as_ptr()) };
                    let p = mul(&before, &m64(m));
                    self.check_status(&what, s, &[RTA_OK, RTA_ERROR_INVALID_ARGUMENT]);
                    if s == RTA_OK {
                        self.m.current = p;
                    }
                } else {
                    self.matrix_op(&what, pre, Some(m64(m)), |c| unsafe {
                        rta_mult_matrix(c, mm.as_ptr())
                    });
                }
            }
            Op::Translate(t) => {
                let bad = t.iter().any(|x| !x.is_finite());
                let pre = if bad {
                    vec![RTA_ERROR_INVALID_ARGUMENT]
                } else {
                    vec![]
                };
                let t = *t;
                self.matrix_op(&what, pre, Some(translation64(t)), |c| unsafe {
                    rta_translate(c, t[0], t[1], t[2])
                });
            }
            Op::Rotate(deg, axis) => {
                let bad = !deg.is_finite()
                    || axis.iter().any(|x| !x.is_finite())
                    || axis.iter().all(|&x| x == 0.0);
                let pre = if bad {
                    vec![RTA_ERROR_INVALID_ARGUMENT]
                } else {
                    vec![]
                };
                let (d, a) = (*deg, *axis);
                let f = (!bad).then(|| rotation64(d, a));
                self.matrix_op(&what, pre, f, |c| unsafe {
                    rta_rotate(c, d, a[0], a[1], a[2])
                });
            }
            Op::Scale(sc) => {
                let bad = sc.iter().any(|x| !x.is_finite() || *x == 0.0);
                let pre = if bad {
                    vec![RTA_ERROR_INVALID_ARGUMENT]
                } else {
                    vec![]
                };
                let sc = *sc;
                self.matrix_op(&what, pre, Some(scale64(sc)), |c| unsafe {
                    rta_scale(c, sc[0], sc[1], sc[2])
                });
            }
            Op::PushMatrix => {
                let errs = if self.m.stack.len() >= 1024 {
                    vec![RTA_ERROR_INVALID_OPERATION]
                } else {
                    vec![]
                };
                let s = unsafe { rta_push_matrix(c) };
                self.check_status(&what, s, &errs);
                if s == RTA_OK {
                    self.m.stack.push(self.m.current);
                }
            }
            Op::PopMatrix => {
                let errs = if self.m.stack.is_empty() {
                    vec![RTA_ERROR_INVALID_OPERATION]
                } else {
                    vec![]
                };
                let s = unsafe { rta_pop_matrix(c) };
                self.check_status(&what, s, &errs);
                if s == RTA_OK {
                    self.m.current = self.m.stack.pop().unwrap();
                }
            }
            Op::EndFrame => {
                let errs = if self.m.open.is_some() {
                    vec![RTA_ERROR_INVALID_OPERATION]
                } else {
                    vec![]
                };
                let s = unsafe { rta_end_frame(c) };
                self.check_status(&what, s, &errs);
                if s == RTA_OK {
                    self.commit(&what);
                    committed = true;
                }
            }
        }
        if !committed {
            self.assert_unchanged(&what);
        }
    }

    /// The model's committed frame after a successful `rta_end_frame`, checked against the
    /// library with fresh rays.
    fn commit(&mut self, what: &str) {
        let mut tris = Vec::new();
        let mut obj_of = BTreeMap::new();
        for (&inst, &(obj, ref m)) in &self.m.instances {
            let o = &self.m.objects[&obj];
            ref_tris(&o.verts, &o.tris, m, inst, &mut tris);
            obj_of.insert(inst, obj);
        }
        self.m.committed = tris;
        self.m.committed_obj = obj_of;
        self.frames += 1;
        self.rays = self.frame_rays();
        let label = format!("{what}, frame {}", self.frames);
        // A product of many accepted matrices may be ill-conditioned (the library judges only
        // singularity); single precision then cannot meet the reference's tolerances, so such
        // frames are only checked for well-formedness.
        let conditioned = self.m.instances.values().all(|(_, m)| condition(m) < 1e4);
        let hits = if conditioned {
            check_against_reference(&label, &self.ctx, &self.m.committed, &self.rays, &[])
        } else {
            let hits = self.ctx.trace(&self.rays);
            assert_well_formed(&label, &self.rays, &hits);
            hits
        };
        for (i, h) in hits.iter().enumerate() {
            if h.instance_id != RTA_INVALID_ID {
                assert_eq!(
                    self.m.committed_obj.get(&h.instance_id),
                    Some(&h.object_id),
                    "{label}: ray {i} hit {h:?}: wrong object for the instance"
                );
            }
        }
        self.snap = self.snapshot();
    }

    fn snapshot(&self) -> Vec<[u32; 10]> {
        let hits = self.ctx.trace(&self.rays);
        let occ = self.ctx.occluded(&self.rays);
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

    fn assert_unchanged(&self, what: &str) {
        let now = self.snapshot();
        if let Some(i) = (0..now.len()).find(|&i| now[i] != self.snap[i]) {
            panic!(
                "{what}: the committed frame changed without a successful rta_end_frame: ray {i} {:?} \
                 gave {:?} after the last commit, now {:?}",
                self.rays[i], self.snap[i], now[i]
            );
        }
    }

    /// Rays for the committed frame: random ones through its bounds, axis-parallel ones with
    /// zero (and negative zero) components, cut intervals, and degenerate rays.
    fn frame_rays(&self) -> Vec<RtaRay> {
        let (mut lo, mut hi) = world_bounds(&self.m.committed).unwrap_or(([-2.0; 3], [2.0; 3]));
        for k in 0..3 {
            lo[k] -= 0.25;
            hi[k] += 0.25;
        }
        let seed = self.seed ^ self.frames.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let mut rays = random_rays(lo, hi, 32, seed);
        let mut rng = Rng(seed ^ 0xA5A5);
        // Through points well inside committed triangles, from outside the bounds (not
        // slivers, where rounding the point to single precision may leave the triangle).
        let tris: Vec<&RefTri> = self
            .m
            .committed
            .iter()
            .filter(|t| shape_quality64(t.0) > 0.05)
            .collect();
        for _ in 0..(if tris.is_empty() { 0 } else { 16 }) {
            let t = tris[(rng.u64() % tris.len() as u64) as usize].0;
            let (a, b) = (rng.range(0.05, 0.9), rng.range(0.05, 0.9));
            let (a, b) = if a + b > 0.95 {
                (0.95 - a, 0.95 - b)
            } else {
                (a, b)
            };
            let a = a.max(0.05);
            let b = b.max(0.05);
            let p = [0, 1, 2].map(|k| {
                (t[0][k] + a as f64 * (t[1][k] - t[0][k]) + b as f64 * (t[2][k] - t[0][k])) as f32
            });
            let o = [0, 1, 2].map(|k| {
                let c = 0.5 * (lo[k] + hi[k]);
                c + (hi[k] - lo[k] + 1.0) * rng.range(-1.5, 1.5)
            });
            rays.push(ray(
                o,
                [p[0] - o[0], p[1] - o[1], p[2] - o[2]],
                0.0,
                f32::INFINITY,
            ));
        }
        for k in 0..12 {
            let axis = k % 3;
            let target = [
                rng.range(lo[0], hi[0]),
                rng.range(lo[1], hi[1]),
                rng.range(lo[2], hi[2]),
            ];
            let neg = k % 2 == 0;
            let zero = if k % 4 < 2 { 0.0 } else { -0.0 };
            let mut o = target;
            let mut d = [zero; 3];
            d[axis] = if neg { -1.0 } else { 1.0 };
            o[axis] = if neg { hi[axis] + 1.0 } else { lo[axis] - 1.0 };
            rays.push(ray(o, d, 0.0, f32::INFINITY));
        }
        for i in 0..8 {
            let mut r = rays[i];
            r.tnear = rng.range(0.0, 0.6);
            r.tfar = r.tnear + rng.range(0.0, 1.0);
            rays.push(r);
        }
        let c = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), hi[2] + 1.0];
        rays.push(ray(c, [0.0, 0.0, 0.0], 0.0, f32::INFINITY));
        rays.push(ray(c, [f32::NAN, 0.0, -1.0], 0.0, f32::INFINITY));
        rays.push(ray(
            [f32::NAN, 0.0, 0.0],
            [0.0, 0.0, -1.0],
            0.0,
            f32::INFINITY,
        ));
        rays.push(ray(c, [0.0, 0.0, -1.0], 5.0, 1.0));
        rays
    }
}

fn run_model(seed: u64, ops: &[Op]) {
    let mut h = Harness::new(seed);
    for (i, op) in ops.iter().enumerate() {
        h.step(op, i);
    }
    // Close any open object and commit, so every case ends with a compared frame.
    if h.m.open.is_some() {
        h.step(&Op::End, ops.len());
    }
    h.step(&Op::EndFrame, ops.len() + 1);
}

// ----- strategies -------------------------------------------------------------------------------

fn lattice() -> impl Strategy<Value = f32> {
    (-16i32..=16).prop_map(|k| k as f32 / 8.0)
}

fn lattice3() -> impl Strategy<Value = [f32; 3]> {
    prop::array::uniform3(lattice())
}

/// A float uniform in [lo, hi), drawn through an integer (proptest's own float ranges trip an
/// internal assertion now and then while sampling).
fn frange(lo: f32, hi: f32) -> impl Strategy<Value = f32> + Clone {
    (0u32..1 << 24).prop_map(move |k| lo + (hi - lo) * (k as f32 / (1u32 << 24) as f32))
}

fn non_finite() -> impl Strategy<Value = f32> {
    prop_oneof![Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY)]
}

/// Small triangle soups on a lattice: repeated indices (zero-area triangles), collinear and
/// coincident triangles arise naturally; sometimes a copy of the first triangle with rotated
/// corners is added.
fn soup() -> impl Strategy<Value = Soup> {
    prop_oneof![
        1 => Just(Soup { verts: vec![], tris: vec![] }),
        8 => (
            vec(lattice3(), 3..8),
            vec((0u32..64, 0u32..64, 0u32..64), 1..8),
            any::<bool>()
        )
            .prop_map(|(verts, raw, dup)| {
                let n = verts.len() as u32;
                let mut tris: Vec<[u32; 3]> = raw.iter().map(|&(a, b, c)| [a % n, b % n, c % n]).collect();
                if dup && !tris.is_empty() {
                    let t = tris[0];
                    tris.push([t[1], t[2], t[0]]);
                }
                Soup { verts, tris }
            }),
    ]
}

fn flaw() -> impl Strategy<Value = Flaw> {
    prop_oneof![
        10 => Just(Flaw::None),
        1 => (any::<usize>(), 0usize..3, 0u32..3)
            .prop_map(|(tri, corner, past)| Flaw::IndexPast { tri, corner, past }),
        1 => (any::<usize>(), 0usize..3).prop_map(|(tri, corner)| Flaw::IndexMax { tri, corner }),
        1 => (any::<usize>(), 0usize..3, non_finite())
            .prop_map(|(vert, coord, val)| Flaw::NonFinite { vert, coord, val }),
    ]
}

fn sel() -> impl Strategy<Value = Sel> {
    prop_oneof![
        // Mostly one of the latest ids (counted from the end), sometimes any.
        9 => (0usize..3).prop_map(Sel::Issued),
        3 => any::<usize>().prop_map(Sel::Issued),
        1 => prop_oneof![
            (0u32..5).prop_map(|k| 1_000_000 + k),
            Just(RTA_INVALID_ID),
            Just(RTA_INVALID_ID - 1),
        ]
        .prop_map(Sel::Raw),
    ]
}

fn accel() -> impl Strategy<Value = u32> {
    prop_oneof![
        10 => prop_oneof![
            Just(RTA_ACCEL_AUTO),
            Just(RTA_ACCEL_BVH),
            Just(RTA_ACCEL_KDTREE),
            Just(RTA_ACCEL_GRID)
        ],
        1 => prop_oneof![Just(4u32), Just(u32::MAX)],
    ]
}

fn motion() -> impl Strategy<Value = u32> {
    prop_oneof![
        10 => 0u32..3,
        1 => prop_oneof![Just(3u32), Just(u32::MAX)],
    ]
}

fn axis() -> impl Strategy<Value = [f32; 3]> {
    prop::array::uniform3(frange(-1.0, 1.0))
        .prop_filter("axis too short", |a| a.iter().any(|x| x.abs() >= 0.1))
}

fn factor() -> impl Strategy<Value = f32> + Clone {
    (frange(0.5, 2.0), any::<bool>()).prop_map(|(s, neg)| if neg { -s } else { s })
}

fn good_matrix() -> impl Strategy<Value = [f32; 12]> {
    (
        axis(),
        frange(-180.0, 180.0),
        prop::array::uniform3(factor()),
        prop::array::uniform3(frange(-3.0, 3.0)),
    )
        .prop_map(|(a, d, s, t)| placement(a, d, s, t))
}

/// Valid, singular (rank-deficient in several ways, or nearly) and non-finite.
fn any_matrix() -> impl Strategy<Value = [f32; 12]> {
    prop_oneof![
        6 => good_matrix(),
        2 => (good_matrix(), 0usize..6, 0usize..3, 0usize..3).prop_map(|(mut m, kind, a, b)| {
            match kind {
                0 => (0..3).for_each(|j| m[4 * a + j] = 0.0),
                1 => (0..3).for_each(|i| m[4 * i + a] = 0.0),
                2 => {
                    let b = if a == b { (a + 1) % 3 } else { b };
                    (0..3).for_each(|j| m[4 * b + j] = m[4 * a + j]);
                }
                3 => (0..3).for_each(|j| m[8 + j] = m[j] + m[4 + j]),
                4 => (0..3).for_each(|i| (0..3).for_each(|j| m[4 * i + j] = 0.0)),
                _ => {
                    // Nearly dependent columns: column a becomes column b plus 1e-7 of itself
                    // (a column merely scaled by 1e-9 is not singular relative to scale, and
                    // makes an accepted but hopelessly ill-conditioned transform).
                    let b = if a == b { (a + 1) % 3 } else { b };
                    (0..3).for_each(|i| m[4 * i + a] = m[4 * i + b] + 1e-7 * m[4 * i + a]);
                }
            }
            m
        }),
        1 => (good_matrix(), 0usize..12, non_finite()).prop_map(|(mut m, k, v)| {
            m[k] = v;
            m
        }),
    ]
}

fn vec3_or_bad(
    good: impl Strategy<Value = f32> + Clone + 'static,
) -> impl Strategy<Value = [f32; 3]> {
    prop_oneof![
        8 => prop::array::uniform3(good.clone()),
        1 => (prop::array::uniform3(good), 0usize..3, non_finite()).prop_map(|(mut v, k, x)| {
            v[k] = x;
            v
        }),
    ]
}

fn upd() -> impl Strategy<Value = Upd> {
    prop_oneof![
        8 => any::<u64>().prop_map(|seed| Upd::Move { seed }),
        1 => Just(Upd::TooMany),
        1 => Just(Upd::TooFew),
        1 => (any::<u64>(), any::<usize>(), non_finite())
            .prop_map(|(seed, vert, val)| Upd::NonFinite { seed, vert, val }),
    ]
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        3 => (accel(), motion()).prop_map(|(accel, motion)| Op::Begin { accel, motion }),
        4 => (soup(), flaw()).prop_map(|(soup, flaw)| Op::Push { soup, flaw }),
        3 => Just(Op::End),
        8 => (accel(), 0u32..3, soup()).prop_map(|(accel, motion, soup)| Op::Build { accel, motion, soup }),
        4 => (sel(), upd()).prop_map(|(obj, upd)| Op::Update { obj, upd }),
        1 => sel().prop_map(|obj| Op::Delete { obj }),
        2 => (sel(), prop_oneof![8 => 0u32..5, 1 => Just(RTA_BUILD_KD_EXACT_SAH), 1 => Just(RTA_BUILD_KD_BINNED_SAH), 1 => Just(RTA_BUILD_GRID_BOUNDS), 1 => Just(RTA_BUILD_GRID_OVERLAP), 1 => Just(5u32), 1 => Just(u32::MAX)])
            .prop_map(|(obj, build)| Op::SetBuild { obj, build }),
        2 => (sel(), prop_oneof![8 => 0u32..5, 1 => Just(5u32), 1 => Just(u32::MAX)])
            .prop_map(|(obj, update)| Op::SetUpdate { obj, update }),
        1 => (sel(), prop_oneof![
                Just(1.0f32), Just(1.01f32), Just(1.5f32), Just(4.0f32),
                Just(0.999f32), Just(0.0f32), Just(-1.0f32), non_finite()
            ])
            .prop_map(|(obj, factor)| Op::SetThreshold { obj, factor }),
        10 => sel().prop_map(|obj| Op::Instantiate { obj }),
        3 => (sel(), any_matrix()).prop_map(|(inst, m)| Op::SetTransform { inst, m }),
        1 => sel().prop_map(|inst| Op::Remove { inst }),
        1 => Just(Op::LoadIdentity),
        1 => any_matrix().prop_map(Op::LoadMatrix),
        1 => any_matrix().prop_map(Op::MultMatrix),
        2 => vec3_or_bad(frange(-3.0, 3.0)).prop_map(Op::Translate),
        2 => prop_oneof![
            6 => (frange(-360.0, 360.0), axis()).prop_map(|(d, a)| Op::Rotate(d, a)),
            1 => Just(Op::Rotate(30.0, [0.0, 0.0, 0.0])),
            1 => Just(Op::Rotate(30.0, [-0.0, 0.0, -0.0])),
            1 => (non_finite(), axis()).prop_map(|(d, a)| Op::Rotate(d, a)),
            1 => (frange(-90.0, 90.0), 0usize..3, non_finite()).prop_map(|(d, k, x)| {
                let mut a = [0.3, 0.4, 0.5];
                a[k] = x;
                Op::Rotate(d, a)
            }),
        ],
        2 => prop_oneof![
            6 => vec3_or_bad(factor()).prop_map(Op::Scale),
            1 => (prop::array::uniform3(factor()), 0usize..3, prop_oneof![Just(0.0f32), Just(-0.0f32)])
                .prop_map(|(mut s, k, z)| {
                    s[k] = z;
                    Op::Scale(s)
                }),
        ],
        2 => Just(Op::PushMatrix),
        2 => Just(Op::PopMatrix),
        5 => Just(Op::EndFrame),
    ]
}

proptest! {
    #![proptest_config(config(384))]

    /// Random C call sequences against the model: exact statuses, nothing changes before
    /// `rta_end_frame` or on failure, and every committed frame matches the brute force.
    #[test]
    fn model_based_call_sequences(seed in any::<u64>(), ops in vec(op(), 1..50)) {
        run_model(seed, &ops);
    }
}

/// A fixed sequence through the model that exercises every kind of op at least once, so the
/// harness itself is known to reach deep states (built objects, updates, instances, frames).
#[test]
fn model_harness_reaches_deep_states() {
    let quad = Soup {
        verts: vec![
            [-1.0, -1.0, 0.0],
            [1.0, -1.0, 0.0],
            [1.0, 1.0, 0.0],
            [-1.0, 1.0, 0.0],
        ],
        tris: vec![[0, 1, 2], [0, 2, 3], [0, 0, 1]],
    };
    let m = placement([0.0, 1.0, 0.0], 30.0, [1.0, 1.5, 1.0], [0.5, 0.0, -1.0]);
    let ops = vec![
        Op::Build {
            accel: RTA_ACCEL_BVH,
            motion: RTA_MOTION_STATIC,
            soup: quad.clone(),
        },
        Op::Build {
            accel: RTA_ACCEL_AUTO,
            motion: RTA_MOTION_DEFORMABLE,
            soup: quad.clone(),
        },
        Op::Build {
            accel: RTA_ACCEL_AUTO,
            motion: RTA_MOTION_DYNAMIC,
            soup: quad.clone(),
        },
        Op::Instantiate { obj: Sel::First(0) },
        Op::Translate([0.0, 0.0, 2.0]),
        Op::PushMatrix,
        Op::Rotate(45.0, [1.0, 0.0, 0.0]),
        Op::Instantiate { obj: Sel::First(1) },
        Op::PopMatrix,
        Op::PopMatrix,
        Op::Scale([0.5, -0.5, 1.0]),
        Op::Instantiate { obj: Sel::First(2) },
        Op::EndFrame,
        Op::SetBuild {
            obj: Sel::First(2),
            build: RTA_BUILD_MORTON,
        },
        Op::SetUpdate {
            obj: Sel::First(1),
            update: RTA_UPDATE_ASYNC_REBUILD,
        },
        Op::SetUpdate {
            obj: Sel::First(0),
            update: RTA_UPDATE_REFIT_OR_REBUILD,
        },
        Op::SetThreshold {
            obj: Sel::First(1),
            factor: 0.5,
        },
        Op::Update {
            obj: Sel::First(1),
            upd: Upd::Move { seed: 9 },
        },
        Op::EndFrame,
        Op::Update {
            obj: Sel::First(1),
            upd: Upd::Move { seed: 10 },
        },
        Op::EndFrame,
        Op::EndFrame,
        Op::Update {
            obj: Sel::First(0),
            upd: Upd::Move { seed: 1 },
        },
        Op::Update {
            obj: Sel::First(1),
            upd: Upd::Move { seed: 2 },
        },
        Op::Update {
            obj: Sel::First(2),
            upd: Upd::TooFew,
        },
        Op::Update {
            obj: Sel::First(2),
            upd: Upd::NonFinite {
                seed: 3,
                vert: 1,
                val: f32::NAN,
            },
        },
        Op::Update {
            obj: Sel::First(2),
            upd: Upd::Move { seed: 3 },
        },
        Op::SetTransform {
            inst: Sel::First(0),
            m,
        },
        Op::SetTransform {
            inst: Sel::First(1),
            m: [0.0; 12],
        },
        Op::Begin {
            accel: RTA_ACCEL_BVH,
            motion: RTA_MOTION_DYNAMIC,
        },
        Op::Push {
            soup: quad.clone(),
            flaw: Flaw::IndexPast {
                tri: 1,
                corner: 2,
                past: 0,
            },
        },
        Op::Push {
            soup: quad.clone(),
            flaw: Flaw::NonFinite {
                vert: 2,
                coord: 1,
                val: f32::INFINITY,
            },
        },
        Op::Push {
            soup: quad.clone(),
            flaw: Flaw::None,
        },
        Op::Instantiate { obj: Sel::First(3) },
        Op::Delete { obj: Sel::First(3) },
        Op::Update {
            obj: Sel::First(3),
            upd: Upd::Move { seed: 4 },
        },
        Op::EndFrame,
        Op::Begin {
            accel: RTA_ACCEL_BVH,
            motion: RTA_MOTION_STATIC,
        },
        Op::End,
        Op::Instantiate { obj: Sel::First(3) },
        Op::EndFrame,
        Op::Remove {
            inst: Sel::First(1),
        },
        Op::Delete { obj: Sel::First(2) },
        Op::Remove {
            inst: Sel::First(2),
        },
        Op::Instantiate {
            obj: Sel::Raw(1_000_003),
        },
        Op::EndFrame,
    ];
    let mut h = Harness::new(7);
    let mut hit_frames = 0;
    for (i, op) in ops.iter().enumerate() {
        h.step(op, i);
        if matches!(op, Op::EndFrame) && h.m.open.is_none() {
            hit_frames += (h.snap.iter().filter(|s| s[8] != RTA_INVALID_ID).count() > 5) as u32;
        }
    }
    assert!(h.frames >= 3, "only {} frames committed", h.frames);
    assert_eq!(
        hit_frames, h.frames as u32,
        "some committed frames were (nearly) empty"
    );
    assert!(h.m.objects.len() >= 2 && !h.m.instances.is_empty());
}

// ----- part 1b: random meshes and rays ----------------------------------------------------------

#[derive(Clone, Debug)]
struct MeshCase {
    verts: Vec<[f32; 3]>,
    tris: Vec<[u32; 3]>,
    /// Points exactly on the surface, away from its boundary: interior grid vertices and the
    /// midpoints of interior grid edges, with the triangles around each.
    surface: Vec<([f32; 3], Vec<u32>)>,
}

/// Adds zero-area triangles (a point, two equal corners, three collinear lattice points) and
/// coincident copies (same corners, rotated or reversed) of some triangles.
fn decorate(mut m: MeshCase, degenerate_extra: usize, coincident: &[usize]) -> MeshCase {
    let nt = m.tris.len();
    for &k in coincident {
        if nt > 0 {
            let t = m.tris[k % nt];
            m.tris.push(if k % 2 == 0 {
                [t[1], t[2], t[0]]
            } else {
                [t[0], t[2], t[1]]
            });
        }
    }
    for k in 0..degenerate_extra {
        let nv = m.verts.len() as u32;
        match k % 3 {
            0 if nv > 0 => m.tris.push([k as u32 % nv; 3]),
            1 if nv > 1 => {
                let (a, b) = (k as u32 % nv, (k as u32 + 1) % nv);
                m.tris.push([a, b, a]);
            }
            _ => {
                let p = [0.25 * k as f32 - 1.0, 0.5, -0.125 * k as f32];
                let d = [0.375, -0.25, 0.5];
                for s in 0..3 {
                    let f = s as f32;
                    m.verts
                        .push([p[0] + f * d[0], p[1] + f * d[1], p[2] + f * d[2]]);
                }
                m.tris.push([nv, nv + 1, nv + 2]);
            }
        }
    }
    m
}

fn soup_mesh(coord: BoxedStrategy<f32>) -> impl Strategy<Value = MeshCase> {
    (
        vec(prop::array::uniform3(coord), 3..40),
        vec((any::<u32>(), any::<u32>(), any::<u32>()), 1..60),
    )
        .prop_map(move |(verts, raw)| {
            let n = verts.len() as u32;
            let tris: Vec<[u32; 3]> = raw.iter().map(|&(a, b, c)| [a % n, b % n, c % n]).collect();
            MeshCase {
                tris,
                verts,
                surface: vec![],
            }
        })
}

/// A height field over [-2, 2]^2 with `nx` x `ny` cells, heights on the lattice (all zero:
/// a flat, coplanar grid), cells split along alternating diagonals.
fn grid_mesh() -> impl Strategy<Value = MeshCase> {
    (
        1usize..8,
        1usize..8,
        any::<bool>(),
        vec(lattice(), 81),
        any::<bool>(),
    )
        .prop_map(|(nx, ny, flat, h, alternate)| {
            let vid = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
            let mut verts = Vec::new();
            for j in 0..=ny {
                for i in 0..=nx {
                    let x = -2.0 + 4.0 * i as f32 / nx as f32;
                    let y = -2.0 + 4.0 * j as f32 / ny as f32;
                    let z = if flat { 0.0 } else { h[j * 9 + i] * 0.5 };
                    verts.push([x, y, z]);
                }
            }
            let mut tris = Vec::new();
            let mut around: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
            let mut edges: BTreeMap<(u32, u32), Vec<u32>> = BTreeMap::new();
            for j in 0..ny {
                for i in 0..nx {
                    let (a, b, c, d) = (vid(i, j), vid(i + 1, j), vid(i + 1, j + 1), vid(i, j + 1));
                    let pair = if alternate && (i + j) % 2 == 1 {
                        [[a, b, d], [b, c, d]]
                    } else {
                        [[a, b, c], [a, c, d]]
                    };
                    for t in pair {
                        let p = tris.len() as u32;
                        for k in 0..3 {
                            around.entry(t[k]).or_default().push(p);
                            let (u, v) = (t[k], t[(k + 1) % 3]);
                            edges.entry((u.min(v), u.max(v))).or_default().push(p);
                        }
                        tris.push(t);
                    }
                }
            }
            let interior = |v: u32| {
                let (i, j) = (v as usize % (nx + 1), v as usize / (nx + 1));
                i > 0 && i < nx && j > 0 && j < ny
            };
            let mut surface = Vec::new();
            for (&v, ts) in &around {
                if interior(v) {
                    surface.push((verts[v as usize], ts.clone()));
                }
            }
            for (&(u, v), ts) in &edges {
                if ts.len() == 2 {
                    let (p, q) = (verts[u as usize], verts[v as usize]);
                    let mid = [
                        0.5 * (p[0] + q[0]),
                        0.5 * (p[1] + q[1]),
                        0.5 * (p[2] + q[2]),
                    ];
                    surface.push((mid, ts.clone()));
                }
            }
            MeshCase {
                verts,
                tris,
                surface,
            }
        })
}

fn mesh_case() -> impl Strategy<Value = MeshCase> {
    let base = prop_oneof![
        3 => soup_mesh(lattice().boxed()),
        3 => soup_mesh(frange(-2.0, 2.0).boxed()),
        // Triangles a few ulps of the rays' origins across, at the lattice point (0, 0, 0):
        // the translation to the origin snaps them to the float grid.
        1 => soup_mesh(frange(-2e-6, 2e-6).boxed()),
        4 => grid_mesh(),
    ];
    (base, 0usize..6, vec(any::<usize>(), 0..6))
        .prop_map(|(m, deg, coinc)| decorate(m, deg, &coinc))
}

/// A random ray toward the mesh's box: origin in [-4, 4]^3 (sometimes on the lattice, so on
/// flat grids and lattice soups it may start exactly on a surface), direction toward a random
/// point (sometimes a lattice point) with some components forced to `+0.0` or `-0.0`,
/// and an interval that is usually (0, inf) but may start before the origin, start later,
/// or end early. Some directions have two or three components of equal magnitude (ties in
/// the watertight test's choice of axis), and some intervals lie wholly behind the origin.
fn ray_case() -> impl Strategy<Value = (RtaRay, bool)> {
    let tnear = prop_oneof![
        6 => Just(0.0f32),
        2 => frange(0.0, 1.0),
        1 => Just(-1.0f32),
        1 => frange(-8.0, -1.0),
        1 => Just(f32::NEG_INFINITY)
    ];
    let tfar = prop_oneof![
        6 => Just(f32::INFINITY),
        2 => frange(0.0, 3.0),
        1 => frange(-3.0, 0.0)
    ];
    (
        prop::array::uniform3(frange(-4.0, 4.0)),
        prop::array::uniform3(frange(-2.0, 2.0)),
        frange(0.2, 3.0),
        prop_oneof![6 => Just(0u8), 1 => 1u8..8],
        any::<bool>(),
        tnear,
        tfar,
        any::<bool>(),
        any::<bool>(),
        prop_oneof![6 => Just(0u8), 1 => 1u8..8],
    )
        .prop_map(
            |(mut o, mut p, len, zero_mask, negzero, tnear, tfar, snap_o, snap_p, tie_mask)| {
                let snap = |x: f32| (x * 8.0).round() / 8.0;
                if snap_o {
                    o = o.map(snap);
                }
                if snap_p {
                    p = p.map(snap);
                }
                let mut d = [
                    (p[0] - o[0]) * len,
                    (p[1] - o[1]) * len,
                    (p[2] - o[2]) * len,
                ];
                // Tied components: those of `tie_mask` take the magnitude of the largest (the
                // mask's next bit gives the sign).
                if tie_mask != 0 {
                    let m = d.iter().fold(0.0f32, |m, x| m.max(x.abs()));
                    for (k, dk) in d.iter_mut().enumerate() {
                        if tie_mask & (1 << k) != 0 {
                            *dk = if (tie_mask >> k) & 2 != 0 { -m } else { m };
                        }
                    }
                }
                for (k, dk) in d.iter_mut().enumerate() {
                    if zero_mask & (1 << k) != 0 {
                        *dk = if negzero { -0.0 } else { 0.0 };
                    }
                }
                // Through a lattice point, or in a lattice plane: possibly exactly through
                // vertices or along edges of lattice meshes.
                let exact = snap_p || (snap_o && zero_mask != 0);
                (ray(o, d, tnear, tfar.max(tnear)), exact)
            },
        )
}

fn instancing() -> impl Strategy<Value = Vec<[f32; 12]>> {
    prop_oneof![
        3 => Just(vec![IDENTITY]),
        2 => vec(good_matrix(), 1..3),
        1 => Just(vec![IDENTITY, IDENTITY]),
    ]
}

/// Zero-area triangles are never hit (README), by any of the tracing calls.
fn assert_no_degenerate_hits(
    label: &str,
    ctx: &Ctx,
    verts: &[[f32; 3]],
    tris: &[[u32; 3]],
    rays: &[RtaRay],
) {
    let single = ctx.trace(rays);
    let packed = ctx.trace_packets(rays, RTA_PACKET_MAX);
    for (how, hits) in [("rta_trace", &single), ("rta_trace_packet", &packed)] {
        for (i, (r, h)) in rays.iter().zip(hits.iter()).enumerate() {
            if h.instance_id == RTA_INVALID_ID {
                continue;
            }
            let t = tris[h.prim_id as usize].map(|k| verts[k as usize]);
            assert!(
                !degenerate(t),
                "{label}: {how}: ray {i} {r:?} hit zero-area triangle {} {:?} (object space {t:?}): {h:?}",
                h.prim_id,
                tris[h.prim_id as usize]
            );
        }
    }
}

fn check_mesh_case(
    mesh: &MeshCase,
    motion: u32,
    build: u32,
    placements: &[[f32; 12]],
    rays: &[(RtaRay, bool)],
    seed: u64,
) {
    let ctx = Ctx::new(1);
    let data = rtanim::io::MeshData {
        vertices: mesh.verts.clone(),
        triangles: mesh.tris.clone(),
    };
    let obj = ctx.add_mesh(RTA_ACCEL_AUTO, motion, &data);
    // A builder other than the default rebuilds the object at the frame below.
    ctx.ok(
        unsafe { rta_object_set_build(ctx.0, obj, build) },
        "rta_object_set_build",
    );
    let mut tris = Vec::new();
    let mut insts = Vec::new();
    for m in placements {
        let inst = ctx.instantiate(obj, m);
        ref_tris(&mesh.verts, &mesh.tris, &m64(m), inst, &mut tris);
        insts.push(inst);
    }
    ctx.end_frame();

    // The given rays, plus rays aimed exactly at surface points and mesh vertices. An aimed ray
    // that grazes one of the triangles at its target, or meets a sliver there, is left out: a
    // tiny offset is then a large barycentric one, beyond the comparison's near-edge allowance.
    let mut all: Vec<RtaRay> = rays.iter().map(|r| r.0).collect();
    let mut exact: Vec<bool> = rays.iter().map(|r| r.1).collect();
    let mut rng = Rng(seed);
    let mut surface_rays = Vec::new();
    let m0 = m64(&placements[0]);
    // Cosine between a world direction and the world normal of triangle `p` (0 if degenerate).
    // For a ray aimed at a point of triangle `p` (world space): the cosine with its normal, and
    // whether rounding the aim (about 1e-7 of the coordinates) may move the hit by more than
    // about 2e-6 in barycentrics (the offset over the triangle's smallest altitude, over |cos|),
    // too close to the comparison's near-edge allowance of 1e-5.
    let cosine = |d: [f32; 3], p: usize| {
        let t = mesh.tris[p].map(|k| xf(&m0, mesh.verts[k as usize]));
        let e1 = [t[1][0] - t[0][0], t[1][1] - t[0][1], t[1][2] - t[0][2]];
        let e2 = [t[2][0] - t[0][0], t[2][1] - t[0][1], t[2][2] - t[0][2]];
        let e3 = [t[2][0] - t[1][0], t[2][1] - t[1][1], t[2][2] - t[1][2]];
        let n = [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ];
        let d = d.map(|x| x as f64);
        let len = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let (nl, dl) = (len(n), len(d));
        let altitude = nl / len(e1).max(len(e2)).max(len(e3));
        if nl == 0.0 || degenerate(mesh.tris[p].map(|k| mesh.verts[k as usize])) {
            (0.0, true)
        } else {
            let c = (n[0] * d[0] + n[1] * d[1] + n[2] * d[2]) / (nl * dl);
            (c, 1e-6 / (altitude * c.abs()) > 2e-6)
        }
    };
    let aim = |rng: &mut Rng, target: [f32; 3]| {
        let w = xf(&m0, target);
        let o = [
            rng.range(-4.0, 4.0),
            rng.range(-4.0, 4.0),
            rng.range(2.5, 4.0) * if rng.u64() & 1 == 0 { 1.0 } else { -1.0 },
        ];
        ray(
            o,
            [w[0] as f32 - o[0], w[1] as f32 - o[1], w[2] as f32 - o[2]],
            0.0,
            f32::INFINITY,
        )
    };
    let dir = |r: &RtaRay| [r.dir_x, r.dir_y, r.dir_z];
    for (p, around) in mesh.surface.iter().take(24) {
        let r = aim(&mut rng, *p);
        let (cos, risky): (Vec<f64>, Vec<bool>) =
            around.iter().map(|&t| cosine(dir(&r), t as usize)).unzip();
        if risky.iter().any(|&x| x) {
            continue;
        }
        // Crossing the surface: the ray meets every triangle around the point from one side.
        if placements[0] == IDENTITY
            && (cos.iter().all(|&c| c > 0.0) || cos.iter().all(|&c| c < 0.0))
        {
            surface_rays.push((all.len(), around.clone(), insts[0]));
        }
        all.push(r);
        exact.push(true);
    }
    for v in mesh.verts.iter().take(16) {
        let r = aim(&mut rng, *v);
        let risky = mesh.tris.iter().enumerate().any(|(p, t)| {
            let c = t.map(|k| mesh.verts[k as usize]);
            t.iter().any(|&k| mesh.verts[k as usize] == *v)
                && !degenerate(c)
                && cosine(dir(&r), p).1
        });
        if !risky {
            all.push(r);
            exact.push(true);
        }
    }
    assert_no_degenerate_hits("random mesh", &ctx, &mesh.verts, &mesh.tris, &all);
    let hits = check_against_reference("random mesh", &ctx, &tris, &all, &exact);

    // Watertightness: a ray through an interior vertex or edge point of a grid that crosses
    // all the triangles around it from one side must hit something no farther than that point.
    for (i, around, inst) in surface_rays {
        let (r, h) = (all[i], &hits[i]);
        assert!(
            h.instance_id != RTA_INVALID_ID && h.t <= 1.0 + 1e-4,
            "ray {i} {r:?} through a surface point shared by triangles {around:?} of instance {inst} \
             slipped through: {h:?}"
        );
    }
}

proptest! {
    #![proptest_config(config(384))]

    /// Random meshes (soups, grids, flat grids, with degenerate and coincident triangles,
    /// instanced once or twice, static or rebuilt) and random rays: rta_trace,
    /// rta_trace_packet, rta_occluded and rta_occluded_packet against the brute force.
    #[test]
    fn random_meshes_agree_with_brute_force(
        mesh in mesh_case(),
        motion in 0u32..3,
        build in 0u32..5,
        placements in instancing(),
        rays in vec(ray_case(), 1..160),
        seed in any::<u64>(),
    ) {
        check_mesh_case(&mesh, motion, build, &placements, &rays, seed);
    }

    /// The same meshes after a vertex update: refitted (deformable) or rebuilt (dynamic)
    /// structures, including collapsing vertices onto one point or a line.
    #[test]
    fn updated_meshes_agree_with_brute_force(
        mesh in mesh_case(),
        deformable in any::<bool>(),
        build in 0u32..5,
        update in 0u32..5,
        how in 0u8..4,
        rays in vec(ray_case(), 1..100),
        seed in any::<u64>(),
    ) {
        let ctx = Ctx::new(1);
        let motion = if deformable { RTA_MOTION_DEFORMABLE } else { RTA_MOTION_DYNAMIC };
        let data = rtanim::io::MeshData { vertices: mesh.verts.clone(), triangles: mesh.tris.clone() };
        let obj = ctx.add_mesh(RTA_ACCEL_BVH, motion, &data);
        ctx.ok(unsafe { rta_object_set_build(ctx.0, obj, build) }, "rta_object_set_build");
        ctx.ok(unsafe { rta_object_set_update(ctx.0, obj, update) }, "rta_object_set_update");
        let inst = ctx.instantiate(obj, &IDENTITY);
        ctx.end_frame();
        let mut rng = Rng(seed);
        let moved: Vec<[f32; 3]> = mesh.verts.iter().map(|&p| match how {
            0 => lattice_point(&mut rng),
            1 => [p[0] * 0.5 + 0.25, p[1], p[2] * -1.5],
            2 => [0.5, -0.25, 0.125],
            _ => [p[0], 0.0, 0.0],
        }).collect();
        let s = unsafe { rta_update_vertices(ctx.0, obj, moved.as_ptr() as *const f32, moved.len() as u32) };
        ctx.ok(s, "update_vertices");
        ctx.end_frame();
        // More frames without edits: an asynchronous rebuild may be swapped in at any of them.
        if update == RTA_UPDATE_ASYNC_REBUILD {
            std::thread::sleep(std::time::Duration::from_millis(1));
            ctx.end_frame();
        }
        let mut tris = Vec::new();
        ref_tris(&moved, &mesh.tris, &ID64, inst, &mut tris);
        let (rays, exact): (Vec<RtaRay>, Vec<bool>) = rays.into_iter().unzip();
        check_against_reference("updated mesh", &ctx, &tris, &rays, &exact);
        if how >= 2 {
            // Everything is now degenerate (a point, or a line): nothing may be hit.
            let hits = ctx.trace(&rays);
            prop_assert!(hits.iter().all(|h| h.instance_id == RTA_INVALID_ID));
        }
    }
}

/// The model's matrix helpers agree with the library on what they are used for.
#[test]
fn model_matrix_helpers() {
    assert!((condition(&ID64) - 3.0).abs() < 1e-12);
    let r = rotation64(37.0, [0.3, -0.2, 0.9]);
    assert!((condition(&r) - 3.0).abs() < 1e-9);
    let s = scale64([1e-4, 1.0, 1.0]);
    assert!(condition(&s) > 1e4);
    assert_eq!(usable(&ID64), Usable::Yes);
    assert_eq!(usable(&scale64([1.0, 0.0, 1.0])), Usable::No);
    // rotation64 matches the library's rta_rotate on a point.
    let ctx = Ctx::new(1);
    let m = mul(&translation64([1.0, 2.0, 3.0]), &r);
    unsafe {
        ctx.ok(rta_translate(ctx.0, 1.0, 2.0, 3.0), "translate");
        ctx.ok(rta_rotate(ctx.0, 37.0, 0.3, -0.2, 0.9), "rotate");
    }
    let tri = rtanim::io::MeshData {
        vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        triangles: vec![[0, 1, 2]],
    };
    let obj = ctx.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &tri);
    let mut inst = RTA_INVALID_ID;
    ctx.ok(
        unsafe { rta_instantiate(ctx.0, obj, &mut inst) },
        "instantiate",
    );
    ctx.end_frame();
    let mut tris = Vec::new();
    ref_tris(&tri.vertices, &tri.triangles, &m, inst, &mut tris);
    let c = [0, 1, 2].map(|k| ((tris[0].0[0][k] + tris[0].0[1][k] + tris[0].0[2][k]) / 3.0) as f32);
    let o = [c[0] + 0.3, c[1] + 0.2, c[2] + 2.0];
    let r = ray(
        o,
        [c[0] - o[0], c[1] - o[1], c[2] - o[2]],
        0.0,
        f32::INFINITY,
    );
    let h = ctx.trace(&[r]);
    compare("model matrices", &tris, &[r], &h);
    assert!((h[0].t - 1.0).abs() < 1e-5, "{:?}", h[0]);
}
