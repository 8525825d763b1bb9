//! A program of C API calls decoded from arbitrary bytes, and its checked execution.
//!
//! Shared by the fuzz target (`fuzz/fuzz_targets/c_api.rs`) and the regression tests
//! (`tests/fuzz_regressions.rs`), which include this file with `#[path]`, so a finding replays
//! exactly as the fuzzer ran it.
//!
//! [`decode`] turns any byte string into a [`Program`] (it never fails: missing bytes read as
//! zero). [`run`] executes it through `rtanim::ffi::rta_*`, exactly as C calls them, on two
//! contexts: the *main* one gets every call, the *shadow* one only the calls that succeeded on
//! the main one. It panics (a fuzzer crash) when an invariant breaks:
//!
//! - every status is a valid `RtaStatus`, and `RTA_ERROR_INTERNAL` (a caught panic) or
//!   `RTA_ERROR_OUT_OF_MEMORY` (inputs stay far below any memory limit) never appears;
//! - a model of the scene (ids, open object, matrix stack depth, committed instances) predicts
//!   whether a call must fail (NULL pointers, bad enums, unknown ids, wrong state, NaN/inf
//!   values, singular matrices, bad counts or flags, misaligned or overlapping arrays), must
//!   succeed, or may go either way (matrices near the singular or overflow limits); a failure
//!   must have one of the statuses the problems call for;
//! - a failed call leaves a non-empty `rta_last_error`, writes none of its outputs, and
//!   changes nothing: the shadow context, which never saw it, returns the same statuses, ids
//!   and hits; a successful call leaves the previous message in place;
//! - hits are well formed: `t` finite in `(tnear, tfar)`, ids of an instance of the committed
//!   frame and a triangle of its object, barycentrics in the triangle, a unit normal; misses
//!   have `t = INFINITY` and `RTA_INVALID_ID` ids; untraceable rays miss;
//! - `rta_trace`, `rta_occluded`, `rta_trace_packet` and `rta_occluded_packet` agree on the
//!   same rays (same `t` bit for bit; different ids only for an exact tie), packets at odd
//!   addresses give the same results, and packet lanes past `count` are never written;
//! - the `_masked` calls (a sample of each tracing op's rays, with a ray mask from the input)
//!   agree with each other and the shadow context as those do, give the unmasked results when
//!   the mask hides no instance, and never report an instance the mask hides (mask 0 hides one
//!   from the unmasked calls too) nor a triangle its object's filter (as of the commit)
//!   rejects; the brute-force reference leaves both out;
//! - the driver's filters are called only during tracing calls, with a candidate of an
//!   instance of the committed frame that has this filter and is seen by the call's mask, and
//!   with one of the call's rays whose `tfar` is the candidate's `t` (check `filter-ray`: the
//!   ray is the caller's, bit for bit);
//! - the main context's error callback is called once per failed call, with its status and
//!   the message `rta_last_error` then returns, and never for a successful one.
//!
//! Set `RTANIM_FUZZ_LOG=1` to print every call with its status to stderr, and
//! `RTANIM_FUZZ_IGNORE=check,...` to skip named checks (`unit-normal`, `finite-stats`,
//! `tiny-direction`, `minus-infinity-tnear`, `negative-t`, `filter-ray`) while
//! fuzzing past a known, reported bug.

use std::collections::{BTreeMap, HashMap};
use std::ffi::{c_char, c_void, CStr};
use std::mem::size_of;
use std::ptr::{null, null_mut};
use std::rc::Rc;
use std::sync::{Arc, Mutex};

use rtanim::ffi::RtaStatus::{self, *};
use rtanim::ffi::*;

// ----- limits (keep one execution in the millisecond range and memory tiny) ----------------

/// Most rays of one tracing op that go through the `_masked` calls too (a sample of them).
pub const MASKED_RAYS: usize = 32;
/// Most operations decoded from one input.
pub const MAX_OPS: usize = 64;
/// Most vertices pushed by one program (all objects together).
pub const MAX_TOTAL_VERTICES: usize = 60_000;
/// Most triangles of one generated soup.
pub const MAX_SOUP_TRIANGLES: usize = 2048;
/// Matrix stack depth the library promises to support (`rta_push_matrix` fails beyond).
pub const STACK_LIMIT: usize = 1024;
/// Largest `build_threads` `rta_context_new` accepts.
pub const MAX_BUILD_THREADS: u32 = 1024;

// ----- the program ---------------------------------------------------------------------------

/// Refers to an object or instance id: one issued so far (`Known(k)`: the k-th, modulo their
/// number; `Last`: the newest), the next one not issued yet, `RTA_INVALID_ID`, or any value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IdRef {
    Known(u8),
    Last,
    Next,
    Invalid,
    Raw(u32),
}

/// How an array argument is passed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Arr {
    /// A properly aligned buffer holding the elements.
    Valid,
    /// NULL, with this count instead of the real one.
    Null(u32),
    /// The elements one byte past an aligned address (the library must reject it).
    Misaligned,
}

/// How an output pointer (`out_object`, `out_instance`) or a matrix pointer is passed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ptr {
    Valid,
    Null,
    /// At an odd address: documented to work (unaligned reads and writes).
    Odd(u8),
}

/// A 3x4 row-major matrix and how it is passed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mat {
    pub rows: [f32; 12],
    pub ptr: Ptr,
}

/// New vertices for `rta_update_vertices`.
#[derive(Clone, Debug, PartialEq)]
pub enum Update {
    /// The object's current vertices moved by up to `2^amp_exp` per coordinate (computed at
    /// run time, so the count matches); `poison` puts a NaN/inf into vertex `poison.1`.
    Jitter {
        seed: u32,
        amp_exp: i8,
        poison: Option<(f32, u16)>,
        arr: Arr,
    },
    /// Explicit vertices, usually of the wrong count.
    Explicit { xyz: Vec<f32>, arr: Arr },
}

/// Which tracing call a bad argument goes to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Call {
    Trace,
    Occluded,
    TracePacket,
    OccludedPacket,
}

/// A bad argument for one tracing call (`None` in [`Op::Trace`]: all four calls, checked
/// against each other).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BadTrace {
    NullRays,
    NullOut,
    MisalignedRays,
    MisalignedOut,
    /// Output array overlapping the rays.
    Overlap,
    /// A count whose byte size cannot exist, with real buffers.
    Count(usize),
    /// Packet `count` field (0 or past `RTA_PACKET_MAX` must fail).
    PacketCount(u32),
    /// Unknown flag bits.
    Flags(u32),
}

/// A hit filter the driver gives objects (`rta_object_set_filter`): which triangles it
/// rejects, by index alone, so that its answers are deterministic as the API requires and the
/// model knows them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Filter {
    /// Accepts every candidate: results must be those without a filter.
    AcceptAll,
    /// Rejects every candidate: the object is invisible.
    RejectAll,
    /// Rejects the triangles whose index is `residue` modulo `modulus`.
    RejectMod { modulus: u32, residue: u32 },
}

impl Filter {
    pub fn accepts(&self, prim: u32) -> bool {
        match *self {
            Filter::AcceptAll => true,
            Filter::RejectAll => false,
            Filter::RejectMod { modulus, residue } => prim % modulus != residue,
        }
    }
}

#[derive(Clone, Debug)]
pub enum Op {
    /// `rta_begin_object`, and if it succeeds, `rta_object_set_filter` on the open object
    /// with `filter` (nothing for `None`).
    BeginObject {
        accel: u32,
        motion: u32,
        out: Ptr,
        filter: Option<Filter>,
    },
    PushTriangles {
        xyz: Vec<f32>,
        xyz_arr: Arr,
        idx: Vec<u32>,
        idx_arr: Arr,
    },
    EndObject,
    UpdateVertices {
        object: IdRef,
        update: Update,
    },
    DeleteObject(IdRef),
    SetBuild {
        object: IdRef,
        build: u32,
    },
    SetUpdate {
        object: IdRef,
        update: u32,
    },
    SetRebuildThreshold {
        object: IdRef,
        factor: f32,
    },
    ObjectStats {
        object: IdRef,
        out: Ptr,
    },
    LoadIdentity,
    LoadMatrix(Mat),
    MultMatrix(Mat),
    Translate([f32; 3]),
    Rotate(f32, [f32; 3]),
    Scale([f32; 3]),
    /// `n` calls of `rta_push_matrix` (enough to reach the depth limit).
    PushMatrix(u16),
    PopMatrix,
    /// `rta_instantiate`, and if it succeeds, `rta_set_instance_mask` on the new instance
    /// with `mask`.
    Instantiate {
        object: IdRef,
        out: Ptr,
        mask: Option<u32>,
    },
    SetTransform {
        instance: IdRef,
        m: Mat,
    },
    RemoveInstance(IdRef),
    /// `rta_set_instance_mask`.
    SetInstanceMask {
        instance: IdRef,
        mask: u32,
    },
    /// `rta_object_set_filter` with the driver's filter `filter`, or NULL (`None`).
    SetFilter {
        object: IdRef,
        filter: Option<Filter>,
    },
    EndFrame,
    /// Rays through all four tracing calls and their `_masked` forms (`bad: None`), or one
    /// call with a bad argument.
    /// `flags` go to the call(s); `packet_offsets` place the packet and its output at odd
    /// addresses.
    Trace {
        rays: Vec<RtaRay>,
        flags: u32,
        /// The `_masked` calls' mask (they run after the unmasked ones, on the same rays).
        ray_mask: u32,
        packet_flags: u32,
        packet_offsets: (u8, u8),
        bad: Option<(Call, BadTrace)>,
    },
    /// Entry point number `which` called with a NULL context (and otherwise valid arguments).
    NullContext(u8),
    /// `rta_context_new` with more threads than allowed.
    BadContext(u32),
}

#[derive(Clone, Debug)]
pub struct Program {
    pub build_threads: u32,
    pub ops: Vec<Op>,
}

// ----- decoding ------------------------------------------------------------------------------

/// Reads bytes; past the end everything reads as zero.
struct Bytes<'a> {
    data: &'a [u8],
    pos: usize,
}

/// Floats that are interesting for a ray tracer, picked by one byte.
const SPECIAL: [f32; 32] = [
    0.0,
    -0.0,
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    1e10,
    -1e10,
    4e9,
    1e19,
    -1e19,
    3e38,
    -3e38,
    f32::MAX,
    f32::MIN_POSITIVE,
    1e-15,
    -1e-15,
    1e-20,
    1e-30,
    1e-40, // subnormal
    -1e-40,
    1e5,
    1e-5,
    0.5,
    1.0,
    -1.0,
    2.0,
    1e30,
    -1e30,
    1e20,
    1.000_000_1,
    0.999_999_94,
    65536.0,
];

impl<'a> Bytes<'a> {
    fn new(data: &'a [u8]) -> Self {
        Self { data, pos: 0 }
    }
    fn done(&self) -> bool {
        self.pos >= self.data.len()
    }
    fn u8(&mut self) -> u8 {
        let b = self.data.get(self.pos).copied().unwrap_or(0);
        self.pos += 1;
        b
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
    }
    /// A small exponent: mostly -2..=5, sometimes -64..=62.
    fn exp(&mut self) -> i8 {
        let b = self.u8();
        if b < 192 {
            (b % 8) as i8 - 2
        } else {
            ((b as i32 - 224) * 2) as i8
        }
    }
    /// Mostly multiples of 1/8 in [-13, 12.875], sometimes a special value, sometimes any bits.
    fn f32(&mut self) -> f32 {
        let t = self.u8();
        match t {
            0..=207 => (t as i32 - 104) as f32 / 8.0,
            208..=239 => SPECIAL[(t - 208) as usize],
            _ => f32::from_bits(self.u32()),
        }
    }
    fn vec3(&mut self) -> [f32; 3] {
        [self.f32(), self.f32(), self.f32()]
    }
    fn id(&mut self) -> IdRef {
        match self.u8() {
            b @ 0..=199 => IdRef::Known(b),
            200..=209 => IdRef::Last,
            210..=219 => IdRef::Next,
            220..=239 => IdRef::Invalid,
            _ => IdRef::Raw(self.u32()),
        }
    }
    /// A count for a NULL array: 0, small, or huge.
    /// An enum value: mostly `0..n` (the last one or two invalid), sometimes any.
    fn small_enum(&mut self, n: u8) -> u32 {
        match self.u8() {
            b @ 0..=239 => (b % n) as u32,
            _ => self.u32(),
        }
    }
    /// An instance mask: mostly one of `mask_choice`'s, which rays pick from too, sometimes
    /// any bits.
    fn mask(&mut self) -> u32 {
        match self.u8() {
            v @ 0..=127 => mask_choice(v),
            _ => self.u32(),
        }
    }
    /// A filter, or None (remove it).
    fn filter(&mut self) -> Option<Filter> {
        let r = self.u8();
        match r % 8 {
            0 | 1 => None,
            2 => Some(Filter::AcceptAll),
            3 => Some(Filter::RejectAll),
            _ => {
                let modulus = 2 + (r >> 3) as u32 % 3;
                Some(Filter::RejectMod {
                    modulus,
                    residue: (r >> 5) as u32 % modulus,
                })
            }
        }
    }
    fn null_count(&mut self) -> u32 {
        match self.u8() % 4 {
            0 => 0,
            1 => 1 + self.u8() as u32,
            2 => u32::MAX,
            _ => self.u32(),
        }
    }
    fn arr(&mut self) -> Arr {
        match self.u8() % 16 {
            0 => Arr::Null(self.null_count()),
            1 => Arr::Misaligned,
            _ => Arr::Valid,
        }
    }
    fn ptr(&mut self) -> Ptr {
        self.ptr_and_spare().0
    }
    /// `ptr`, and the four high bits of its byte, which it does not use.
    fn ptr_and_spare(&mut self) -> (Ptr, u8) {
        let v = self.u8();
        let p = match v % 16 {
            0 => Ptr::Null,
            1 => Ptr::Odd(1 + self.u8() % 3),
            _ => Ptr::Valid,
        };
        (p, v >> 4)
    }
    fn mat(&mut self) -> Mat {
        let style = self.u8() % 8;
        let rows = match style {
            // Any entries.
            1 => std::array::from_fn(|_| self.f32()),
            // Singular for sure: a zero row or a zero column of the linear part.
            2 => {
                let mut m = trs(self);
                let k = (self.u8() % 6) as usize;
                for j in 0..3 {
                    if k < 3 {
                        m[4 * k + j] = 0.0;
                    } else {
                        m[4 * j + (k - 3)] = 0.0;
                    }
                }
                m
            }
            // Scales of extreme size, maybe different per axis.
            3 => {
                let mut m = IDENTITY;
                for k in 0..3 {
                    let e = self.exp() as i32;
                    m[5 * k] = 2f32.powi(e) * if self.u8() & 1 == 0 { 1.0 } else { -1.0 };
                }
                m[3] = self.f32();
                m
            }
            // Rank 2: two equal rows.
            4 => {
                let mut m = trs(self);
                for j in 0..3 {
                    m[4 + j] = m[j];
                }
                m
            }
            _ => trs(self),
        };
        Mat {
            rows,
            ptr: self.ptr(),
        }
    }
    fn rays(&mut self) -> Vec<RtaRay> {
        if self.u8().is_multiple_of(4) {
            let n = (self.u8() % 9) as usize;
            (0..n)
                .map(|_| {
                    let (o, tnear, d, tfar) = (self.vec3(), self.f32(), self.vec3(), self.f32());
                    ray(o, d, tnear, tfar)
                })
                .collect()
        } else {
            let (seed, n, exp, style) = (self.u32(), self.u8() as usize + 1, self.exp(), self.u8());
            fan(seed, n, exp, style)
        }
    }
}

/// A mask for instances and rays, picked by the low 7 bits of `v`: 0 gives all ones (what
/// the calls without a mask use, so that a zero byte changes nothing), then mostly masks of
/// the low four bits (0 included), so that an instance's and a ray's mask share a bit about
/// half the time, and each single bit and each all-but-one-bit mask, so that every bit counts.
pub fn mask_choice(v: u8) -> u32 {
    match v & 127 {
        0 => u32::MAX,
        16 => 0,
        v @ 17..=48 => 1 << (v - 17),
        v @ 49..=80 => !(1 << (v - 49)),
        v => (v & 15) as u32,
    }
}

/// The instance mask a spare nibble `h` of an instantiation's bytes gives it: none (0: the
/// mask stays all ones, as inputs written before masks had it), else the mask `h`, one of the
/// masks of the low four bits, which `mask_choice` gives most rays. Never 0, so that such
/// masks hide an instance from some masked rays but from no unmasked one, and the unmasked
/// calls' checks see every instance they saw before masks.
fn spare_mask(h: u8) -> Option<u32> {
    (h & 15 != 0).then_some((h & 15) as u32)
}

/// The filter a spare nibble `h` of an object's bytes gives it: none for 0..=11 (so that most
/// objects, and those of inputs with zero bits there, stay unfiltered), else one that
/// rejects every third, every other or every fourth triangle, or none (AcceptAll; never
/// RejectAll here, which would hide the object from the unmasked calls' checks).
fn spare_filter(h: u8) -> Option<Filter> {
    match h & 15 {
        12 => Some(Filter::RejectMod {
            modulus: 3,
            residue: 0,
        }),
        13 => Some(Filter::RejectMod {
            modulus: 2,
            residue: 1,
        }),
        14 => Some(Filter::AcceptAll),
        15 => Some(Filter::RejectMod {
            modulus: 4,
            residue: 3,
        }),
        _ => None,
    }
}

pub const IDENTITY: [f32; 12] = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0];

/// Rotation (degrees about an axis), per-axis scale and translation as 3x4 rows: T * R * S.
fn trs(b: &mut Bytes) -> [f32; 12] {
    let deg = b.f32() * 30.0;
    let axis = b.vec3();
    let s: [f32; 3] = std::array::from_fn(|_| {
        let v = b.u8();
        if v < 224 {
            ((v % 16) as f32 - 7.5) / 4.0
        } else {
            SPECIAL[(v - 224) as usize]
        }
    });
    let t = b.vec3();
    let len = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    let a = if len > 0.0 && len.is_finite() {
        [axis[0] / len, axis[1] / len, axis[2] / len]
    } else {
        [0.0, 0.0, 1.0]
    };
    let (sn, cs) = deg.to_radians().sin_cos();
    let c1 = 1.0 - cs;
    let r = [
        [
            cs + a[0] * a[0] * c1,
            a[0] * a[1] * c1 - a[2] * sn,
            a[0] * a[2] * c1 + a[1] * sn,
        ],
        [
            a[1] * a[0] * c1 + a[2] * sn,
            cs + a[1] * a[1] * c1,
            a[1] * a[2] * c1 - a[0] * sn,
        ],
        [
            a[2] * a[0] * c1 - a[1] * sn,
            a[2] * a[1] * c1 + a[0] * sn,
            cs + a[2] * a[2] * c1,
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

/// Deterministic generator (splitmix64) for the generated geometry and rays.
pub struct Rng(pub u64);

impl Rng {
    pub fn u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f32 {
        (self.u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    /// Uniform in [-1, 1).
    pub fn sym(&mut self) -> f32 {
        2.0 * self.unit() - 1.0
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.u64() % n.max(1) as u64) as usize
    }
}

pub fn ray(o: [f32; 3], d: [f32; 3], tnear: f32, tfar: f32) -> RtaRay {
    RtaRay {
        org_x: o[0],
        org_y: o[1],
        org_z: o[2],
        tnear,
        dir_x: d[0],
        dir_y: d[1],
        dir_z: d[2],
        tfar,
    }
}

/// `n` triangles in the box `[-s, s]^3`, `s = 2^exp`, as (xyz, indices). Styles: separate
/// triangles, a height-field grid with shared vertices, copies of one triangle (equal
/// centroids), and a mix with degenerate and box-spanning triangles.
pub fn soup(seed: u32, n: usize, exp: i8, style: u8) -> (Vec<f32>, Vec<u32>) {
    let mut rng = Rng(seed as u64 ^ 0x5EED_0000);
    let s = 2f32.powi(exp as i32);
    let mut xyz = Vec::new();
    let mut idx = Vec::new();
    match style % 4 {
        1 => {
            let k = ((n as f32 / 2.0).sqrt() as usize).max(1) + 1; // k >= 2
            for i in 0..k {
                for j in 0..k {
                    let (x, z) = (i as f32 / (k - 1) as f32, j as f32 / (k - 1) as f32);
                    xyz.extend([
                        (2.0 * x - 1.0) * s,
                        0.3 * s * rng.sym(),
                        (2.0 * z - 1.0) * s,
                    ]);
                }
            }
            for i in 0..k - 1 {
                for j in 0..k - 1 {
                    let a = (i * k + j) as u32;
                    let (b, c, d) = (a + 1, a + k as u32, a + k as u32 + 1);
                    idx.extend([a, b, c, b, d, c]);
                }
            }
            idx.truncate(3 * n);
        }
        _ => {
            let first: [f32; 9] = std::array::from_fn(|_| s * rng.sym());
            for t in 0..n {
                let c = [s * rng.sym(), s * rng.sym(), s * rng.sym()];
                let size = s * (0.02 + 0.3 * rng.unit());
                let mut v: [f32; 9] = std::array::from_fn(|k| c[k % 3] + size * rng.sym());
                match style % 4 {
                    2 => v = first,
                    3 if t % 4 == 1 => {
                        let first_vertex = [v[0], v[1], v[2]];
                        v[6..9].copy_from_slice(&first_vertex);
                    }
                    3 if t % 4 == 2 => {
                        for k in 0..3 {
                            v[6 + k] = 0.5 * (v[k] + v[3 + k]);
                        }
                    }
                    3 if t % 4 == 3 => v = std::array::from_fn(|_| s * rng.sym()),
                    _ => {}
                }
                xyz.extend(v);
                let b = 3 * t as u32;
                idx.extend([b, b + 1, b + 2]);
            }
        }
    }
    (xyz, idx)
}

/// `n` rays from a sphere of radius `3s` toward random points of `[-s, s]^3`, `s = 2^exp`,
/// with unnormalised directions. `style` picks the intervals and whether some rays are
/// degenerate (zero or NaN direction, NaN origin, empty interval).
pub fn fan(seed: u32, n: usize, exp: i8, style: u8) -> Vec<RtaRay> {
    let mut rng = Rng(seed as u64 ^ 0xFA11_0000);
    let s = 2f32.powi(exp as i32);
    (0..n)
        .map(|i| {
            let o = [
                3.0 * s * rng.sym(),
                3.0 * s * rng.sym(),
                3.0 * s * rng.sym(),
            ];
            let p = [s * rng.sym(), s * rng.sym(), s * rng.sym()];
            let len = 0.2 + 3.0 * rng.unit();
            let mut d = [
                (p[0] - o[0]) * len,
                (p[1] - o[1]) * len,
                (p[2] - o[2]) * len,
            ];
            let (mut tnear, mut tfar) = match style % 4 {
                0 => (0.0, f32::INFINITY),
                1 => {
                    let a = rng.unit();
                    (a, a + 0.1 + rng.unit())
                }
                2 => (f32::NEG_INFINITY, f32::INFINITY),
                _ => (-rng.unit(), 0.5 + rng.unit()),
            };
            if style & 4 != 0 && i % 5 == 4 {
                match rng.below(8) {
                    // Tiny but valid directions: hits lie at t ~ 1e31 or 1e36.
                    6 => d = d.map(|c| c * 1e-31),
                    7 => d = d.map(|c| c * 1e-36),
                    0 => d = [0.0; 3],
                    1 => d[rng.below(3)] = f32::NAN,
                    2 => tnear = f32::NAN,
                    3 => tfar = tnear,
                    4 => (tnear, tfar) = (tfar, tnear),
                    _ => d = [0.0, 0.0, 1e-30],
                }
            }
            ray(o, d, tnear, tfar)
        })
        .collect()
}

/// Decodes any bytes into a program.
pub fn decode(data: &[u8]) -> Program {
    let mut b = Bytes::new(data);
    let build_threads = 1 + (b.u8() % 2) as u32;
    let mut ops = Vec::new();
    let mut vertices = 0usize;
    while !b.done() && ops.len() < MAX_OPS {
        // The op byte's top three bits are not part of the code; codes that repeat another
        // (24-26) give some of their values to the newer calls instead.
        let byte = b.u8();
        let code = byte % 32;
        match code {
            0 => {
                let accel = b.small_enum(5);
                let motion = b.small_enum(4);
                let (out, spare) = b.ptr_and_spare();
                ops.push(Op::BeginObject {
                    accel,
                    motion,
                    out,
                    filter: spare_filter(spare),
                });
            }
            1 => {
                let nv = (b.u8() % 17) as usize;
                let xyz: Vec<f32> = (0..3 * nv).map(|_| b.f32()).collect();
                let nt = (b.u8() % 17) as usize;
                let idx = (0..3 * nt)
                    .map(|_| match b.u8() {
                        i @ 0..=239 => i as u32 % nv.max(1) as u32,
                        240..=247 => nv as u32,
                        248..=251 => u32::MAX,
                        _ => b.u32(),
                    })
                    .collect();
                vertices += nv;
                ops.push(Op::PushTriangles {
                    xyz,
                    xyz_arr: b.arr(),
                    idx,
                    idx_arr: b.arr(),
                });
            }
            2 | 24 => {
                let seed = b.u32();
                let n = match b.u8() {
                    0..=223 => b.u8() as usize,
                    _ => b.u16() as usize % (MAX_SOUP_TRIANGLES + 1),
                };
                let (exp, style) = (b.exp(), b.u8());
                if vertices + 3 * n > MAX_TOTAL_VERTICES {
                    continue;
                }
                let (xyz, idx) = soup(seed, n, exp, style);
                vertices += xyz.len() / 3;
                ops.push(Op::PushTriangles {
                    xyz,
                    xyz_arr: Arr::Valid,
                    idx,
                    idx_arr: Arr::Valid,
                });
            }
            3 => ops.push(Op::EndObject),
            4 => {
                let object = b.id();
                let update = if b.u8() % 8 < 6 {
                    let (seed, amp_exp) = (b.u32(), b.exp());
                    let poison = b
                        .u8()
                        .is_multiple_of(8)
                        .then(|| (SPECIAL[2 + (b.u8() % 3) as usize], b.u16()));
                    Update::Jitter {
                        seed,
                        amp_exp,
                        poison,
                        arr: b.arr(),
                    }
                } else {
                    let nv = (b.u8() % 9) as usize;
                    Update::Explicit {
                        xyz: (0..3 * nv).map(|_| b.f32()).collect(),
                        arr: b.arr(),
                    }
                };
                ops.push(Op::UpdateVertices { object, update });
            }
            5 => ops.push(Op::DeleteObject(b.id())),
            6 => ops.push(Op::LoadIdentity),
            7 => ops.push(Op::LoadMatrix(b.mat())),
            8 => ops.push(Op::MultMatrix(b.mat())),
            9 => ops.push(Op::Translate(b.vec3())),
            10 => ops.push(Op::Rotate(b.f32() * 15.0, b.vec3())),
            11 => ops.push(Op::Scale(b.vec3())),
            12 => {
                let n = match b.u8() {
                    0..=239 => 1,
                    240..=247 => STACK_LIMIT as u16,
                    _ => STACK_LIMIT as u16 + 2,
                };
                ops.push(Op::PushMatrix(n));
            }
            13 => ops.push(Op::PopMatrix),
            // Half of code 25's bytes (153, 185, 217, 249), so that inputs that never used them
            // decode as before.
            25 if byte >= 128 => ops.push(Op::SetInstanceMask {
                instance: b.id(),
                mask: b.mask(),
            }),
            // Likewise half of code 26's (154, 186, 218, 250), which means rta_end_frame as 17
            // does otherwise.
            26 if byte >= 128 => ops.push(Op::SetFilter {
                object: b.id(),
                filter: b.filter(),
            }),
            14 | 25 => {
                let object = b.id();
                let (out, spare) = b.ptr_and_spare();
                ops.push(Op::Instantiate {
                    object,
                    out,
                    mask: spare_mask(spare),
                })
            }
            15 => ops.push(Op::SetTransform {
                instance: b.id(),
                m: b.mat(),
            }),
            16 => ops.push(Op::RemoveInstance(b.id())),
            17 | 26 => ops.push(Op::EndFrame),
            21 => ops.push(Op::NullContext(b.u8())),
            27 => ops.push(Op::SetBuild {
                object: b.id(),
                // 0..5 and the kd-tree's and the grid's builders.
                build: match b.small_enum(10) {
                    6 => RTA_BUILD_KD_EXACT_SAH,
                    7 => RTA_BUILD_KD_BINNED_SAH,
                    8 => RTA_BUILD_GRID_BOUNDS,
                    9 => RTA_BUILD_GRID_OVERLAP,
                    v => v,
                },
            }),
            28 => ops.push(Op::SetUpdate {
                object: b.id(),
                update: b.small_enum(6),
            }),
            29 => {
                let object = b.id();
                let f = b.f32();
                // Mostly factors >= 1 (valid), else anything.
                let factor = if b.u8() < 192 { 1.0 + f.abs() } else { f };
                ops.push(Op::SetRebuildThreshold { object, factor });
            }
            30 => ops.push(Op::ObjectStats {
                object: b.id(),
                out: b.ptr(),
            }),
            22 => ops.push(Op::BadContext(MAX_BUILD_THREADS + 1 + b.u32() % 4096)),
            23 => {
                // A whole object in one go: begin, a soup, end, instantiate, commit.
                let (motion, seed, n, exp, style) = (
                    (b.u8() % 3) as u32,
                    b.u32(),
                    b.u8() as usize * 4,
                    b.exp(),
                    b.u8(),
                );
                if vertices + 3 * n > MAX_TOTAL_VERTICES {
                    continue;
                }
                let (xyz, idx) = soup(seed, n, exp, style);
                vertices += xyz.len() / 3;
                ops.extend([
                    Op::BeginObject {
                        // Half of the whole objects are BVHs, a quarter kd-trees, a quarter grids.
                        accel: match seed % 4 {
                            2 => RTA_ACCEL_KDTREE,
                            3 => RTA_ACCEL_GRID,
                            _ => RTA_ACCEL_BVH,
                        },
                        motion,
                        out: Ptr::Valid,
                        // A quarter of the whole objects get a filter (style bits 2 and 3),
                        // picked by the seed's top bits.
                        filter: if style & 12 == 12 {
                            spare_filter(12 + (seed >> 30) as u8)
                        } else {
                            None
                        },
                    },
                    Op::PushTriangles {
                        xyz,
                        xyz_arr: Arr::Valid,
                        idx,
                        idx_arr: Arr::Valid,
                    },
                    Op::EndObject,
                    Op::Instantiate {
                        object: IdRef::Last,
                        out: Ptr::Valid,
                        // The style byte's high bits (soup reads the low two).
                        mask: spare_mask(style >> 4),
                    },
                    Op::EndFrame,
                ]);
            }
            _ => {
                // 18..=20, 31: tracing, where most invariants are checked.
                let rays = b.rays();
                let f = b.u8();
                let flags = if f < 248 { (f & 1) as u32 } else { b.u32() };
                // The rest of the flags byte (unused before) picks the ray mask of the masked
                // calls: a zero byte gives all ones.
                let ray_mask = mask_choice(f >> 1);
                let pf = b.u8();
                let packet_flags = (pf & 1) as u32;
                let packet_offsets = if pf & 0x30 == 0x30 {
                    (b.u8() % 4, b.u8() % 4)
                } else {
                    (0, 0)
                };
                let bad = if b.u8().is_multiple_of(4) {
                    let call = match b.u8() % 4 {
                        0 => Call::Trace,
                        1 => Call::Occluded,
                        2 => Call::TracePacket,
                        _ => Call::OccludedPacket,
                    };
                    let what = match b.u8() % 8 {
                        0 => BadTrace::NullRays,
                        1 => BadTrace::NullOut,
                        2 => BadTrace::MisalignedRays,
                        3 => BadTrace::MisalignedOut,
                        4 => BadTrace::Overlap,
                        5 => BadTrace::Count(match b.u8() % 4 {
                            0 => usize::MAX,
                            1 => usize::MAX / 32 + 1,
                            2 => isize::MAX as usize + 1,
                            _ => 1 << 62,
                        }),
                        6 => BadTrace::PacketCount(match b.u8() % 4 {
                            0 => 0,
                            1 => RTA_PACKET_MAX as u32 + 1,
                            2 => u32::MAX,
                            _ => b.u32(),
                        }),
                        _ => BadTrace::Flags(b.u32() | 2),
                    };
                    Some((call, what))
                } else {
                    None
                };
                ops.push(Op::Trace {
                    rays,
                    flags,
                    ray_mask,
                    packet_flags,
                    packet_offsets,
                    bad,
                });
            }
        }
    }
    ops.truncate(MAX_OPS);
    Program { build_threads, ops }
}

// ----- the model -----------------------------------------------------------------------------

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ObjState {
    Open,
    Built,
    Deleted,
}

#[derive(Clone, Debug)]
struct ObjModel {
    state: ObjState,
    /// The engine in force (`RTA_ACCEL_AUTO` is the BVH).
    accel: u32,
    motion: u32,
    build: u32,
    update: u32,
    /// Vertices as last given (pending updates included) and triangles (global indices).
    vertices: Rc<Vec<[f32; 3]>>,
    indices: Rc<Vec<[u32; 3]>>,
    triangles: u32,
    /// As last set; applies from the next commit.
    filter: Option<Filter>,
}

#[derive(Clone, Debug)]
struct InstModel {
    object: u32,
    live: bool,
    transform: Mat64,
    /// As last set (all ones until then); applies from the next commit.
    mask: u32,
}

/// An instance of the committed frame, with its geometry as of the commit.
#[derive(Clone, Debug)]
struct Committed {
    object: u32,
    triangles: u32,
    transform: Mat64,
    vertices: Rc<Vec<[f32; 3]>>,
    indices: Rc<Vec<[u32; 3]>>,
    /// The instance's mask as of the commit: rays of mask `m` see it when `m & mask != 0`,
    /// so a mask of 0 hides it from the unmasked calls (mask all ones) too.
    mask: u32,
    /// Its object's filter as of the commit: the triangles it rejects are as if absent.
    filter: Option<Filter>,
}

impl Committed {
    fn seen_by(&self, ray_mask: u32) -> bool {
        self.mask & ray_mask != 0
    }
    fn accepts(&self, prim: u32) -> bool {
        self.filter.is_none_or(|f| f.accepts(prim))
    }
}

/// A 3x4 matrix in double precision; `tainted` when its value is not known closely enough to
/// predict whether products with it are accepted.
#[derive(Clone, Copy, Debug)]
struct Mat64 {
    m: [f64; 12],
    tainted: bool,
}

impl Mat64 {
    const IDENTITY: Mat64 = Mat64 {
        m: [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        tainted: false,
    };

    fn from_f32(m: &[f32; 12]) -> Self {
        Mat64 {
            m: m.map(|x| x as f64),
            tainted: false,
        }
    }

    fn mul(&self, o: &Mat64) -> Mat64 {
        let (a, b) = (&self.m, &o.m);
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
        Mat64 {
            m: r,
            tainted: self.tainted || o.tainted,
        }
    }

    /// Surely accepted as an instance transform: finite, far from overflow, and well
    /// conditioned by rotation-invariant measures (so that the library's single precision
    /// cannot judge it singular).
    fn surely_good(&self) -> bool {
        let m = &self.m;
        if self.tainted || !m.iter().all(|x| x.is_finite()) {
            return false;
        }
        let lin = |i: usize, j: usize| m[4 * i + j];
        let f = (0..3)
            .flat_map(|i| (0..3).map(move |j| (i, j)))
            .map(|(i, j)| lin(i, j) * lin(i, j))
            .sum::<f64>()
            .sqrt();
        let det = lin(0, 0) * (lin(1, 1) * lin(2, 2) - lin(1, 2) * lin(2, 1))
            - lin(0, 1) * (lin(1, 0) * lin(2, 2) - lin(1, 2) * lin(2, 0))
            + lin(0, 2) * (lin(1, 0) * lin(2, 1) - lin(1, 1) * lin(2, 0));
        let t = [m[3], m[7], m[11]]
            .iter()
            .fold(0.0f64, |a, x| a.max(x.abs()));
        (1e-9..=1e11).contains(&f)
            && t <= 1e11
            && det.abs() >= 1e-3 * f * f * f
            && det.abs() >= 1e-7 * f * f
    }
}

/// How far the library's object-space ray may lie from the exact one, as a world-space
/// distance per unit of the coordinates involved: the ray enters an instance through the
/// single-precision inverse of its single-precision matrix, so its origin and direction move
/// by a few ulps times the transform's condition (bounded by `Mat64::surely_good`). Rays
/// cross the identity unchanged, and the triangle test's exact re-evaluation is in double
/// precision: a few double-precision ulps of the coordinates there (docs/BAD_INPUT.md).
#[derive(Clone, Copy, Debug)]
struct Noise {
    per_unit: f64,
    translation: f64,
}

impl Noise {
    /// The distance for a ray from `org` meeting a triangle whose vertices lie within
    /// `reach` of it.
    fn distance(&self, org: [f64; 3], reach: f64) -> f64 {
        let o = org.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        self.per_unit * (o + self.translation + reach)
    }
}

fn longest_edge(v: &[[f64; 3]; 3]) -> f64 {
    let l = |a: [f64; 3], b: [f64; 3]| dot(sub(a, b), sub(a, b)).sqrt();
    l(v[0], v[1]).max(l(v[1], v[2])).max(l(v[2], v[0]))
}

impl Mat64 {
    fn noise(&self) -> Noise {
        let m = &self.m;
        if *m == Mat64::IDENTITY.m {
            return Noise {
                per_unit: 8.0 * (f64::EPSILON / 2.0),
                translation: 0.0,
            };
        }
        let lin = |i: usize, j: usize| m[4 * i + j];
        let f = (0..9)
            .map(|k| lin(k / 3, k % 3).powi(2))
            .sum::<f64>()
            .sqrt();
        let det = lin(0, 0) * (lin(1, 1) * lin(2, 2) - lin(1, 2) * lin(2, 1))
            - lin(0, 1) * (lin(1, 0) * lin(2, 2) - lin(1, 2) * lin(2, 0))
            + lin(0, 2) * (lin(1, 0) * lin(2, 1) - lin(1, 1) * lin(2, 0));
        // f^3 / det bounds the condition number's growth (at most 1e3 for a surely good
        // matrix); 8 ulps per operation chain.
        let condition = (f * f * f / det.abs()).max(1.0);
        Noise {
            per_unit: 8.0 * (f32::EPSILON as f64 / 2.0) * condition,
            translation: [m[3], m[7], m[11]]
                .iter()
                .fold(0.0f64, |a, x| a.max(x.abs())),
        }
    }

    fn apply(&self, p: [f32; 3]) -> [f64; 3] {
        let m = &self.m;
        let p = p.map(|x| x as f64);
        std::array::from_fn(|i| {
            m[4 * i] * p[0] + m[4 * i + 1] * p[1] + m[4 * i + 2] * p[2] + m[4 * i + 3]
        })
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Moller-Trumbore without the inside test: `(t, margin)`, the margin being the smallest
/// barycentric coordinate (negative outside); None for a ray parallel to the plane.
fn moller_trumbore(o: [f64; 3], d: [f64; 3], v: &[[f64; 3]; 3]) -> Option<(f64, f64)> {
    let (e1, e2) = (sub(v[1], v[0]), sub(v[2], v[0]));
    let p = cross(d, e2);
    let det = dot(e1, p);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let s = sub(o, v[0]);
    let u = dot(s, p) / det;
    let q = cross(s, e1);
    let v = dot(d, q) / det;
    let t = dot(e2, q) / det;
    t.is_finite().then_some((t, u.min(v).min(1.0 - u - v)))
}

/// Not a sliver: twice the area is not tiny against the longest edge squared, so barycentric
/// margins mean what they say in single precision too.
fn well_shaped(v: &[[f64; 3]; 3]) -> bool {
    let (e1, e2, e3) = (sub(v[1], v[0]), sub(v[2], v[0]), sub(v[2], v[1]));
    let n = cross(e1, e2);
    let longest = dot(e1, e1).max(dot(e2, e2)).max(dot(e3, e3));
    longest > 0.0 && dot(n, n).sqrt() > 1e-2 * longest
}

/// What the input matrix is for sure: NaN/inf entries or a zero row or column make it
/// singular whatever the rounding.
fn surely_bad(m: &[f32; 12]) -> bool {
    if !m.iter().all(|x| x.is_finite()) {
        return true;
    }
    (0..3).any(|i| (0..3).all(|j| m[4 * i + j] == 0.0))
        || (0..3).any(|j| (0..3).all(|i| m[4 * i + j] == 0.0))
}

#[derive(Default)]
struct Model {
    objects: BTreeMap<u32, ObjModel>,
    open: Option<u32>,
    instances: BTreeMap<u32, InstModel>,
    current: Option<Mat64>,
    stack: Vec<Mat64>,
    /// Instances of the committed frame by id.
    committed: BTreeMap<u32, Committed>,
}

fn resolve(r: IdRef, issued: &BTreeMap<u32, impl Sized>) -> u32 {
    match r {
        IdRef::Known(k) => issued
            .keys()
            .nth(k as usize % issued.len().max(1))
            .copied()
            .unwrap_or(0),
        IdRef::Last => issued.keys().next_back().copied().unwrap_or(0),
        IdRef::Next => issued.keys().next_back().map_or(0, |&k| k.wrapping_add(1)),
        IdRef::Invalid => RTA_INVALID_ID,
        IdRef::Raw(v) => v,
    }
}

// ----- expectations --------------------------------------------------------------------------

fn bit(s: RtaStatus) -> u32 {
    1 << (s as u32)
}

/// What a call may return: with problems, it must fail with one of their statuses; without,
/// it must succeed, unless a doubtful condition allows its status too.
#[derive(Default, Clone, Copy)]
struct Expect {
    problems: u32,
    doubtful: u32,
}

impl Expect {
    fn problem(&mut self, cond: bool, s: RtaStatus) -> &mut Self {
        if cond {
            self.problems |= bit(s);
        }
        self
    }
    fn doubt(&mut self, cond: bool, s: RtaStatus) -> &mut Self {
        if cond {
            self.doubtful |= bit(s);
        }
        self
    }
    fn check(&self, s: RtaStatus) -> Result<(), String> {
        let code = s as u32;
        if code > RTA_ERROR_INTERNAL as u32 {
            return Err(format!("returned {code}, not an RtaStatus"));
        }
        if s == RTA_ERROR_INTERNAL || s == RTA_ERROR_OUT_OF_MEMORY {
            return Err(format!("returned {s:?}"));
        }
        if self.problems != 0 {
            if s == RTA_OK {
                return Err(format!(
                    "succeeded, but must fail with one of {}",
                    names(self.problems | self.doubtful)
                ));
            }
            if (self.problems | self.doubtful) & bit(s) == 0 {
                return Err(format!(
                    "returned {s:?}, expected one of {}",
                    names(self.problems | self.doubtful)
                ));
            }
        } else if s != RTA_OK && self.doubtful & bit(s) == 0 {
            return Err(format!("returned {s:?}, but must succeed"));
        }
        Ok(())
    }
}

fn names(mask: u32) -> String {
    [
        RTA_OK,
        RTA_ERROR_INVALID_ARGUMENT,
        RTA_ERROR_INVALID_OPERATION,
        RTA_ERROR_OUT_OF_MEMORY,
        RTA_ERROR_UNKNOWN_ID,
        RTA_ERROR_INTERNAL,
    ]
    .iter()
    .filter(|s| mask & bit(**s) != 0)
    .map(|s| format!("{s:?}"))
    .collect::<Vec<_>>()
    .join("|")
}

// ----- buffers -------------------------------------------------------------------------------

/// Bytes at an 8-aligned address, plus an offset into them for misaligned arguments.
struct Buf {
    words: Vec<u64>,
    offset: usize,
}

impl Buf {
    fn new(bytes: usize, offset: usize, fill: u8) -> Self {
        let mut b = Buf {
            words: vec![0u64; (bytes + offset).div_ceil(8) + 1],
            offset,
        };
        b.bytes_mut().fill(fill);
        b
    }
    /// A copy of `items` at `offset` bytes past an aligned address.
    fn of<T: Copy>(items: &[T], offset: usize) -> Self {
        let n = std::mem::size_of_val(items);
        let mut b = Buf::new(n, offset, 0);
        // SAFETY: `items` is `n` readable bytes; the destination has `n + offset` bytes.
        unsafe { std::ptr::copy_nonoverlapping(items.as_ptr() as *const u8, b.ptr_mut::<u8>(), n) };
        b
    }
    fn bytes_mut(&mut self) -> &mut [u8] {
        // SAFETY: the words are plain bytes.
        unsafe {
            std::slice::from_raw_parts_mut(self.words.as_mut_ptr() as *mut u8, self.words.len() * 8)
        }
    }
    fn bytes(&self) -> &[u8] {
        // SAFETY: as above.
        unsafe {
            std::slice::from_raw_parts(self.words.as_ptr() as *const u8, self.words.len() * 8)
        }
    }
    fn ptr<T>(&self) -> *const T {
        // SAFETY: within the allocation.
        unsafe { (self.words.as_ptr() as *const u8).add(self.offset) as *const T }
    }
    fn ptr_mut<T>(&mut self) -> *mut T {
        // SAFETY: within the allocation.
        unsafe { (self.words.as_mut_ptr() as *mut u8).add(self.offset) as *mut T }
    }
    /// Element `i` of a `T` array at the offset, read unaligned.
    fn get<T: Copy>(&self, i: usize) -> T {
        // SAFETY: callers stay within the elements they allocated.
        unsafe { (self.ptr::<T>()).add(i).read_unaligned() }
    }
}

const JUNK: u8 = 0xA5;
const JUNK_ID: u32 = 0xA5A5_A5A5;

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

fn is_hit(h: &RtaHit) -> bool {
    h.instance_id != RTA_INVALID_ID
}

/// Whether the library must treat the ray as traceable (anything else misses).
fn traceable(r: &RtaRay) -> bool {
    let f = [r.org_x, r.org_y, r.org_z, r.dir_x, r.dir_y, r.dir_z];
    f.iter().all(|x| x.is_finite())
        && (r.dir_x != 0.0 || r.dir_y != 0.0 || r.dir_z != 0.0)
        && r.tnear < r.tfar
}

/// A direction so short that hits lie beyond `t = 1e20` or so.
fn tiny_direction(r: &RtaRay) -> bool {
    r.dir_x.abs().max(r.dir_y.abs()).max(r.dir_z.abs()) < 1e-20
}

/// The same results: equal bit for bit, or hits at the very same `t` on different
/// triangles (a tie, which traversal order may break either way).
fn same_result(a: &RtaHit, b: &RtaHit) -> bool {
    hit_bits(a) == hit_bits(b) || (is_hit(a) && is_hit(b) && a.t.to_bits() == b.t.to_bits())
}

fn packet_of(rays: &[RtaRay], flags: u32) -> Box<RtaPacket> {
    // SAFETY: all-zero bytes are a valid RtaPacket (integers and floats).
    let mut p: Box<RtaPacket> = Box::new(unsafe { std::mem::zeroed() });
    p.count = rays.len() as u32;
    p.flags = flags;
    for (i, r) in rays.iter().enumerate() {
        p.org_x[i] = r.org_x;
        p.org_y[i] = r.org_y;
        p.org_z[i] = r.org_z;
        p.dir_x[i] = r.dir_x;
        p.dir_y[i] = r.dir_y;
        p.dir_z[i] = r.dir_z;
        p.tnear[i] = r.tnear;
        p.tfar[i] = r.tfar;
    }
    p
}

/// Lane `i` of a packet result at any address.
fn packet_lane(out: &Buf, i: usize) -> RtaHit {
    let n = RTA_PACKET_MAX;
    let f = |k: usize| out.get::<f32>(k * n + i);
    let u = |k: usize| out.get::<u32>(k * n + i);
    RtaHit {
        t: f(0),
        u: f(1),
        v: f(2),
        ng_x: f(3),
        ng_y: f(4),
        ng_z: f(5),
        prim_id: u(6),
        object_id: u(7),
        instance_id: u(8),
    }
}

fn cstr(p: *const std::ffi::c_char) -> Result<String, String> {
    if p.is_null() {
        return Err("rta_last_error returned NULL".into());
    }
    // SAFETY: non-null and NUL-terminated per the API.
    Ok(unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
}

// ----- execution -----------------------------------------------------------------------------

/// What the driver's filters check their arguments against: the committed frame (instance id
/// to object, triangles, filter and mask) and the tracing call in progress (its ray mask, and
/// each of its rays' largest `tfar` by the bits of origin, direction and `tnear`). A filter
/// must not unwind into the library, so it records the first inconsistency here, and the
/// driver fails on it after the call (`Exec::filter_verdict`).
#[derive(Default)]
struct FilterCheck {
    frame: BTreeMap<u32, (u32, u32, Option<Filter>, u32)>,
    /// None outside tracing calls, where no filter may be called.
    call: Option<(u32, HashMap<[u32; 7], f32>)>,
    calls: usize,
    error: Option<String>,
    /// The check `filter-ray` is skipped (`RTANIM_FUZZ_IGNORE`).
    any_ray: bool,
}

fn ray_key(r: &RtaRay) -> [u32; 7] {
    [
        r.org_x, r.org_y, r.org_z, r.dir_x, r.dir_y, r.dir_z, r.tnear,
    ]
    .map(f32::to_bits)
}

/// A filter's user data: its rule, the object it was set on, the shared check.
struct FilterData {
    filter: Filter,
    object: u32,
    check: Arc<Mutex<FilterCheck>>,
}

/// The driver's `RtaFilterFn`: answers by `FilterData::filter` and checks its arguments.
unsafe extern "C" fn driver_filter(
    user: *mut c_void,
    ray: *const RtaRay,
    hit: *const RtaHit,
) -> u32 {
    // SAFETY: `user` is a FilterData the Exec keeps until the contexts are freed; the library
    // passes a valid ray and hit for the call's duration.
    let (d, r, h) = unsafe { (&*(user as *const FilterData), &*ray, &*hit) };
    let verdict = std::panic::catch_unwind(|| {
        let mut c = d.check.lock().unwrap_or_else(|e| e.into_inner());
        c.calls += 1;
        if c.error.is_none() {
            c.error = filter_problem(&c, d, r, h).map(|m| {
                format!(
                    "filter {:?} of object {}: {m}; ray {r:?}, hit {h:?}",
                    d.filter, d.object
                )
            });
        }
    });
    if verdict.is_err() {
        // Nothing may unwind into the library; a panic here is the driver's own bug.
        std::process::abort();
    }
    d.filter.accepts(h.prim_id) as u32
}

/// What is wrong with a filter's arguments, if anything: the candidate must be a triangle of
/// an instance of the committed frame that the call's ray mask sees, of the object the filter
/// was set on and which the frame has with this filter; the ray must be one of the call's
/// (as given, in world space) with `tfar` the candidate's `t`, inside the ray's interval.
fn filter_problem(c: &FilterCheck, d: &FilterData, r: &RtaRay, h: &RtaHit) -> Option<String> {
    let Some((mask, rays)) = &c.call else {
        return Some("called outside a tracing call".into());
    };
    let Some(&(object, triangles, filter, inst_mask)) = c.frame.get(&h.instance_id) else {
        return Some("instance_id is not an instance of the committed frame".into());
    };
    if h.object_id != d.object || object != d.object {
        return Some(format!(
            "object_id {} (the instance's object is {object}), but the filter was set on {}",
            h.object_id, d.object
        ));
    }
    if filter != Some(d.filter) {
        return Some(format!(
            "the committed frame gives the object the filter {filter:?}"
        ));
    }
    if inst_mask & mask == 0 {
        return Some(format!(
            "the instance's mask {inst_mask:#x} shares no bit with the ray mask {mask:#x}"
        ));
    }
    if h.prim_id >= triangles {
        return Some(format!("prim_id out of range for {triangles} triangles"));
    }
    if r.tfar.to_bits() != h.t.to_bits() {
        return Some("the ray's tfar is not the candidate's t".into());
    }
    const EPS: f32 = 1e-4;
    if !(h.t.is_finite() && h.t > r.tnear && h.u >= -EPS && h.v >= -EPS && h.u + h.v <= 1.0 + EPS) {
        return Some("t not finite beyond tnear, or (u, v) outside the triangle".into());
    }
    match rays.get(&ray_key(r)) {
        // (Check `filter-ray`.)
        None if c.any_ray => None,
        None => Some(format!(
            "the ray is none of the call's (origin, direction, tnear bit for bit){}",
            rays.keys()
                .find(|k| k[..6] == ray_key(r)[..6])
                .map_or(String::new(), |k| format!(
                    "; the call's ray of this origin and direction has tnear {:?}",
                    f32::from_bits(k[6])
                ))
        )),
        Some(&tfar) if h.t.partial_cmp(&tfar) != Some(std::cmp::Ordering::Less) => {
            Some(format!("t is not below the ray's tfar {tfar}"))
        }
        _ => None,
    }
}

/// What the main context's error callback saw: how many calls, and the last status and
/// message.
#[derive(Default)]
struct ErrorLog {
    count: usize,
    last: Option<(RtaStatus, String)>,
}

/// The driver's `RtaErrorFn`, on the main context: records into the `Mutex<ErrorLog>` at
/// `user`.
unsafe extern "C" fn record_error(user: *mut c_void, status: RtaStatus, message: *const c_char) {
    // SAFETY: `user` is the Exec's boxed log, alive until the contexts are freed; `message`
    // is NULL (which the check reports) or NUL-terminated during the call.
    let (log, msg) = unsafe {
        (
            &*(user as *const Mutex<ErrorLog>),
            cstr(message).unwrap_or_else(|_| "<NULL message>".into()),
        )
    };
    let mut l = log.lock().unwrap_or_else(|e| e.into_inner());
    l.count += 1;
    l.last = Some((status, msg));
}

/// Counts of what a run did, so tests can see that inputs reach the interesting paths.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Stats {
    pub calls: usize,
    pub failed: usize,
    pub objects: usize,
    pub frames: usize,
    pub rays: usize,
    pub hits: usize,
    /// Successful `rta_set_instance_mask` calls.
    pub masks: usize,
    /// Tracing ops whose ray mask hid instances the unmasked calls see.
    pub hiding_traces: usize,
    /// Successful `rta_object_set_filter` calls, and calls of the filters.
    pub filters: usize,
    pub filter_calls: usize,
}

/// Sums runs' counts (a trait, so the targets that do not sum have no unused code).
impl std::ops::AddAssign<&Stats> for Stats {
    fn add_assign(&mut self, o: &Stats) {
        self.calls += o.calls;
        self.failed += o.failed;
        self.objects += o.objects;
        self.frames += o.frames;
        self.rays += o.rays;
        self.hits += o.hits;
        self.masks += o.masks;
        self.hiding_traces += o.hiding_traces;
        self.filters += o.filters;
        self.filter_calls += o.filter_calls;
    }
}

struct Exec {
    main: *mut RtaContext,
    shadow: *mut RtaContext,
    model: Model,
    /// The main context's last failure message ("" before the first), and status.
    last_error: String,
    last_status: Option<RtaStatus>,
    log: bool,
    /// Names of checks to skip.
    ignore: Vec<String>,
    step: usize,
    stats: Stats,
    /// The filters' check, and every filter's user data: a frame may call a filter for as
    /// long as it is traced, so they go only after the contexts (see Drop).
    filter_check: Arc<Mutex<FilterCheck>>,
    // Boxed: the library holds their addresses, which a Vec's growth would move.
    #[allow(clippy::vec_box)]
    filter_data: Vec<Box<FilterData>>,
    /// The main context's error callback's record (boxed: the library holds its address).
    errors: Box<Mutex<ErrorLog>>,
}

impl Drop for Exec {
    fn drop(&mut self) {
        // SAFETY: both came from rta_context_new and are freed once.
        unsafe {
            rta_context_free(self.main);
            rta_context_free(self.shadow);
        }
    }
}

/// The checks listed in `RTANIM_FUZZ_IGNORE`.
fn ignored_by_env() -> &'static [String] {
    static LIST: std::sync::OnceLock<Vec<String>> = std::sync::OnceLock::new();
    LIST.get_or_init(|| {
        std::env::var("RTANIM_FUZZ_IGNORE")
            .unwrap_or_default()
            .split(',')
            .map(|s| s.trim().to_owned())
            .filter(|s| !s.is_empty())
            .collect()
    })
}

fn log_enabled() -> bool {
    static LOG: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *LOG.get_or_init(|| std::env::var_os("RTANIM_FUZZ_LOG").is_some_and(|v| v != "0"))
}

/// Runs a decoded program, panicking with a description when an invariant breaks.
pub fn run(p: &Program) -> Stats {
    run_ignoring(p, &[])
}

/// [`run`], skipping the named checks (as `RTANIM_FUZZ_IGNORE` does, which adds to them).
pub fn run_ignoring(p: &Program, ignore: &[&str]) -> Stats {
    // The one call that takes nothing: its string matches the header's version macros.
    // SAFETY: rta_version returns a static NUL-terminated string.
    let version = unsafe { std::ffi::CStr::from_ptr(rta_version()) };
    assert_eq!(
        version.to_str().ok(),
        Some(format!("{RTA_VERSION_MAJOR}.{RTA_VERSION_MINOR}.{RTA_VERSION_PATCH}").as_str()),
        "rta_version"
    );
    let main = rta_context_new(p.build_threads);
    let shadow = rta_context_new(p.build_threads);
    assert!(
        !main.is_null() && !shadow.is_null(),
        "rta_context_new({}) failed",
        p.build_threads
    );
    let mut ex = Exec {
        main,
        shadow,
        model: Model {
            current: Some(Mat64::IDENTITY),
            ..Default::default()
        },
        last_error: String::new(),
        last_status: None,
        log: log_enabled(),
        ignore: ignore
            .iter()
            .map(|s| s.to_string())
            .chain(ignored_by_env().iter().cloned())
            .collect(),
        step: 0,
        stats: Stats::default(),
        filter_check: Arc::default(),
        filter_data: Vec::new(),
        errors: Box::default(),
    };
    // Every failed call on the main context must call it once, with its status and message
    // (checked per call in `status`, and per op against the failures the driver counted).
    let user = &*ex.errors as *const Mutex<ErrorLog> as *mut c_void;
    // SAFETY: a live context; the log outlives it.
    let s = unsafe { rta_set_error_callback(main, Some(record_error), user) };
    assert_eq!(s, RTA_OK, "rta_set_error_callback");
    if ex.log {
        eprintln!("rta_context_new({}) x2 (main, shadow)", p.build_threads);
    }
    ex.filter_check.lock().expect("new").any_ray = ex.ignored("filter-ray");
    for (i, op) in p.ops.iter().enumerate() {
        ex.step = i;
        ex.op(op);
        ex.filter_verdict("the op's calls");
        let (count, last) = {
            let l = ex.errors.lock().unwrap_or_else(|e| e.into_inner());
            (l.count, l.last.as_ref().map(|x| x.0))
        };
        if count != ex.stats.failed || (count > 0 && last != ex.last_status) {
            ex.fail(
                "the op's calls",
                &format!(
                    "the error callback was called {count} times (last status {last:?}), but \
                     {} calls failed on the main context (last {:?})",
                    ex.stats.failed, ex.last_status
                ),
            );
        }
    }
    ex.stats.filter_calls = ex.filter_check.lock().map_or(0, |c| c.calls);
    ex.stats
}

/// Decodes and runs.
pub fn run_bytes(data: &[u8]) -> Stats {
    run(&decode(data))
}

impl Exec {
    fn ignored(&self, check: &str) -> bool {
        self.ignore.iter().any(|c| c == check)
    }

    fn fail(&self, what: &str, msg: &str) -> ! {
        panic!("op {}: {what}: {msg}", self.step);
    }

    /// Fails on what a filter found wrong with its arguments during the last call.
    fn filter_verdict(&self, what: &str) {
        let error = self.filter_check.lock().ok().and_then(|c| c.error.clone());
        if let Some(m) = error {
            self.fail(what, &m);
        }
    }

    /// Tells the filters the rays and mask of the tracing calls that follow (None: no
    /// tracing call until the next `arm`).
    fn arm(&self, call: Option<(&[RtaRay], u32)>) {
        let mut c = self.filter_check.lock().unwrap_or_else(|e| e.into_inner());
        c.call = call.map(|(rays, mask)| {
            let mut map: HashMap<[u32; 7], f32> = HashMap::new();
            // Only frames with a filter call one.
            if c.frame.values().any(|f| f.2.is_some()) {
                for r in rays {
                    let t = map.entry(ray_key(r)).or_insert(r.tfar);
                    *t = t.max(r.tfar);
                }
            }
            (mask, map)
        });
    }

    /// Checks a main-context status against the expectation and the error-message rules,
    /// updates the message record, and tells whether the call succeeded.
    fn status(&mut self, what: &str, s: RtaStatus, e: &Expect) -> bool {
        self.stats.calls += 1;
        self.filter_verdict(what);
        if self.log {
            eprintln!("op {}: {what} -> {s:?}", self.step);
        }
        if let Err(m) = e.check(s) {
            let err = cstr(unsafe { rta_last_error(self.main) }).unwrap_or_default();
            self.fail(what, &format!("{m} (rta_last_error: {err:?})"));
        }
        // SAFETY: main is live.
        let msg =
            cstr(unsafe { rta_last_error(self.main) }).unwrap_or_else(|m| self.fail(what, &m));
        if s == RTA_OK {
            if msg != self.last_error {
                self.fail(
                    what,
                    &format!(
                        "succeeded but rta_last_error changed from {:?} to {msg:?}",
                        self.last_error
                    ),
                );
            }
            let calls = self.errors.lock().map_or(0, |l| l.count);
            if calls != self.stats.failed {
                self.fail(what, "succeeded but called the error callback");
            }
            true
        } else {
            self.stats.failed += 1;
            self.last_status = Some(s);
            let got = self
                .errors
                .lock()
                .map(|l| (l.count, l.last.clone()))
                .unwrap_or_default();
            if got != (self.stats.failed, Some((s, msg.clone()))) {
                self.fail(
                    what,
                    &format!(
                        "failed with {s:?} and message {msg:?}; the error callback has {} calls \
                         for {} failures, the last with {:?}",
                        got.0, self.stats.failed, got.1
                    ),
                );
            }
            if msg.trim().is_empty() {
                self.fail(
                    what,
                    &format!("failed with {s:?} but rta_last_error is empty"),
                );
            }
            if self.log {
                eprintln!("    rta_last_error: {msg}");
            }
            self.last_error = msg;
            false
        }
    }

    /// The shadow context's status must equal the main context's success.
    fn shadow_ok(&self, what: &str, s: RtaStatus) {
        self.filter_verdict(what);
        if s != RTA_OK {
            // SAFETY: shadow is live.
            let msg = cstr(unsafe { rta_last_error(self.shadow) }).unwrap_or_default();
            self.fail(
                what,
                &format!(
                    "succeeded on the main context but returned {s:?} on the shadow context, \
                     which did not see the main context's failed calls, so one of those \
                     changed something ({msg})"
                ),
            );
        }
    }

    fn obj_id(&self, r: IdRef) -> u32 {
        resolve(r, &self.model.objects)
    }
    fn inst_id(&self, r: IdRef) -> u32 {
        resolve(r, &self.model.instances)
    }

    /// Problems of referring to object `id` by an editing call (instantiate, update, delete).
    fn object_problems(&self, id: u32, e: &mut Expect) {
        match self.model.objects.get(&id).map(|o| o.state) {
            None | Some(ObjState::Deleted) => e.problem(true, RTA_ERROR_UNKNOWN_ID),
            Some(ObjState::Open) => e.problem(true, RTA_ERROR_INVALID_OPERATION),
            Some(ObjState::Built) => e,
        };
    }

    fn op(&mut self, op: &Op) {
        match op {
            Op::BeginObject {
                accel,
                motion,
                out,
                filter,
            } => {
                if let (Some(id), Some(f)) = (self.begin_object(*accel, *motion, *out), filter) {
                    self.set_filter(id, Some(*f));
                }
            }
            Op::SetFilter { object, filter } => self.set_filter(self.obj_id(*object), *filter),
            Op::PushTriangles {
                xyz,
                xyz_arr,
                idx,
                idx_arr,
            } => self.push_triangles(xyz, *xyz_arr, idx, *idx_arr),
            Op::EndObject => self.end_object(),
            Op::UpdateVertices { object, update } => self.update_vertices(*object, update),
            Op::DeleteObject(r) => self.delete_object(*r),
            Op::SetBuild { object, build } => self.set_build(*object, *build),
            Op::SetUpdate { object, update } => self.set_update(*object, *update),
            Op::SetRebuildThreshold { object, factor } => {
                let id = self.obj_id(*object);
                let mut e = Expect::default();
                self.object_problems(id, &mut e);
                e.problem(
                    !(factor.is_finite() && *factor >= 1.0),
                    RTA_ERROR_INVALID_ARGUMENT,
                );
                let what = format!("rta_object_set_rebuild_threshold(ctx, {id}, {factor:?})");
                // SAFETY: live contexts.
                let s = unsafe { rta_object_set_rebuild_threshold(self.main, id, *factor) };
                if self.status(&what, s, &e) {
                    self.shadow_ok(&what, unsafe {
                        rta_object_set_rebuild_threshold(self.shadow, id, *factor)
                    });
                }
            }
            Op::ObjectStats { object, out } => self.object_stats(*object, *out),
            Op::LoadIdentity => {
                // SAFETY: live contexts.
                let s = unsafe { rta_load_identity(self.main) };
                if self.status("rta_load_identity", s, &Expect::default()) {
                    self.shadow_ok("rta_load_identity", unsafe {
                        rta_load_identity(self.shadow)
                    });
                    self.model.current = Some(Mat64::IDENTITY);
                }
            }
            Op::LoadMatrix(m) | Op::MultMatrix(m) => {
                self.matrix_op(matches!(op, Op::MultMatrix(_)), m)
            }
            Op::Translate(t) => self.transform_op(Xf::Translate(*t)),
            Op::Rotate(d, a) => self.transform_op(Xf::Rotate(*d, *a)),
            Op::Scale(s) => self.transform_op(Xf::Scale(*s)),
            Op::PushMatrix(n) => {
                for _ in 0..*n {
                    let mut e = Expect::default();
                    e.problem(
                        self.model.stack.len() >= STACK_LIMIT,
                        RTA_ERROR_INVALID_OPERATION,
                    );
                    // SAFETY: live contexts.
                    let s = unsafe { rta_push_matrix(self.main) };
                    if self.status("rta_push_matrix", s, &e) {
                        self.shadow_ok("rta_push_matrix", unsafe { rta_push_matrix(self.shadow) });
                        let cur = self.model.current.unwrap_or(Mat64::IDENTITY);
                        self.model.stack.push(cur);
                    }
                }
            }
            Op::PopMatrix => {
                let mut e = Expect::default();
                e.problem(self.model.stack.is_empty(), RTA_ERROR_INVALID_OPERATION);
                // SAFETY: live contexts.
                let s = unsafe { rta_pop_matrix(self.main) };
                if self.status("rta_pop_matrix", s, &e) {
                    self.shadow_ok("rta_pop_matrix", unsafe { rta_pop_matrix(self.shadow) });
                    self.model.current = self.model.stack.pop();
                }
            }
            Op::Instantiate { object, out, mask } => {
                if let (Some(inst), Some(m)) = (self.instantiate(*object, *out), mask) {
                    self.set_instance_mask(inst, *m);
                }
            }
            Op::SetTransform { instance, m } => self.set_transform(*instance, m),
            Op::RemoveInstance(r) => {
                let id = self.inst_id(*r);
                let mut e = Expect::default();
                e.problem(
                    !self.model.instances.get(&id).is_some_and(|i| i.live),
                    RTA_ERROR_UNKNOWN_ID,
                );
                let what = format!("rta_remove_instance(ctx, {id})");
                // SAFETY: live contexts.
                let s = unsafe { rta_remove_instance(self.main, id) };
                if self.status(&what, s, &e) {
                    self.shadow_ok(&what, unsafe { rta_remove_instance(self.shadow, id) });
                    if let Some(i) = self.model.instances.get_mut(&id) {
                        i.live = false;
                    }
                }
            }
            Op::SetInstanceMask { instance, mask } => {
                self.set_instance_mask(self.inst_id(*instance), *mask)
            }
            Op::EndFrame => self.end_frame(),
            Op::Trace {
                rays,
                flags,
                ray_mask,
                packet_flags,
                packet_offsets,
                bad,
            } => {
                let mut rays = rays.clone();
                // Steer clear of open findings when told to (see the module docs).
                for r in &mut rays {
                    if r.tnear == f32::NEG_INFINITY && self.ignored("minus-infinity-tnear") {
                        r.tnear = f32::MIN;
                    }
                    if r.tnear < 0.0 && self.ignored("negative-t") {
                        r.tnear = 0.0;
                    }
                }
                self.arm(None);
                match bad {
                    None => {
                        self.trace_all(&rays, *flags, *packet_flags, *packet_offsets, *ray_mask)
                    }
                    Some((call, b)) => {
                        let f = (*flags, *packet_flags, *ray_mask);
                        self.trace_bad(&rays, f, *call, *b)
                    }
                }
                self.arm(None);
            }
            Op::NullContext(which) => self.null_context(*which),
            Op::BadContext(threads) => {
                let c = rta_context_new(*threads);
                self.stats.calls += 1;
                if !c.is_null() {
                    // SAFETY: just created.
                    unsafe { rta_context_free(c) };
                    self.fail(
                        &format!("rta_context_new({threads})"),
                        "more than 1024 build threads accepted",
                    );
                }
                let msg = cstr(unsafe { rta_last_error(null()) })
                    .unwrap_or_else(|m| self.fail("rta_last_error(NULL)", &m));
                if msg.trim().is_empty() {
                    self.fail(
                        &format!("rta_context_new({threads})"),
                        "returned NULL but rta_last_error(NULL) is empty",
                    );
                }
            }
        }
    }

    /// `rta_begin_object`; the new object's id if it succeeded.
    fn begin_object(&mut self, accel: u32, motion: u32, out: Ptr) -> Option<u32> {
        let mut e = Expect::default();
        e.problem(out == Ptr::Null, RTA_ERROR_INVALID_ARGUMENT)
            .problem(accel > RTA_ACCEL_GRID, RTA_ERROR_INVALID_ARGUMENT)
            .problem(motion > RTA_MOTION_DYNAMIC, RTA_ERROR_INVALID_ARGUMENT)
            .problem(self.model.open.is_some(), RTA_ERROR_INVALID_OPERATION);
        let what = format!("rta_begin_object(ctx, {accel}, {motion}, {out:?})");
        let (s, id) = out_call(out, |p| unsafe {
            rta_begin_object(self.main, accel, motion, p)
        });
        if !self.status(&what, s, &e) {
            if id != Some(JUNK_ID) && out != Ptr::Null {
                self.fail(&what, &format!("failed but wrote {id:?} to out_object"));
            }
            return None;
        }
        let id = id.unwrap_or_else(|| self.fail(&what, "succeeded with out_object NULL"));
        if id == RTA_INVALID_ID || self.model.objects.contains_key(&id) {
            self.fail(
                &what,
                &format!("returned object id {id}, which is not fresh"),
            );
        }
        let mut sid = JUNK_ID;
        self.shadow_ok(&what, unsafe {
            rta_begin_object(self.shadow, accel, motion, &mut sid)
        });
        if sid != id {
            self.fail(&what, &format!("main gave id {id}, shadow {sid}"));
        }
        self.model.open = Some(id);
        self.model.objects.insert(
            id,
            ObjModel {
                state: ObjState::Open,
                accel,
                motion,
                build: RTA_BUILD_DEFAULT,
                update: RTA_UPDATE_DEFAULT,
                vertices: Rc::default(),
                indices: Rc::default(),
                triangles: 0,
                filter: None,
            },
        );
        Some(id)
    }

    /// `rta_object_set_filter` with a new user data for `filter` (kept until the contexts
    /// are freed), on the main context and, if it succeeds, the shadow one.
    fn set_filter(&mut self, id: u32, filter: Option<Filter>) {
        let mut e = Expect::default();
        // The open object takes a filter too (the one it is built with).
        e.problem(
            self.model
                .objects
                .get(&id)
                .is_none_or(|o| o.state == ObjState::Deleted),
            RTA_ERROR_UNKNOWN_ID,
        );
        let what = format!("rta_object_set_filter(ctx, {id}, {filter:?})");
        let s = self.set_filter_on(self.main, id, filter);
        if self.status(&what, s, &e) {
            let s = self.set_filter_on(self.shadow, id, filter);
            self.shadow_ok(&what, s);
            self.model.objects.get_mut(&id).expect("live").filter = filter;
            self.stats.filters += 1;
        }
    }

    fn set_filter_on(
        &mut self,
        ctx: *mut RtaContext,
        id: u32,
        filter: Option<Filter>,
    ) -> RtaStatus {
        let Some(filter) = filter else {
            // SAFETY: a live context; NULL removes the filter.
            return unsafe { rta_object_set_filter(ctx, id, None, null_mut()) };
        };
        let data = Box::new(FilterData {
            filter,
            object: id,
            check: self.filter_check.clone(),
        });
        let user = &*data as *const FilterData as *mut c_void;
        self.filter_data.push(data);
        // SAFETY: a live context; `user` stays valid until the contexts are freed.
        unsafe { rta_object_set_filter(ctx, id, Some(driver_filter), user) }
    }

    fn push_triangles(&mut self, xyz: &[f32], xyz_arr: Arr, idx: &[u32], idx_arr: Arr) {
        let (nv, nt) = (xyz.len() / 3, idx.len() / 3);
        let vc = match xyz_arr {
            Arr::Null(c) => c,
            _ => nv as u32,
        };
        let tc = match idx_arr {
            Arr::Null(c) => c,
            _ => nt as u32,
        };
        // What the library sees: a NULL array with count 0 is empty.
        let xyz_seen: &[f32] = if matches!(xyz_arr, Arr::Null(_)) {
            &[]
        } else {
            xyz
        };
        let idx_seen: &[u32] = if matches!(idx_arr, Arr::Null(_)) {
            &[]
        } else {
            idx
        };
        let mut e = Expect::default();
        e.problem(self.model.open.is_none(), RTA_ERROR_INVALID_OPERATION)
            .problem(xyz_arr != Arr::Valid && vc > 0, RTA_ERROR_INVALID_ARGUMENT)
            .problem(idx_arr != Arr::Valid && tc > 0, RTA_ERROR_INVALID_ARGUMENT)
            .problem(
                !xyz_seen.iter().all(|x| x.is_finite()),
                RTA_ERROR_INVALID_ARGUMENT,
            )
            .problem(
                idx_seen.iter().any(|&i| i as usize >= xyz_seen.len() / 3),
                RTA_ERROR_INVALID_ARGUMENT,
            );
        let xbuf = Buf::of(xyz, (xyz_arr == Arr::Misaligned) as usize);
        let ibuf = Buf::of(idx, (idx_arr == Arr::Misaligned) as usize);
        let xp = if matches!(xyz_arr, Arr::Null(_)) {
            null()
        } else {
            xbuf.ptr::<f32>()
        };
        let ip = if matches!(idx_arr, Arr::Null(_)) {
            null()
        } else {
            ibuf.ptr::<u32>()
        };
        let what =
            format!("rta_push_triangles(ctx, xyz {xyz_arr:?}, {vc}, indices {idx_arr:?}, {tc})");
        // SAFETY: non-null arrays hold the counts given (NULL ones are rejected or have 0).
        let s = unsafe { rta_push_triangles(self.main, xp, vc, ip, tc) };
        if self.status(&what, s, &e) {
            self.shadow_ok(&what, unsafe {
                rta_push_triangles(self.shadow, xp, vc, ip, tc)
            });
            let id = self.model.open.expect("checked open");
            let o = self.model.objects.get_mut(&id).expect("open object");
            let base = o.vertices.len() as u32;
            Rc::make_mut(&mut o.vertices)
                .extend(xyz_seen.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
            Rc::make_mut(&mut o.indices).extend(
                idx_seen
                    .chunks_exact(3)
                    .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
            );
            o.triangles += (idx_seen.len() / 3) as u32;
        }
    }

    fn end_object(&mut self) {
        let mut e = Expect::default();
        e.problem(self.model.open.is_none(), RTA_ERROR_INVALID_OPERATION);
        // SAFETY: live contexts.
        let s = unsafe { rta_end_object(self.main) };
        if self.status("rta_end_object", s, &e) {
            self.shadow_ok("rta_end_object", unsafe { rta_end_object(self.shadow) });
            let id = self.model.open.take().expect("checked");
            self.model.objects.get_mut(&id).expect("open").state = ObjState::Built;
            self.stats.objects += 1;
        }
    }

    fn update_vertices(&mut self, object: IdRef, update: &Update) {
        let id = self.obj_id(object);
        let obj = self.model.objects.get(&id).cloned();
        let (xyz, arr): (Vec<f32>, Arr) = match update {
            Update::Jitter {
                seed,
                amp_exp,
                poison,
                arr,
            } => {
                let mut rng = Rng(*seed as u64);
                let amp = 2f32.powi(*amp_exp as i32);
                let mut v: Vec<f32> = obj
                    .as_ref()
                    .map(|o| {
                        o.vertices
                            .iter()
                            .flatten()
                            .map(|&c| c + amp * rng.sym())
                            .collect()
                    })
                    .unwrap_or_else(|| vec![0.0; 9]);
                if let Some((bad, at)) = poison {
                    if !v.is_empty() {
                        let k = *at as usize % v.len();
                        v[k] = *bad;
                    }
                }
                (v, *arr)
            }
            Update::Explicit { xyz, arr } => (xyz.clone(), *arr),
        };
        let nv = xyz.len() / 3;
        let vc = match arr {
            Arr::Null(c) => c,
            _ => nv as u32,
        };
        let mut e = Expect::default();
        self.object_problems(id, &mut e);
        if let Some(o) = obj.as_ref().filter(|o| o.state == ObjState::Built) {
            e.problem(o.motion == RTA_MOTION_STATIC, RTA_ERROR_INVALID_OPERATION)
                .problem(vc as usize != o.vertices.len(), RTA_ERROR_INVALID_ARGUMENT)
                .problem(arr != Arr::Valid && vc > 0, RTA_ERROR_INVALID_ARGUMENT)
                .problem(
                    arr == Arr::Valid && !xyz.iter().all(|x| x.is_finite()),
                    RTA_ERROR_INVALID_ARGUMENT,
                );
        }
        let buf = Buf::of(&xyz, (arr == Arr::Misaligned) as usize);
        let p = if matches!(arr, Arr::Null(_)) {
            null()
        } else {
            buf.ptr::<f32>()
        };
        let what = format!("rta_update_vertices(ctx, {id}, xyz {arr:?}, {vc})");
        // SAFETY: a non-null array holds vc vertices.
        let s = unsafe { rta_update_vertices(self.main, id, p, vc) };
        if self.status(&what, s, &e) {
            self.shadow_ok(&what, unsafe {
                rta_update_vertices(self.shadow, id, p, vc)
            });
            let o = self.model.objects.get_mut(&id).expect("built");
            // What the library saw: nothing through a NULL array (count 0).
            let seen: &[f32] = if matches!(arr, Arr::Null(_)) {
                &[]
            } else {
                &xyz
            };
            o.vertices = Rc::new(seen.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect());
        }
    }

    fn set_build(&mut self, r: IdRef, build: u32) {
        let id = self.obj_id(r);
        let mut e = Expect::default();
        // Allowed on the open object too (it applies at rta_end_object).
        if self.model.objects.get(&id).map(|o| o.state) != Some(ObjState::Open) {
            self.object_problems(id, &mut e);
        }
        // Each engine takes the default and its own builders.
        let accel = self
            .model
            .objects
            .get(&id)
            .map_or(RTA_ACCEL_BVH, |o| o.accel);
        let supported = build == RTA_BUILD_DEFAULT
            || match accel {
                RTA_ACCEL_KDTREE => {
                    build == RTA_BUILD_KD_EXACT_SAH || build == RTA_BUILD_KD_BINNED_SAH
                }
                RTA_ACCEL_GRID => build == RTA_BUILD_GRID_BOUNDS || build == RTA_BUILD_GRID_OVERLAP,
                _ => build <= RTA_BUILD_MORTON,
            };
        e.problem(!supported, RTA_ERROR_INVALID_ARGUMENT);
        let what = format!("rta_object_set_build(ctx, {id}, {build})");
        // SAFETY: live contexts.
        let s = unsafe { rta_object_set_build(self.main, id, build) };
        if self.status(&what, s, &e) {
            self.shadow_ok(&what, unsafe {
                rta_object_set_build(self.shadow, id, build)
            });
            self.model.objects.get_mut(&id).expect("live").build = build;
        }
    }

    fn set_update(&mut self, r: IdRef, update: u32) {
        let id = self.obj_id(r);
        let mut e = Expect::default();
        self.object_problems(id, &mut e);
        // A static object takes only the default (it is never updated).
        // kd-trees and grids only rebuild.
        let o = self.model.objects.get(&id);
        let is_static = o.is_some_and(|o| o.motion == RTA_MOTION_STATIC);
        let rebuilds_only =
            o.is_some_and(|o| o.accel == RTA_ACCEL_KDTREE || o.accel == RTA_ACCEL_GRID);
        e.problem(
            update > RTA_UPDATE_ASYNC_REBUILD
                || (is_static && update != RTA_UPDATE_DEFAULT)
                || (rebuilds_only && update != RTA_UPDATE_DEFAULT && update != RTA_UPDATE_REBUILD),
            RTA_ERROR_INVALID_ARGUMENT,
        );
        let what = format!("rta_object_set_update(ctx, {id}, {update})");
        // SAFETY: live contexts.
        let s = unsafe { rta_object_set_update(self.main, id, update) };
        if self.status(&what, s, &e) {
            self.shadow_ok(&what, unsafe {
                rta_object_set_update(self.shadow, id, update)
            });
            self.model.objects.get_mut(&id).expect("live").update = update;
        }
    }

    fn object_stats(&mut self, r: IdRef, out: Ptr) {
        let id = self.obj_id(r);
        let mut e = Expect::default();
        self.object_problems(id, &mut e);
        e.problem(out == Ptr::Null, RTA_ERROR_INVALID_ARGUMENT);
        let what = format!("rta_object_stats(ctx, {id}, {out:?})");
        let size = size_of::<RtaObjectStats>();
        let mut b = Buf::new(size, odd(out), JUNK);
        let p = if out == Ptr::Null {
            null_mut()
        } else {
            b.ptr_mut::<RtaObjectStats>()
        };
        // SAFETY: live context; `p` is NULL or has room for the stats (at any alignment).
        let s = unsafe { rta_object_stats(self.main, id, p) };
        if !self.status(&what, s, &e) {
            if b.bytes().iter().any(|&x| x != JUNK) {
                self.fail(&what, "failed but wrote the stats");
            }
            return;
        }
        let st: RtaObjectStats = b.get(0);
        let o = &self.model.objects[&id];
        let moving = o.motion != RTA_MOTION_STATIC;
        let (want_accel, default_build, deformable_update) = match o.accel {
            RTA_ACCEL_KDTREE => {
                let build = if moving {
                    RTA_BUILD_KD_BINNED_SAH
                } else {
                    RTA_BUILD_KD_EXACT_SAH
                };
                (RTA_ACCEL_KDTREE, build, RTA_UPDATE_REBUILD)
            }
            RTA_ACCEL_GRID => {
                let build = if moving {
                    RTA_BUILD_GRID_BOUNDS
                } else {
                    RTA_BUILD_GRID_OVERLAP
                };
                (RTA_ACCEL_GRID, build, RTA_UPDATE_REBUILD)
            }
            _ => (RTA_ACCEL_BVH, RTA_BUILD_BINNED_SAH, RTA_UPDATE_REFIT),
        };
        let want_build = if o.build == RTA_BUILD_DEFAULT {
            default_build
        } else {
            o.build
        };
        let want_update = match (o.motion, o.update) {
            (RTA_MOTION_STATIC, _) => RTA_UPDATE_DEFAULT,
            (RTA_MOTION_DEFORMABLE, RTA_UPDATE_DEFAULT) => deformable_update,
            (_, RTA_UPDATE_DEFAULT) => RTA_UPDATE_REBUILD,
            (_, u) => u,
        };
        let sane = |x: f64| (x.is_finite() && x >= 0.0) || self.ignored("finite-stats");
        if st.accel != want_accel
            || st.build != want_build
            || st.update != want_update
            || st.triangles != o.triangles
            || !sane(st.last_update_ms)
            || !sane(st.sah_cost as f64)
            || !sane(st.sah_cost_at_build as f64)
        {
            self.fail(
                &what,
                &format!(
                    "stats {st:?} do not match the object (build {want_build}, update \
                     {want_update}, {} triangles) or are not finite and >= 0",
                    o.triangles
                ),
            );
        }
        let mut sb = Buf::new(size, 0, JUNK);
        // SAFETY: as above.
        self.shadow_ok(&what, unsafe {
            rta_object_stats(self.shadow, id, sb.ptr_mut())
        });
        let ss: RtaObjectStats = sb.get(0);
        if (ss.accel, ss.build, ss.update, ss.triangles)
            != (st.accel, st.build, st.update, st.triangles)
        {
            self.fail(&what, &format!("main context says {st:?}, shadow {ss:?}"));
        }
    }

    fn delete_object(&mut self, r: IdRef) {
        let id = self.obj_id(r);
        let mut e = Expect::default();
        self.object_problems(id, &mut e);
        let what = format!("rta_delete_object(ctx, {id})");
        // SAFETY: live contexts.
        let s = unsafe { rta_delete_object(self.main, id) };
        if self.status(&what, s, &e) {
            self.shadow_ok(&what, unsafe { rta_delete_object(self.shadow, id) });
            self.model.objects.get_mut(&id).expect("built").state = ObjState::Deleted;
            for i in self.model.instances.values_mut() {
                if i.object == id {
                    i.live = false;
                }
            }
        }
    }

    /// Expectation for accepting the 3x4 matrix `m` (given as a product `r` of the current
    /// matrix, when it is one).
    fn matrix_expect(e: &mut Expect, m: &Mat, product: Option<&Mat64>) {
        e.problem(m.ptr == Ptr::Null, RTA_ERROR_INVALID_ARGUMENT);
        if m.ptr == Ptr::Null {
            return;
        }
        let good =
            Mat64::from_f32(&m.rows).surely_good() && product.is_none_or(|p| p.surely_good());
        e.problem(surely_bad(&m.rows), RTA_ERROR_INVALID_ARGUMENT)
            .doubt(!good, RTA_ERROR_INVALID_ARGUMENT);
    }

    fn matrix_op(&mut self, mult: bool, m: &Mat) {
        let cur = self.model.current.unwrap_or(Mat64::IDENTITY);
        let product = cur.mul(&Mat64::from_f32(&m.rows));
        let mut e = Expect::default();
        Self::matrix_expect(&mut e, m, mult.then_some(&product));
        let name = if mult {
            "rta_mult_matrix"
        } else {
            "rta_load_matrix"
        };
        let what = format!("{name}(ctx, {:?} {:?})", m.ptr, m.rows);
        let buf = Buf::of(&m.rows, odd(m.ptr));
        let p = if m.ptr == Ptr::Null {
            null()
        } else {
            buf.ptr::<f32>()
        };
        let call = |c: *mut RtaContext| unsafe {
            if mult {
                rta_mult_matrix(c, p)
            } else {
                rta_load_matrix(c, p)
            }
        };
        let s = call(self.main);
        if self.status(&what, s, &e) {
            self.shadow_ok(&what, call(self.shadow));
            self.model.current = Some(if mult {
                product
            } else {
                Mat64::from_f32(&m.rows)
            });
        }
    }

    fn transform_op(&mut self, x: Xf) {
        let cur = self.model.current.unwrap_or(Mat64::IDENTITY);
        let finite = |v: &[f32]| v.iter().all(|c| c.is_finite());
        let mut e = Expect::default();
        let (what, op) = match x {
            Xf::Translate(t) => {
                e.problem(!finite(&t), RTA_ERROR_INVALID_ARGUMENT);
                let mut m = Mat64::IDENTITY;
                (m.m[3], m.m[7], m.m[11]) = (t[0] as f64, t[1] as f64, t[2] as f64);
                (format!("rta_translate(ctx, {t:?})"), m)
            }
            Xf::Scale(s) => {
                e.problem(!finite(&s), RTA_ERROR_INVALID_ARGUMENT)
                    .problem(s.contains(&0.0), RTA_ERROR_INVALID_ARGUMENT);
                let mut m = Mat64::IDENTITY;
                (m.m[0], m.m[5], m.m[10]) = (s[0] as f64, s[1] as f64, s[2] as f64);
                (format!("rta_scale(ctx, {s:?})"), m)
            }
            Xf::Rotate(d, a) => {
                e.problem(!finite(&[d, a[0], a[1], a[2]]), RTA_ERROR_INVALID_ARGUMENT)
                    .problem(a == [0.0; 3], RTA_ERROR_INVALID_ARGUMENT);
                (format!("rta_rotate(ctx, {d:?}, {a:?})"), rotation64(d, a))
            }
        };
        let product = cur.mul(&op);
        // The library checks the factor on its own as well as the product: a scale by 1e-15
        // has a determinant (1e-45) and an inverse beyond single precision (finding 17).
        let factor = Mat64 {
            m: [
                op.m[0], op.m[1], op.m[2], 0.0, op.m[4], op.m[5], op.m[6], 0.0, op.m[8], op.m[9],
                op.m[10], 0.0,
            ],
            tainted: op.tainted,
        };
        e.doubt(
            !product.surely_good() || !factor.surely_good(),
            RTA_ERROR_INVALID_ARGUMENT,
        );
        let call = |c: *mut RtaContext| unsafe {
            match x {
                Xf::Translate(t) => rta_translate(c, t[0], t[1], t[2]),
                Xf::Scale(s) => rta_scale(c, s[0], s[1], s[2]),
                Xf::Rotate(d, a) => rta_rotate(c, d, a[0], a[1], a[2]),
            }
        };
        let s = call(self.main);
        if self.status(&what, s, &e) {
            self.shadow_ok(&what, call(self.shadow));
            self.model.current = Some(product);
        }
    }

    /// `rta_instantiate`; the new instance's id if it succeeded.
    fn instantiate(&mut self, object: IdRef, out: Ptr) -> Option<u32> {
        let id = self.obj_id(object);
        let mut e = Expect::default();
        self.object_problems(id, &mut e);
        e.problem(out == Ptr::Null, RTA_ERROR_INVALID_ARGUMENT);
        let what = format!("rta_instantiate(ctx, {id}, {out:?})");
        let (s, inst) = out_call(out, |p| unsafe { rta_instantiate(self.main, id, p) });
        if !self.status(&what, s, &e) {
            if inst != Some(JUNK_ID) && out != Ptr::Null {
                self.fail(&what, &format!("failed but wrote {inst:?} to out_instance"));
            }
            return None;
        }
        let inst = inst.unwrap_or_else(|| self.fail(&what, "succeeded with out_instance NULL"));
        if inst == RTA_INVALID_ID || self.model.instances.contains_key(&inst) {
            self.fail(
                &what,
                &format!("returned instance id {inst}, which is not fresh"),
            );
        }
        let mut sid = JUNK_ID;
        self.shadow_ok(&what, unsafe { rta_instantiate(self.shadow, id, &mut sid) });
        if sid != inst {
            self.fail(&what, &format!("main gave instance {inst}, shadow {sid}"));
        }
        self.model.instances.insert(
            inst,
            InstModel {
                object: id,
                live: true,
                transform: self.model.current.unwrap_or(Mat64::IDENTITY),
                mask: u32::MAX,
            },
        );
        Some(inst)
    }

    fn set_transform(&mut self, instance: IdRef, m: &Mat) {
        let id = self.inst_id(instance);
        let mut e = Expect::default();
        e.problem(
            !self.model.instances.get(&id).is_some_and(|i| i.live),
            RTA_ERROR_UNKNOWN_ID,
        );
        Self::matrix_expect(&mut e, m, None);
        let buf = Buf::of(&m.rows, odd(m.ptr));
        let p = if m.ptr == Ptr::Null {
            null()
        } else {
            buf.ptr::<f32>()
        };
        let what = format!("rta_set_transform(ctx, {id}, {:?} {:?})", m.ptr, m.rows);
        // SAFETY: a non-null matrix holds 12 floats.
        let s = unsafe { rta_set_transform(self.main, id, p) };
        if self.status(&what, s, &e) {
            self.shadow_ok(&what, unsafe { rta_set_transform(self.shadow, id, p) });
            self.model.instances.get_mut(&id).expect("live").transform = Mat64::from_f32(&m.rows);
        }
    }

    fn set_instance_mask(&mut self, id: u32, mask: u32) {
        let mut e = Expect::default();
        // Removed instances and those of deleted objects are gone, as for rta_remove_instance.
        e.problem(
            !self.model.instances.get(&id).is_some_and(|i| i.live),
            RTA_ERROR_UNKNOWN_ID,
        );
        let what = format!("rta_set_instance_mask(ctx, {id}, {mask:#x})");
        // SAFETY: live contexts.
        let s = unsafe { rta_set_instance_mask(self.main, id, mask) };
        if self.status(&what, s, &e) {
            self.shadow_ok(&what, unsafe {
                rta_set_instance_mask(self.shadow, id, mask)
            });
            self.model.instances.get_mut(&id).expect("live").mask = mask;
            self.stats.masks += 1;
        }
    }

    fn end_frame(&mut self) {
        let mut e = Expect::default();
        e.problem(self.model.open.is_some(), RTA_ERROR_INVALID_OPERATION);
        // SAFETY: live contexts.
        let s = unsafe { rta_end_frame(self.main) };
        if self.status("rta_end_frame", s, &e) {
            self.shadow_ok("rta_end_frame", unsafe { rta_end_frame(self.shadow) });
            let m = &mut self.model;
            m.committed = m
                .instances
                .iter()
                .filter(|(_, i)| i.live)
                .map(|(&id, i)| {
                    let o = &m.objects[&i.object];
                    let c = Committed {
                        object: i.object,
                        triangles: o.triangles,
                        transform: i.transform,
                        vertices: o.vertices.clone(),
                        indices: o.indices.clone(),
                        mask: i.mask,
                        filter: o.filter,
                    };
                    (id, c)
                })
                .collect();
            self.stats.frames += 1;
            // What the filters check their candidates against from now on.
            let mut fc = self.filter_check.lock().unwrap_or_else(|e| e.into_inner());
            fc.frame = m
                .committed
                .iter()
                .map(|(&id, c)| (id, (c.object, c.triangles, c.filter, c.mask)))
                .collect();
        }
    }

    /// A hit or miss must be well formed for its ray, traced with `ray_mask`, and the
    /// committed frame.
    fn check_hit(&self, what: &str, i: usize, r: &RtaRay, h: &RtaHit, ray_mask: u32) {
        let bad = |m: String| self.fail(what, &format!("ray {i} {r:?}: {m}; result {h:?}"));
        if !is_hit(h) {
            if h.t != f32::INFINITY || h.prim_id != RTA_INVALID_ID || h.object_id != RTA_INVALID_ID
            {
                bad("malformed miss (t must be +inf and all ids RTA_INVALID_ID)".into());
            }
            return;
        }
        if !traceable(r) {
            bad("a degenerate ray hit something".into());
        }
        if !(h.t.is_finite() && h.t > r.tnear && h.t < r.tfar) {
            bad("t is not finite inside (tnear, tfar)".into());
        }
        match self.model.committed.get(&h.instance_id) {
            None => bad("instance_id is not an instance of the committed frame".into()),
            Some(c) => {
                let (obj, tris) = (c.object, c.triangles);
                if h.object_id != obj {
                    bad(format!("object_id should be {obj}"));
                }
                if h.prim_id >= tris {
                    bad(format!("prim_id out of range for {tris} triangles"));
                }
                if !c.seen_by(ray_mask) {
                    bad(format!(
                        "the instance's mask {:#x} shares no bit with the ray mask {ray_mask:#x}",
                        c.mask
                    ));
                }
                if !c.accepts(h.prim_id) {
                    bad(format!(
                        "the object's filter {:?} rejects the triangle",
                        c.filter
                    ));
                }
            }
        }
        const EPS: f32 = 1e-4;
        if !(h.u.is_finite()
            && h.v.is_finite()
            && h.u >= -EPS
            && h.v >= -EPS
            && h.u + h.v <= 1.0 + EPS)
        {
            bad("barycentrics (u, v) outside the triangle".into());
        }
        let n = [h.ng_x, h.ng_y, h.ng_z];
        let len = (n.iter().map(|&c| c as f64 * c as f64).sum::<f64>()).sqrt();
        if !n.iter().all(|c| c.is_finite())
            || ((len - 1.0).abs() > 1e-3 && !self.ignored("unit-normal"))
        {
            bad(format!(
                "the normal is not a finite unit vector (length {len})"
            ));
        }
    }

    /// Compares hits with an independent double-precision brute force over the committed frame,
    /// where that is meaningful: transforms known exactly enough, moderate coordinates, and a
    /// bounded amount of work (a sample of the rays). A miss must not leave a clear hit (well
    /// inside a well-shaped triangle) unreported, and a hit must lie on its triangle at its
    /// distance and be no farther than the closest clear hit. Instances that `ray_mask` hides
    /// and triangles their filters reject are left out, as the library must leave them out.
    fn check_reference(&self, what: &str, rays: &[RtaRay], hits: &[RtaHit], ray_mask: u32) {
        if self.ignored("reference") || rays.is_empty() {
            return;
        }
        const LIMIT: f64 = 1e6;
        const BUDGET: usize = 40_000; // ray-triangle tests per call
        let visible = || {
            self.model
                .committed
                .iter()
                .filter(|(_, c)| c.seen_by(ray_mask))
        };
        let tris: usize = visible().map(|(_, c)| c.triangles as usize).sum();
        if tris == 0 || tris > BUDGET {
            return;
        }
        // World-space triangles: (instance, prim, vertices, well shaped, instance noise).
        type WorldTri = (u32, u32, [[f64; 3]; 3], bool, Noise);
        let mut world: Vec<WorldTri> = Vec::with_capacity(tris);
        for (&id, c) in visible() {
            if !c.transform.surely_good()
                || c.vertices.iter().flatten().any(|x| x.abs() as f64 > LIMIT)
                || c.transform.m.iter().any(|x| x.abs() > LIMIT)
            {
                return;
            }
            let noise = c.transform.noise();
            for (prim, t) in c.indices.iter().enumerate() {
                // Triangles the object's filter rejects are as if absent.
                if !c.accepts(prim as u32) {
                    continue;
                }
                let w = t.map(|v| c.transform.apply(c.vertices[v as usize]));
                world.push((id, prim as u32, w, well_shaped(&w), noise));
            }
        }
        let sample = (BUDGET / tris).clamp(1, rays.len());
        let step = rays.len() / sample;
        for i in (0..rays.len()).step_by(step.max(1)).take(sample) {
            let r = &rays[i];
            let org = [r.org_x as f64, r.org_y as f64, r.org_z as f64];
            if !traceable(r)
                || org.iter().any(|x| x.abs() > LIMIT)
                || (tiny_direction(r) && self.ignored("tiny-direction"))
            {
                continue;
            }
            let dir = [r.dir_x as f64, r.dir_y as f64, r.dir_z as f64];
            let dlen = dot(dir, dir).sqrt();
            // Uncertainty of t: relative, plus a distance in scene units: 1e-4, or 16 ulps of
            // the triangle's farthest vertex from the origin if larger (`reach`). Single
            // precision knows a plane only that well where it meets the ray: `t` is a sum of
            // vertex distances weighted by barycentrics, so a hit far from the vertices (a
            // large triangle met near the origin) cancels that many digits (docs/BAD_INPUT.md).
            let slack =
                |t: f64, reach: f64| 1e-4 * t.abs() + (1e-4f64).max(reach * 2f64.powi(-20)) / dlen;
            let (tnear, tfar) = (r.tnear as f64, r.tfar as f64);
            // Clearly inside the interval (infinite ends included), and a distance single
            // precision computes: not beyond the float range (with tnear = -inf a hit may lie
            // far behind the origin), nor below its normal range (a huge direction).
            let inside = |t: f64, reach: f64| {
                let s = slack(t, reach);
                t - tnear > s && tfar - t > s && t.abs() < 1e37 && t.abs() > 1e-30
            };
            let mut clear: Option<(f64, f64, u32, u32)> = None;
            let mut mine: Option<(f64, f64, bool, f64, f64)> = None;
            let h = &hits[i];
            for (id, prim, w, shaped, noise) in &world {
                let Some((t, margin)) = moller_trumbore(org, dir, w) else {
                    continue;
                };
                let reach = w
                    .iter()
                    .flat_map(|v| (0..3).map(move |k| (v[k] - org[k]).abs()))
                    .fold(0.0, f64::max);
                // The instance transform's rounding, in world units (`Noise`), widens the
                // distance's slack and, against the triangle's size, the barycentric margin.
                let moved = noise.distance(org, reach);
                let reach = reach + moved * 2f64.powi(20);
                let edge = longest_edge(w);
                let margin_slack = 1e-3 + 4.0 * moved / edge;
                if is_hit(h) && *id == h.instance_id && *prim == h.prim_id {
                    mine = Some((t, margin, *shaped, reach, margin_slack));
                }
                if *shaped
                    && margin > margin_slack
                    && inside(t, reach)
                    && clear.is_none_or(|b| t < b.0)
                {
                    clear = Some((t, reach, *id, *prim));
                }
            }
            let bad = |m: String| {
                self.fail(
                    what,
                    &format!("ray {i} {r:?}: {m}; result {h:?} (double-precision brute force)"),
                )
            };
            if !is_hit(h) {
                if let Some((t, _, id, prim)) = clear {
                    bad(format!(
                        "missed: it passes well inside triangle {prim} of instance {id} at t = {t}"
                    ));
                }
                continue;
            }
            // (None: the ray is parallel to the triangle's plane in double precision, a
            // grazing case left to the well-formedness checks.)
            if let Some((t, margin, true, reach, margin_slack)) = mine {
                if margin < -margin_slack || (t - h.t as f64).abs() > slack(t, reach) {
                    bad(format!(
                        "the hit triangle is met at t = {t} with barycentric margin {margin}"
                    ));
                }
            }
            if let Some((t, reach, id, prim)) = clear {
                if (h.t as f64) > t + slack(t, reach) {
                    bad(format!(
                        "not the closest: triangle {prim} of instance {id} is hit at t = {t}"
                    ));
                }
            }
        }
    }

    /// Closest hits through `rta_trace`, or `rta_trace_masked` with `mask`, on `ctx` (rays
    /// and hits in their own aligned buffers).
    fn trace_on(
        &self,
        ctx: *mut RtaContext,
        rays: &[RtaRay],
        flags: u32,
        mask: Option<u32>,
    ) -> (RtaStatus, Vec<RtaHit>) {
        let rb = Buf::of(rays, 0);
        let mut hb = Buf::new(rays.len() * size_of::<RtaHit>(), 0, JUNK);
        let (rp, hp, n) = (rb.ptr(), hb.ptr_mut(), rays.len());
        // SAFETY: both buffers hold rays.len() elements.
        let s = unsafe {
            match mask {
                None => rta_trace(ctx, rp, hp, n, flags),
                Some(m) => rta_trace_masked(ctx, rp, hp, n, flags, m),
            }
        };
        (s, (0..rays.len()).map(|i| hb.get::<RtaHit>(i)).collect())
    }

    /// The rays through the four unmasked calls, then through the four `_masked` calls with
    /// `ray_mask`, each group checked as a whole.
    fn trace_all(
        &mut self,
        rays: &[RtaRay],
        flags: u32,
        pflags: u32,
        offsets: (u8, u8),
        ray_mask: u32,
    ) {
        let unmasked = self.trace_every_way(rays, flags, pflags, offsets, None, None);
        // A ray mask that hides none of the instances the unmasked calls see must change
        // nothing: compared with the unmasked results, which passed the checks already. One
        // that hides some is checked on its own, the hidden instances left out of the
        // reference (and bad flags must fail the same way).
        let hides = self
            .model
            .committed
            .values()
            .any(|c| c.seen_by(u32::MAX) && !c.seen_by(ray_mask));
        if hides && unmasked.is_some() {
            self.stats.hiding_traces += 1;
        }
        // At most MASKED_RAYS rays, evenly spread, to keep within the fuzz step's time: tracing is most
        // of a run, and the masked calls take the same paths with one more test per instance.
        let step = rays.len().div_ceil(MASKED_RAYS).max(1);
        let sub: Vec<RtaRay> = rays.iter().step_by(step).copied().collect();
        let same: Option<Vec<RtaHit>> = match (hides, unmasked) {
            (false, Some(h)) => Some(h.into_iter().step_by(step).collect()),
            _ => None,
        };
        self.trace_every_way(
            &sub,
            flags,
            pflags,
            offsets,
            Some(ray_mask),
            same.as_deref(),
        );
    }

    /// The rays through `rta_trace`, `rta_occluded`, `rta_trace_packet` and
    /// `rta_occluded_packet` (their `_masked` forms with `mask`), checked against each
    /// other, the shadow context and the model; returns the closest hits if the calls
    /// succeeded. `same`: the results the closest hits must equal (ties aside) instead of
    /// being checked against the model.
    fn trace_every_way(
        &mut self,
        rays: &[RtaRay],
        flags: u32,
        pflags: u32,
        offsets: (u8, u8),
        mask: Option<u32>,
        same: Option<&[RtaHit]>,
    ) -> Option<Vec<RtaHit>> {
        let n = rays.len();
        let m = mask.unwrap_or(u32::MAX);
        // "_masked" and the mask, for the messages.
        let (sfx, arg) = match mask {
            None => ("", String::new()),
            Some(m) => ("_masked", format!(", mask {m:#x}")),
        };
        let mut e = Expect::default();
        e.problem(flags & !RTA_TRACE_COHERENT != 0, RTA_ERROR_INVALID_ARGUMENT);
        let what = format!("rta_trace{sfx}(ctx, {n} rays, flags {flags:#x}{arg})");
        self.arm(Some((rays, m)));
        let (s, hits) = self.trace_on(self.main, rays, flags, mask);
        if !self.status(&what, s, &e) {
            if hits.iter().any(|h| hit_bits(h) != [JUNK_ID; 9]) {
                self.fail(&what, "failed but wrote hits");
            }
            return None;
        }
        match same {
            Some(want) => {
                for (i, (a, b)) in hits.iter().zip(want).enumerate() {
                    if !same_result(a, b) {
                        self.fail(
                            &what,
                            &format!(
                                "ray {i} {:?}: gives {a:?}, but the ray mask hides no instance \
                                 the unmasked calls see, and rta_trace gives {b:?}",
                                rays[i]
                            ),
                        );
                    }
                }
            }
            None => {
                if mask.is_none() {
                    self.stats.rays += n;
                    self.stats.hits += hits.iter().filter(|h| is_hit(h)).count();
                }
                for (i, (r, h)) in rays.iter().zip(&hits).enumerate() {
                    self.check_hit(&what, i, r, h, m);
                }
                self.check_reference(&what, rays, &hits, m);
            }
        }

        // The shadow context must see exactly the same frame.
        let (s2, shadow) = self.trace_on(self.shadow, rays, flags, mask);
        self.shadow_ok(&what, s2);
        for (i, (a, b)) in hits.iter().zip(&shadow).enumerate() {
            if !same_result(a, b) {
                self.fail(
                    &what,
                    &format!(
                        "ray {i} {:?}: main context gives {a:?}, shadow context {b:?}: a failed \
                         call on the main context changed its scene",
                        rays[i]
                    ),
                );
            }
        }

        // Occlusion must agree with closest hits.
        let what = format!("rta_occluded{sfx}(ctx, {n} rays, flags {flags:#x}{arg})");
        let rb = Buf::of(rays, 0);
        let mut ob = Buf::new(n, 0, JUNK);
        let (rp, op) = (rb.ptr(), ob.ptr_mut());
        // SAFETY: both buffers hold n elements.
        let s = unsafe {
            match mask {
                None => rta_occluded(self.main, rp, op, n, flags),
                Some(m) => rta_occluded_masked(self.main, rp, op, n, flags, m),
            }
        };
        self.status(&what, s, &Expect::default());
        for (i, h) in hits.iter().enumerate() {
            let o: u8 = ob.get(i);
            if o != is_hit(h) as u8 {
                self.fail(
                    &what,
                    &format!(
                        "ray {i} {:?}: occluded = {o}, but rta_trace{sfx} gives {h:?}",
                        rays[i]
                    ),
                );
            }
        }

        // Packets (at odd addresses too) must agree with single rays.
        if n == 0 {
            return Some(hits);
        }
        let mut prays = rays.to_vec();
        if pflags & RTA_PACKET_COMMON_ORIGIN != 0 {
            // The flag promises a common origin: make it true.
            for r in &mut prays {
                (r.org_x, r.org_y, r.org_z) = (rays[0].org_x, rays[0].org_y, rays[0].org_z);
            }
        }
        self.arm(Some((&prays, m)));
        let ref_hits = if pflags & RTA_PACKET_COMMON_ORIGIN != 0 {
            let what = format!("rta_trace{sfx}(common-origin rays{arg})");
            let (s, h) = self.trace_on(self.main, &prays, 0, mask);
            self.status(&what, s, &Expect::default());
            for (i, (r, hh)) in prays.iter().zip(&h).enumerate() {
                self.check_hit(&what, i, r, hh, m);
            }
            h
        } else {
            hits.clone()
        };
        let packet = packet_of(&prays, pflags);
        let pb = Buf::of(std::slice::from_ref(&*packet), offsets.0 as usize);
        let mut out = Buf::new(size_of::<RtaPacketHit>(), offsets.1 as usize, JUNK);
        let what = format!(
            "rta_trace_packet{sfx}(ctx, count {n}, flags {pflags:#x}, offsets {offsets:?}{arg})"
        );
        // SAFETY: the packet is readable and the output writable (at any alignment).
        let s = unsafe {
            match mask {
                None => rta_trace_packet(self.main, pb.ptr(), out.ptr_mut()),
                Some(m) => rta_trace_packet_masked(self.main, pb.ptr(), out.ptr_mut(), m),
            }
        };
        self.status(&what, s, &Expect::default());
        for i in 0..RTA_PACKET_MAX {
            let ph = packet_lane(&out, i);
            if i >= n {
                if hit_bits(&ph) != [JUNK_ID; 9] {
                    self.fail(&what, &format!("lane {i} past count {n} was written"));
                }
            } else if !(same_result(&ph, &ref_hits[i])
                || (tiny_direction(&prays[i]) && self.ignored("tiny-direction")))
            {
                self.fail(
                    &what,
                    &format!(
                        "ray {i} {:?}: packet gives {ph:?}, rta_trace{sfx} {:?}",
                        prays[i], ref_hits[i]
                    ),
                );
            }
        }
        let mut occ = Buf::new(RTA_PACKET_MAX, offsets.1 as usize, JUNK);
        let what = format!(
            "rta_occluded_packet{sfx}(ctx, count {n}, flags {pflags:#x}, offsets {offsets:?}{arg})"
        );
        // SAFETY: the packet is readable and the output holds RTA_PACKET_MAX bytes.
        let s = unsafe {
            match mask {
                None => rta_occluded_packet(self.main, pb.ptr(), occ.ptr_mut()),
                Some(m) => rta_occluded_packet_masked(self.main, pb.ptr(), occ.ptr_mut(), m),
            }
        };
        self.status(&what, s, &Expect::default());
        for i in 0..RTA_PACKET_MAX {
            let o: u8 = occ.get(i);
            let want = if i < n {
                is_hit(&ref_hits[i]) as u8
            } else {
                JUNK
            };
            if o != want && !(i < n && tiny_direction(&prays[i]) && self.ignored("tiny-direction"))
            {
                self.fail(
                    &what,
                    &format!("lane {i}: occluded byte {o}, expected {want} (count {n})"),
                );
            }
        }
        Some(hits)
    }

    /// One tracing call with one bad argument: it must fail and write nothing.
    fn trace_bad(
        &mut self,
        rays: &[RtaRay],
        (flags, pflags, ray_mask): (u32, u32, u32),
        call: Call,
        bad: BadTrace,
    ) {
        let n = rays.len();
        let packet_call = matches!(call, Call::TracePacket | Call::OccludedPacket);
        let ia = RTA_ERROR_INVALID_ARGUMENT;
        let (mut count, mut flags, mut pcount, mut pflags) = (n, flags, n as u32, pflags);
        match bad {
            BadTrace::Count(c) if !packet_call => count = c,
            BadTrace::PacketCount(c) if packet_call => pcount = c,
            BadTrace::Flags(f) if packet_call => pflags = f,
            BadTrace::Flags(f) => flags = f,
            _ => {}
        }
        let mut prays = rays.to_vec();
        if pflags & RTA_PACKET_COMMON_ORIGIN != 0 {
            for r in &mut prays {
                (r.org_x, r.org_y, r.org_z) = (rays[0].org_x, rays[0].org_y, rays[0].org_z);
            }
        }
        let null_arg = matches!(bad, BadTrace::NullRays | BadTrace::NullOut);
        let mut e = Expect::default();
        if packet_call {
            e.problem(pcount == 0 || pcount as usize > RTA_PACKET_MAX, ia)
                .problem(pflags & !RTA_PACKET_COMMON_ORIGIN != 0, ia)
                .problem(null_arg, ia);
        } else {
            // A count of 0 makes any pointer acceptable.
            let live = count > 0;
            e.problem(flags & !RTA_TRACE_COHERENT != 0, ia)
                .problem(live && null_arg, ia)
                .problem(live && bad == BadTrace::MisalignedRays, ia)
                .problem(
                    live && bad == BadTrace::MisalignedOut && call == Call::Trace,
                    ia,
                )
                .problem(live && bad == BadTrace::Overlap, ia)
                .problem(count != n, ia);
        }
        let what = format!(
            "{call:?} with {bad:?}: {n} rays, count {count}, flags {flags:#x}, packet count \
             {pcount}, packet flags {pflags:#x}"
        );
        let out_bytes = match call {
            Call::Trace => n * size_of::<RtaHit>(),
            Call::Occluded => n,
            Call::TracePacket => size_of::<RtaPacketHit>(),
            Call::OccludedPacket => RTA_PACKET_MAX,
        };
        // The input: rays (maybe one byte off an aligned address) or a packet.
        let input = if packet_call {
            let mut packet = packet_of(&prays, pflags);
            packet.count = pcount;
            Buf::of(std::slice::from_ref(&*packet), 0)
        } else {
            Buf::of(rays, (bad == BadTrace::MisalignedRays) as usize)
        };
        // The output, junk-filled; for an overlap it holds the rays at its start.
        let mut out = Buf::new(
            out_bytes.max(std::mem::size_of_val(rays)),
            (bad == BadTrace::MisalignedOut) as usize,
            JUNK,
        );
        if bad == BadTrace::Overlap && !packet_call {
            let k = std::mem::size_of_val(rays);
            out.bytes_mut()[..k].copy_from_slice(&input.bytes()[..k]);
        }
        let before = out.bytes().to_vec();
        let ip: *const u8 = match bad {
            BadTrace::NullRays => null(),
            BadTrace::Overlap if !packet_call => out.ptr(),
            _ => input.ptr(),
        };
        let op: *mut u8 = if bad == BadTrace::NullOut {
            null_mut()
        } else {
            out.ptr_mut()
        };
        // The call, then its `_masked` form, which must judge its arguments the same way
        // whatever the mask.
        for mask in [None, Some(ray_mask)] {
            let rays_read = if packet_call { &prays[..] } else { rays };
            self.arm(Some((rays_read, mask.unwrap_or(u32::MAX))));
            out.bytes_mut().copy_from_slice(&before);
            let c = self.main;
            // SAFETY: the buffers hold `n` rays and results (a whole packet and packet
            // result); larger counts, NULL and misaligned pointers must be rejected before
            // any access.
            let s = unsafe {
                match (call, mask) {
                    (Call::Trace, None) => rta_trace(c, ip.cast(), op.cast(), count, flags),
                    (Call::Trace, Some(m)) => {
                        rta_trace_masked(c, ip.cast(), op.cast(), count, flags, m)
                    }
                    (Call::Occluded, None) => rta_occluded(c, ip.cast(), op, count, flags),
                    (Call::Occluded, Some(m)) => {
                        rta_occluded_masked(c, ip.cast(), op, count, flags, m)
                    }
                    (Call::TracePacket, None) => rta_trace_packet(c, ip.cast(), op.cast()),
                    (Call::TracePacket, Some(m)) => {
                        rta_trace_packet_masked(c, ip.cast(), op.cast(), m)
                    }
                    (Call::OccludedPacket, None) => rta_occluded_packet(c, ip.cast(), op),
                    (Call::OccludedPacket, Some(m)) => {
                        rta_occluded_packet_masked(c, ip.cast(), op, m)
                    }
                }
            };
            let what = match mask {
                None => what.clone(),
                Some(m) => format!("{what} (_masked, mask {m:#x})"),
            };
            if !self.status(&what, s, &e) && out.bytes() != before.as_slice() {
                self.fail(&what, "failed but wrote results");
            }
        }
    }

    /// Entry point number `which` with a NULL context must fail with INVALID_ARGUMENT and set
    /// `rta_last_error(NULL)`.
    fn null_context(&mut self, which: u8) {
        let n = null_mut::<RtaContext>();
        let m = IDENTITY;
        let xyz = [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let idx = [0u32, 1, 2];
        let r = [ray([0.0; 3], [0.0, 0.0, 1.0], 0.0, f32::INFINITY)];
        let mut hit = [RtaHit {
            t: 0.0,
            u: 0.0,
            v: 0.0,
            ng_x: 0.0,
            ng_y: 0.0,
            ng_z: 0.0,
            prim_id: 0,
            object_id: 0,
            instance_id: 0,
        }];
        let mut occ = [0u8; RTA_PACKET_MAX];
        let packet = packet_of(&r, 0);
        // SAFETY: all-zero is a valid RtaPacketHit.
        let mut ph: Box<RtaPacketHit> = Box::new(unsafe { std::mem::zeroed() });
        let mut id = JUNK_ID;
        let mut stats = Buf::new(size_of::<RtaObjectStats>(), 0, JUNK);
        let stats = stats.ptr_mut::<RtaObjectStats>();
        let mut frame_stats = Buf::new(size_of::<RtaFrameStats>(), 0, JUNK);
        let frame_stats = frame_stats.ptr_mut::<RtaFrameStats>();
        // SAFETY: NULL contexts must be detected; every other argument is valid.
        let (name, s) = unsafe {
            // 224..=255 pick the calls added with masks, filters, poses, topology changes and
            // frame statistics; the rest stay as before.
            let k = if which >= 224 {
                25 + (which - 224) % 10
            } else {
                which % 25
            };
            match k {
                0 => ("rta_end_frame", rta_end_frame(n)),
                1 => (
                    "rta_trace",
                    rta_trace(n, r.as_ptr(), hit.as_mut_ptr(), 1, 0),
                ),
                2 => (
                    "rta_occluded",
                    rta_occluded(n, r.as_ptr(), occ.as_mut_ptr(), 1, 0),
                ),
                3 => ("rta_trace_packet", rta_trace_packet(n, &*packet, &mut *ph)),
                4 => (
                    "rta_occluded_packet",
                    rta_occluded_packet(n, &*packet, occ.as_mut_ptr()),
                ),
                5 => ("rta_begin_object", rta_begin_object(n, 0, 0, &mut id)),
                6 => (
                    "rta_push_triangles",
                    rta_push_triangles(n, xyz.as_ptr(), 3, idx.as_ptr(), 1),
                ),
                7 => ("rta_end_object", rta_end_object(n)),
                8 => (
                    "rta_update_vertices",
                    rta_update_vertices(n, 0, xyz.as_ptr(), 3),
                ),
                9 => ("rta_delete_object", rta_delete_object(n, 0)),
                10 => ("rta_load_identity", rta_load_identity(n)),
                11 => ("rta_load_matrix", rta_load_matrix(n, m.as_ptr())),
                12 => ("rta_mult_matrix", rta_mult_matrix(n, m.as_ptr())),
                13 => ("rta_translate", rta_translate(n, 1.0, 2.0, 3.0)),
                14 => ("rta_rotate", rta_rotate(n, 30.0, 0.0, 0.0, 1.0)),
                15 => ("rta_scale", rta_scale(n, 2.0, 2.0, 2.0)),
                16 => ("rta_push_matrix", rta_push_matrix(n)),
                17 => ("rta_pop_matrix", rta_pop_matrix(n)),
                18 => ("rta_instantiate", rta_instantiate(n, 0, &mut id)),
                19 => ("rta_set_transform", rta_set_transform(n, 0, m.as_ptr())),
                20 => ("rta_object_set_build", rta_object_set_build(n, 0, 0)),
                21 => ("rta_object_set_update", rta_object_set_update(n, 0, 0)),
                22 => (
                    "rta_object_set_rebuild_threshold",
                    rta_object_set_rebuild_threshold(n, 0, 2.0),
                ),
                23 => ("rta_object_stats", rta_object_stats(n, 0, stats)),
                24 => ("rta_remove_instance", rta_remove_instance(n, 0)),
                25 => (
                    "rta_trace_masked",
                    rta_trace_masked(n, r.as_ptr(), hit.as_mut_ptr(), 1, 0, 1),
                ),
                26 => (
                    "rta_occluded_masked",
                    rta_occluded_masked(n, r.as_ptr(), occ.as_mut_ptr(), 1, 0, 1),
                ),
                27 => (
                    "rta_trace_packet_masked",
                    rta_trace_packet_masked(n, &*packet, &mut *ph, 1),
                ),
                28 => (
                    "rta_occluded_packet_masked",
                    rta_occluded_packet_masked(n, &*packet, occ.as_mut_ptr(), 1),
                ),
                29 => ("rta_set_instance_mask", rta_set_instance_mask(n, 0, 1)),
                // No context, so no frame: neither callback may ever be called (their user
                // data is NULL, which they would dereference).
                30 => (
                    "rta_object_set_filter",
                    rta_object_set_filter(n, 0, Some(driver_filter), null_mut()),
                ),
                31 => (
                    "rta_set_error_callback",
                    rta_set_error_callback(n, Some(record_error), null_mut()),
                ),
                32 => ("rta_set_instance_object", rta_set_instance_object(n, 0, 0)),
                33 => (
                    "rta_replace_triangles",
                    rta_replace_triangles(n, 0, null(), 0, null(), 0),
                ),
                _ => ("rta_frame_stats", rta_frame_stats(n, frame_stats)),
            }
        };
        self.stats.calls += 1;
        let what = format!("{name} with a NULL context");
        if self.log {
            eprintln!("op {}: {what} -> {s:?}", self.step);
        }
        if s != RTA_ERROR_INVALID_ARGUMENT {
            self.fail(
                &what,
                &format!("returned {s:?}, expected RTA_ERROR_INVALID_ARGUMENT"),
            );
        }
        if id != JUNK_ID {
            self.fail(&what, "failed but wrote an id");
        }
        // SAFETY: NULL is allowed.
        let msg = cstr(unsafe { rta_last_error(null()) }).unwrap_or_else(|m| self.fail(&what, &m));
        if msg.trim().is_empty() {
            self.fail(&what, "rta_last_error(NULL) is empty");
        }
    }
}

#[derive(Clone, Copy)]
enum Xf {
    Translate([f32; 3]),
    Rotate(f32, [f32; 3]),
    Scale([f32; 3]),
}

fn odd(p: Ptr) -> usize {
    match p {
        Ptr::Odd(k) => k as usize,
        _ => 0,
    }
}

/// Calls `f` with an out pointer as `out` says (pre-filled with `JUNK_ID`); returns the status
/// and what the pointer holds afterwards (None for NULL).
fn out_call(out: Ptr, f: impl FnOnce(*mut u32) -> RtaStatus) -> (RtaStatus, Option<u32>) {
    let mut b = Buf::of(&[JUNK_ID], odd(out));
    let p = if out == Ptr::Null {
        null_mut()
    } else {
        b.ptr_mut::<u32>()
    };
    let s = f(p);
    (s, (out != Ptr::Null).then(|| b.get::<u32>(0)))
}

/// The rotation `rta_rotate` makes, in double precision; tainted (not predictable closely
/// enough) for huge angles, where single and double precision reduce the angle differently.
fn rotation64(deg: f32, axis: [f32; 3]) -> Mat64 {
    let a = axis.map(|c| c as f64);
    let len = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    if !(len > 0.0 && len.is_finite() && deg.is_finite()) {
        return Mat64 {
            tainted: true,
            ..Mat64::IDENTITY
        };
    }
    let a = a.map(|c| c / len);
    let (sn, cs) = (deg as f64).to_radians().sin_cos();
    let c1 = 1.0 - cs;
    Mat64 {
        m: [
            cs + a[0] * a[0] * c1,
            a[0] * a[1] * c1 - a[2] * sn,
            a[0] * a[2] * c1 + a[1] * sn,
            0.0,
            a[1] * a[0] * c1 + a[2] * sn,
            cs + a[1] * a[1] * c1,
            a[1] * a[2] * c1 - a[0] * sn,
            0.0,
            a[2] * a[0] * c1 - a[1] * sn,
            a[2] * a[1] * c1 + a[0] * sn,
            cs + a[2] * a[2] * c1,
            0.0,
        ],
        tainted: deg.abs() > 1e4,
    }
}
