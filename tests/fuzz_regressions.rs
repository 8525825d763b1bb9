//! The C API fuzz target's decoder and checked runner (`fuzz/program.rs`, included here as it is
//! in the fuzz target), under `cargo test`:
//!
//! - the seed corpus `fuzz/corpus/c_api/` is made by the recipes below (an encoder for the
//!   decoder's format) and replays cleanly, reaching the paths it is meant to reach (it stays
//!   clear of the open findings below, which have their own tests);
//! - the decoder reads back what the encoder wrote, and takes any bytes;
//! - every fuzzer finding is replayed from its (minimized) crash input, plus a hand-made input
//!   for the same call sequence. Tests marked `// BUG:` fail until the library is fixed.
//!
//! `RTANIM_BLESS=1 cargo test --test fuzz_regressions` rewrites the seed files from the recipes.
//! `RTANIM_FUZZ_LOG=1` prints every call a replay makes.

use std::path::PathBuf;

#[allow(dead_code)] // the fuzz target uses other parts
#[path = "../fuzz/program.rs"]
mod program;

use program::{decode, run_bytes, IdRef, Op, Stats};
use rtanim::ffi::*;

// ----- an encoder for the decoder's format ---------------------------------------------------

/// Bytes that `program::decode` reads as the operations written (see `decode` for the format).
struct Enc(Vec<u8>);

/// Op codes (the first byte of each operation, modulo 32).
mod code {
    pub const BEGIN: u8 = 0;
    pub const PUSH: u8 = 1;
    pub const SOUP: u8 = 2;
    pub const END: u8 = 3;
    pub const UPDATE: u8 = 4;
    pub const DELETE: u8 = 5;
    pub const IDENTITY: u8 = 6;
    pub const LOAD: u8 = 7;
    pub const MULT: u8 = 8;
    pub const TRANSLATE: u8 = 9;
    pub const ROTATE: u8 = 10;
    pub const SCALE: u8 = 11;
    pub const PUSH_MATRIX: u8 = 12;
    pub const POP_MATRIX: u8 = 13;
    pub const INSTANTIATE: u8 = 14;
    pub const SET_TRANSFORM: u8 = 15;
    pub const REMOVE: u8 = 16;
    pub const END_FRAME: u8 = 17;
    pub const TRACE: u8 = 18;
    pub const NULL_CONTEXT: u8 = 21;
    pub const BAD_CONTEXT: u8 = 22;
    pub const SCENE: u8 = 23;
    pub const SET_BUILD: u8 = 27;
    pub const SET_UPDATE: u8 = 28;
    pub const SET_THRESHOLD: u8 = 29;
    pub const STATS: u8 = 30;
}

/// The decoder's special floats, in order (one byte each: 208 + index).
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
    1e-40,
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

const VALID: u8 = 2; // an `Arr` or `Ptr` byte meaning "valid"

impl Enc {
    /// `threads`: 1 or 2 build threads per context.
    fn new(threads: u8) -> Self {
        Enc(vec![threads - 1])
    }
    fn b(mut self, v: u8) -> Self {
        self.0.push(v);
        self
    }
    fn u32(mut self, v: u32) -> Self {
        self.0.extend(v.to_le_bytes());
        self
    }
    /// A float, exactly: multiples of 1/8 in [-13, 12.875] as one byte, the special values by
    /// index, anything else as raw bits.
    fn f(self, v: f32) -> Self {
        let g = v * 8.0;
        if g.fract() == 0.0 && (-104.0..=103.0).contains(&g) && v.to_bits() != (-0.0f32).to_bits() {
            return self.b((g as i32 + 104) as u8);
        }
        match SPECIAL.iter().position(|s| s.to_bits() == v.to_bits()) {
            Some(i) => self.b(208 + i as u8),
            None => self.b(240).u32(v.to_bits()),
        }
    }
    fn v3(self, v: [f32; 3]) -> Self {
        self.f(v[0]).f(v[1]).f(v[2])
    }
    /// An exponent `e` (scale `2^e`): -2..=5, or even values in -64..=62.
    fn exp(self, e: i8) -> Self {
        if (-2..=5).contains(&e) {
            self.b((e + 2) as u8)
        } else {
            assert!(e % 2 == 0 && (-64..=62).contains(&e), "exponent {e}");
            self.b((224 + e as i32 / 2) as u8)
        }
    }
    fn id(self, r: IdRef) -> Self {
        match r {
            IdRef::Known(k) => self.b(k.min(199)),
            IdRef::Last => self.b(200),
            IdRef::Next => self.b(210),
            IdRef::Invalid => self.b(220),
            IdRef::Raw(v) => self.b(240).u32(v),
        }
    }

    fn begin(self, accel: u32, motion: u32) -> Self {
        self.b(code::BEGIN).b(accel as u8).b(motion as u8).b(VALID)
    }
    /// Explicit triangles (at most 16 vertices and 16 triangles).
    fn push(mut self, xyz: &[f32], idx: &[u32]) -> Self {
        assert!(xyz.len() <= 48 && idx.len() <= 48);
        self = self.b(code::PUSH).b((xyz.len() / 3) as u8);
        for &c in xyz {
            self = self.f(c);
        }
        let nv = (xyz.len() / 3) as u32;
        self = self.b((idx.len() / 3) as u8);
        for &i in idx {
            // 240: the first index out of range (= the vertex count).
            assert!(i <= nv);
            self = self.b(if i < nv { i as u8 } else { 240 });
        }
        self.b(VALID).b(VALID)
    }
    /// `n` generated triangles (n < 256) in `[-2^exp, 2^exp]^3`.
    fn soup(self, seed: u32, n: u8, exp: i8, style: u8) -> Self {
        self.b(code::SOUP).u32(seed).b(0).b(n).exp(exp).b(style)
    }
    fn end(self) -> Self {
        self.b(code::END)
    }
    /// Begin, soup of `4 * n4` triangles, end, instantiate, end frame.
    fn scene(self, motion: u32, seed: u32, n4: u8, exp: i8, style: u8) -> Self {
        self.b(code::SCENE)
            .b(motion as u8)
            .u32(seed)
            .b(n4)
            .exp(exp)
            .b(style)
    }
    /// Moves every vertex of `object` by up to `2^amp_exp`.
    fn jitter(self, object: IdRef, seed: u32, amp_exp: i8) -> Self {
        self.b(code::UPDATE)
            .id(object)
            .b(0)
            .u32(seed)
            .exp(amp_exp)
            .b(1)
            .b(VALID)
    }
    fn delete(self, object: IdRef) -> Self {
        self.b(code::DELETE).id(object)
    }
    fn set_build(self, object: IdRef, build: u32) -> Self {
        self.b(code::SET_BUILD).id(object).b(build as u8)
    }
    fn set_update(self, object: IdRef, update: u32) -> Self {
        self.b(code::SET_UPDATE).id(object).b(update as u8)
    }
    /// Factor `1 + |x|` (always valid), or `x` itself when `raw`.
    fn set_threshold(self, object: IdRef, x: f32, raw: bool) -> Self {
        self.b(code::SET_THRESHOLD)
            .id(object)
            .f(x)
            .b(if raw { 255 } else { 0 })
    }
    fn stats(self, object: IdRef) -> Self {
        self.b(code::STATS).id(object).b(VALID)
    }
    fn identity(self) -> Self {
        self.b(code::IDENTITY)
    }
    /// A matrix of explicit entries (style 1), passed as given.
    fn matrix(mut self, op: u8, m: &[f32; 12]) -> Self {
        self = self.b(op).b(1);
        for &x in m {
            self = self.f(x);
        }
        self.b(VALID)
    }
    fn translate(self, t: [f32; 3]) -> Self {
        self.b(code::TRANSLATE).v3(t)
    }
    /// Rotation by `15 * k` degrees (k a decoder float).
    fn rotate(self, k: f32, axis: [f32; 3]) -> Self {
        self.b(code::ROTATE).f(k).v3(axis)
    }
    fn scale(self, s: [f32; 3]) -> Self {
        self.b(code::SCALE).v3(s)
    }
    fn push_matrix(self) -> Self {
        self.b(code::PUSH_MATRIX).b(0)
    }
    fn pop_matrix(self) -> Self {
        self.b(code::POP_MATRIX)
    }
    fn instantiate(self, object: IdRef) -> Self {
        self.b(code::INSTANTIATE).id(object).b(VALID)
    }
    fn set_transform(self, instance: IdRef, m: &[f32; 12]) -> Self {
        self.b(code::SET_TRANSFORM)
            .id(instance)
            .b(1)
            .matrix_entries(m)
    }
    fn matrix_entries(mut self, m: &[f32; 12]) -> Self {
        for &x in m {
            self = self.f(x);
        }
        self.b(VALID)
    }
    fn remove(self, instance: IdRef) -> Self {
        self.b(code::REMOVE).id(instance)
    }
    fn end_frame(self) -> Self {
        self.b(code::END_FRAME)
    }
    /// `n` (1..=256) generated rays toward `[-2^exp, 2^exp]^3`, through all four tracing calls;
    /// `offsets`: the packet and its result at these byte offsets.
    fn fan(self, seed: u32, n: u16, exp: i8, style: u8, offsets: Option<(u8, u8)>) -> Self {
        assert!((1..=256).contains(&n));
        let e = self
            .b(code::TRACE)
            .b(1)
            .u32(seed)
            .b((n - 1) as u8)
            .exp(exp)
            .b(style)
            .b(0);
        match offsets {
            Some((p, o)) => e.b(0x30).b(p).b(o).b(1),
            None => e.b(0).b(1),
        }
    }
    /// Explicit rays (at most 8) through all four tracing calls.
    fn rays(mut self, rays: &[RtaRay]) -> Self {
        assert!(rays.len() <= 8);
        self = self.b(code::TRACE).b(0).b(rays.len() as u8);
        for r in rays {
            self = self
                .v3([r.org_x, r.org_y, r.org_z])
                .f(r.tnear)
                .v3([r.dir_x, r.dir_y, r.dir_z])
                .f(r.tfar);
        }
        self.b(0).b(0).b(1)
    }
    /// One tracing call (0 trace, 1 occluded, 2 trace packet, 3 occluded packet) with bad
    /// argument number `what` (see `BadTrace`; sub-choices take the byte `sub`).
    fn bad_trace(self, seed: u32, call: u8, what: u8, sub: u8) -> Self {
        let e = self
            .b(code::TRACE)
            .b(1)
            .u32(seed)
            .b(15)
            .exp(0)
            .b(0)
            .b(0)
            .b(0)
            .b(0)
            .b(call)
            .b(what);
        match what {
            5 | 6 => e.b(sub),
            7 => e.u32(sub as u32),
            _ => e,
        }
    }
    fn null_context(self, which: u8) -> Self {
        self.b(code::NULL_CONTEXT).b(which)
    }
    fn bad_context(self, extra: u32) -> Self {
        self.b(code::BAD_CONTEXT).u32(extra)
    }
    fn bytes(self) -> Vec<u8> {
        self.0
    }
}

fn ray(o: [f32; 3], d: [f32; 3]) -> RtaRay {
    program::ray(o, d, 0.0, f32::INFINITY)
}

// ----- the seed corpus -------------------------------------------------------------------------

const M: IdRef = IdRef::Known(0);
const LAST: IdRef = IdRef::Last;

/// A seed: name, bytes, and what a replay must reach.
type Seed = (&'static str, Vec<u8>, fn(&Stats) -> bool);

/// The seed corpus.
fn seeds() -> Vec<Seed> {
    vec![
        (
            // One object of 256 triangles, 256 rays through every tracing call.
            "basic_scene",
            Enc::new(1)
                .scene(RTA_MOTION_STATIC, 1, 64, 0, 0)
                .fan(2, 256, 0, 0, None)
                .stats(LAST)
                .bytes(),
            |s| s.frames == 1 && s.hits > 0 && s.failed == 0,
        ),
        (
            // A deformable height field refitted, then refit-or-rebuild, then rebuilt with each
            // builder, traced after every frame.
            "deforming_grid",
            Enc::new(2)
                .begin(RTA_ACCEL_BVH, RTA_MOTION_DEFORMABLE)
                .soup(3, 200, 1, 1)
                .end()
                .instantiate(LAST)
                .end_frame()
                .fan(4, 128, 1, 0, None)
                .jitter(LAST, 5, -2)
                .end_frame()
                .fan(6, 128, 1, 1, Some((1, 3)))
                .set_update(LAST, RTA_UPDATE_REFIT_OR_REBUILD)
                .set_threshold(LAST, 0.25, false)
                .jitter(LAST, 7, 0)
                .end_frame()
                .fan(8, 128, 1, 3, None)
                .set_build(LAST, RTA_BUILD_MORTON)
                .end_frame()
                .fan(9, 64, 1, 0, None)
                .set_build(LAST, RTA_BUILD_SPATIAL_MEDIAN)
                .set_update(LAST, RTA_UPDATE_ASYNC_REBUILD)
                .jitter(LAST, 10, -1)
                .end_frame()
                .fan(11, 64, 1, 1, None)
                .end_frame()
                .fan(12, 64, 1, 0, None)
                .stats(LAST)
                .bytes(),
            |s| s.frames == 6 && s.hits > 0 && s.failed == 0,
        ),
        (
            // Instances placed with the matrix stack, moved, removed, deleted.
            "instances",
            Enc::new(1)
                .begin(RTA_ACCEL_AUTO, RTA_MOTION_DYNAMIC)
                .set_build(LAST, RTA_BUILD_SWEEP_SAH)
                .soup(13, 120, 0, 0)
                .end()
                .push_matrix()
                .translate([2.0, 0.0, 0.0])
                .rotate(3.0, [0.0, 1.0, 0.0])
                .scale([0.5, 0.5, -0.5])
                .instantiate(LAST)
                .pop_matrix()
                .instantiate(LAST)
                .matrix(
                    code::MULT,
                    &[
                        0.0, -1.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.25, 0.0, 0.0, 1.0, -3.0,
                    ],
                )
                .instantiate(LAST)
                .end_frame()
                .fan(14, 256, 2, 0, Some((3, 1)))
                .set_transform(
                    M,
                    &[1.0, 0.0, 0.0, -2.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
                )
                .remove(IdRef::Known(1))
                .jitter(LAST, 15, -4)
                .end_frame()
                .fan(16, 200, 2, 3, None)
                .identity()
                .begin(RTA_ACCEL_BVH, RTA_MOTION_STATIC)
                .push(
                    &[-4.0, -4.0, -1.0, 4.0, -4.0, -1.0, 0.0, 4.0, -1.0],
                    &[0, 1, 2],
                )
                .end()
                .instantiate(LAST)
                .delete(M)
                .end_frame()
                .fan(17, 100, 2, 0, None)
                .bytes(),
            |s| s.frames == 3 && s.hits > 0 && s.failed == 0,
        ),
        (
            // Bad input everywhere: every call must fail cleanly and change nothing.
            "misuse",
            Enc::new(1)
                .null_context(0)
                .null_context(6)
                .null_context(23)
                .bad_context(5)
                .end()
                .pop_matrix()
                .push(&[0.0, 0.0, 0.0], &[0, 0, 0])
                .begin(4, 0) // no such RtaAccel
                .begin(RTA_ACCEL_KDTREE, 0)
                .begin(RTA_ACCEL_BVH, 3) // no such RtaMotion
                .begin(RTA_ACCEL_BVH, RTA_MOTION_STATIC)
                .begin(RTA_ACCEL_BVH, RTA_MOTION_STATIC)
                .push(
                    &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, f32::NAN, 1.0, 0.0],
                    &[0, 1, 2],
                )
                .push(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0], &[0, 1, 3])
                .push(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0], &[0, 1, 2])
                .instantiate(LAST)
                .end_frame()
                .end()
                .jitter(LAST, 1, 0)
                .instantiate(IdRef::Invalid)
                .instantiate(IdRef::Next)
                .set_threshold(LAST, 0.5, true)
                .set_build(LAST, 5)
                .set_update(LAST, 5)
                .stats(IdRef::Raw(77))
                .matrix(code::LOAD, &[0.0; 12])
                .matrix(
                    code::LOAD,
                    &[
                        1.0,
                        0.0,
                        0.0,
                        0.0,
                        0.0,
                        1.0,
                        0.0,
                        f32::INFINITY,
                        0.0,
                        0.0,
                        1.0,
                        0.0,
                    ],
                )
                .scale([1.0, 0.0, 1.0])
                .rotate(1.0, [0.0, 0.0, 0.0])
                .translate([f32::NAN, 0.0, 0.0])
                .instantiate(LAST)
                .set_transform(IdRef::Raw(12345), &program::IDENTITY)
                .remove(IdRef::Invalid)
                .end_frame()
                .bad_trace(1, 0, 0, 0)
                .bad_trace(2, 0, 2, 0)
                .bad_trace(3, 0, 4, 0)
                .bad_trace(4, 0, 5, 0)
                .bad_trace(5, 1, 3, 0)
                .bad_trace(6, 2, 6, 1)
                .bad_trace(7, 3, 1, 0)
                .bad_trace(8, 2, 7, 4)
                .delete(M)
                .delete(M)
                .bytes(),
            |s| s.failed >= 30 && s.frames == 1,
        ),
        (
            // Extreme magnitudes and degenerate triangles and rays.
            "extremes",
            Enc::new(2)
                .scene(RTA_MOTION_DYNAMIC, 18, 40, -20, 3)
                .scene(RTA_MOTION_DEFORMABLE, 19, 40, 30, 2)
                .fan(20, 256, -20, 0, None)
                .fan(21, 256, 30, 3, None)
                .rays(&[
                    ray([0.0; 3], [0.0; 3]),
                    ray([f32::NAN, 0.0, 0.0], [0.0, 0.0, 1.0]),
                    ray([0.0; 3], [f32::INFINITY, 0.0, 1.0]),
                    program::ray([0.0; 3], [0.0, 0.0, 1.0], 1.0, 1.0),
                    program::ray([0.0; 3], [0.0, 0.0, 1.0], f32::NAN, 1.0),
                    program::ray([0.0; 3], [0.0, 0.0, -1.0], 2.0, -2.0),
                    ray([3e38, -3e38, 1e30], [1e-40, 1.0, -1e-40]),
                ])
                .scale([1e-5, 1e-5, 1e-5])
                .instantiate(IdRef::Known(0))
                .end_frame()
                .fan(22, 256, -20, 1, Some((2, 2)))
                .bytes(),
            |s| s.frames >= 3,
        ),
    ]
}

fn corpus_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus/c_api")
}

#[test]
fn seed_corpus_is_made_by_the_recipes() {
    let dir = corpus_dir();
    let bless = std::env::var_os("RTANIM_BLESS").is_some();
    for (name, bytes, _) in seeds() {
        let path = dir.join(name);
        if bless {
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::write(&path, &bytes).unwrap();
            continue;
        }
        let committed = std::fs::read(&path).unwrap_or_else(|e| {
            panic!(
                "{}: {e}; run RTANIM_BLESS=1 cargo test --test fuzz_regressions",
                path.display()
            )
        });
        assert_eq!(
            committed,
            bytes,
            "{} differs from its recipe; run RTANIM_BLESS=1 cargo test --test fuzz_regressions",
            path.display()
        );
    }
}

#[test]
fn seed_corpus_replays_cleanly() {
    let recipes = seeds();
    let mut files: Vec<_> = std::fs::read_dir(corpus_dir())
        .expect("fuzz/corpus/c_api")
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert!(files.len() >= recipes.len());
    for path in files {
        let bytes = std::fs::read(&path).unwrap();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let stats = run_bytes(&bytes);
        println!("{name}: {stats:?}");
        if let Some((_, _, reaches)) = recipes.iter().find(|r| r.0 == name) {
            assert!(reaches(&stats), "{name} did not reach its paths: {stats:?}");
        }
    }
}

// ----- the decoder ---------------------------------------------------------------------------

#[test]
fn decoder_reads_back_what_the_encoder_wrote() {
    let bytes = Enc::new(2)
        .begin(RTA_ACCEL_BVH, RTA_MOTION_DEFORMABLE)
        .push(&[0.0, 0.125, -13.0, 1e10, f32::NAN, 7.3], &[0, 1, 1])
        .end()
        .instantiate(IdRef::Raw(0xdead_beef))
        .translate([1.0, -0.0, 0.1])
        .set_threshold(LAST, 0.5, false)
        .rays(&[ray([0.0, 0.0, 5.0], [0.0, 0.0, -1.0])])
        .end_frame()
        .bytes();
    let p = decode(&bytes);
    assert_eq!(p.build_threads, 2);
    let got: Vec<String> = p.ops.iter().map(|o| format!("{o:?}")).collect();
    let want = [
        "BeginObject { accel: 1, motion: 1, out: Valid }",
        "PushTriangles { xyz: [0.0, 0.125, -13.0, 10000000000.0, NaN, 7.3], xyz_arr: Valid, idx: [0, 1, 1], idx_arr: Valid }",
        "EndObject",
        "Instantiate { object: Raw(3735928559), out: Valid }",
        "Translate([1.0, -0.0, 0.1])",
        "SetRebuildThreshold { object: Last, factor: 1.5 }",
        "Trace { rays: [RtaRay { org_x: 0.0, org_y: 0.0, org_z: 5.0, tnear: 0.0, dir_x: 0.0, dir_y: 0.0, dir_z: -1.0, tfar: inf }], flags: 0, packet_flags: 0, packet_offsets: (0, 0), bad: None }",
        "EndFrame",
    ];
    assert_eq!(got, want);
}

#[test]
fn decoder_generates_what_the_recipes_say() {
    let p = decode(&Enc::new(1).scene(RTA_MOTION_DYNAMIC, 1, 3, 2, 0).bytes());
    assert_eq!(p.build_threads, 1);
    assert_eq!(p.ops.len(), 5);
    let Op::PushTriangles { xyz, idx, .. } = &p.ops[1] else {
        panic!("{:?}", p.ops[1]);
    };
    // 12 separate triangles of 3 vertices each.
    assert_eq!((xyz.len(), idx.len()), (108, 36));
    assert!(xyz.iter().all(|c| c.abs() <= 4.0 * 1.4));
    assert!(matches!(
        p.ops[3],
        Op::Instantiate {
            object: IdRef::Last,
            ..
        }
    ));
    let p = decode(&Enc::new(1).fan(1, 256, 0, 0, Some((1, 2))).bytes());
    let Op::Trace {
        rays,
        packet_offsets,
        bad: None,
        ..
    } = &p.ops[0]
    else {
        panic!("{:?}", p.ops[0]);
    };
    assert_eq!((rays.len(), *packet_offsets), (256, (1, 2)));
    let p = decode(&Enc::new(1).bad_trace(1, 2, 6, 1).bytes());
    assert!(
        format!("{:?}", p.ops[0]).contains("bad: Some((TracePacket, PacketCount(257)))"),
        "{:?}",
        p.ops[0]
    );
}

/// Checks skipped where inputs are random, for the open findings below (each has its own
/// test); drop a name once its bug is fixed. `finite-stats` (finding 2) and `unit-normal`
/// (finding 6) were fixed in 0f744b2 and no longer turn up (150 s of fuzzing with only
/// `tiny-direction` skipped: 10,643 executions, none). `tiny-direction` (finding 3) stays:
/// rays whose direction is below about 1e-20 are at the edge of single precision (their hit
/// distances approach the float range), and random programs still find such rays whose result
/// differs from the double-precision brute force.
const OPEN_FINDINGS: &[&str] = &["tiny-direction"];

#[test]
fn decoder_takes_any_bytes() {
    // Empty, truncated and random inputs decode and run; missing bytes read as zero.
    assert!(decode(&[]).ops.is_empty());
    let mut rng = program::Rng(42);
    for len in (0..64).chain([100, 300, 1000, 4096]) {
        for _ in 0..8 {
            let bytes: Vec<u8> = (0..len).map(|_| rng.u64() as u8).collect();
            let p = decode(&bytes);
            assert!(p.ops.len() <= program::MAX_OPS);
            program::run_ignoring(&p, OPEN_FINDINGS);
        }
    }
    for (_, bytes, _) in seeds() {
        for cut in [1, bytes.len() / 3, bytes.len() / 2, bytes.len() - 1] {
            run_bytes(&bytes[..cut]);
        }
    }
}

// ----- findings ------------------------------------------------------------------------------

/// Replays a crash input (a minimized libFuzzer artifact) through the decoder and runner.
fn replay(bytes: &[u8]) -> Stats {
    let p = decode(bytes);
    println!("{p:#?}");
    program::run(&p)
}

/// Finding 1 (fixed in 8bc80b2, "normals in double precision"): a hit on a triangle whose
/// edges are so long (1e10) or short (1e-15) that their cross product overflows or underflows
/// `float` when squared got the normal (0, 0, 0) instead of a unit vector.
///
/// Crash input: a soup of 1020 triangles in [-2^62, 2^62]^3, 256 rays at it.
#[test]
fn normal_of_huge_and_tiny_triangles_is_unit() {
    replay(&[
        0xdb, 0x97, 0x00, 0x00, 0xff, 0xff, 0x00, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff,
        0xff, 0xff, 0xff, 0xff, 0x00, 0x00, 0xdb,
    ]);
    // The same by hand: rta_push_triangles of (0,0,0), (1e10,0,0), (0,1e10,0), then of
    // (0,0,0), (1e-15,0,0), (0,1e-15,0) at z = 1, traced straight down.
    let (e9, e16) = (1e9, 2e-16);
    replay(
        &Enc::new(1)
            .begin(RTA_ACCEL_BVH, RTA_MOTION_STATIC)
            .push(&[0.0, 0.0, 0.0, 1e10, 0.0, 0.0, 0.0, 1e10, 0.0], &[0, 1, 2])
            .end()
            .instantiate(LAST)
            .begin(RTA_ACCEL_BVH, RTA_MOTION_STATIC)
            .push(
                &[0.0, 0.0, 1.0, 1e-15, 0.0, 1.0, 0.0, 1e-15, 1.0],
                &[0, 1, 2],
            )
            .end()
            .instantiate(LAST)
            .end_frame()
            .rays(&[
                ray([e9, e9, 5.0], [0.0, 0.0, -1.0]),
                ray([e16, e16, 5.0], [0.0, 0.0, -1.0]),
            ])
            .bytes(),
    );
}

// Finding 2. BUG: rta_object_stats reports sah_cost = NaN and sah_cost_at_build = NaN for an object
// whose bounding box's surface area overflows `float` (coordinates beyond ~5e18), where the
// cost model divides an infinite area by an infinite area. Expected: finite figures (say, the
// cost computed in double precision or relative to the root box without overflow).
// Sequence: rta_begin_object(ctx, RTA_ACCEL_BVH, RTA_MOTION_STATIC, &id);
// rta_push_triangles(ctx, {-1e19,-1e19,0, 1e19,-1e19,0, 0,1e19,1e19}, 3, {0,1,2}, 1);
// rta_end_object(ctx); rta_object_stats(ctx, id, &stats) -> RTA_OK with stats.sah_cost NaN.
// Crash input: a soup of 1020 triangles in [-2^62, 2^62]^3 (op 23), then rta_object_stats.
#[test]
fn sah_cost_of_a_huge_object_is_finite() {
    replay(&[
        0x26, 0x77, 0x00, 0x00, 0x01, 0xff, 0xff, 0xff, 0xff, 0x04, 0x5e, 0x5e, 0x5e, 0x5e, 0x5e,
        0x5e, 0x5e, 0x5e, 0x5e, 0x5e, 0x5e, 0xff, 0xff, 0xff, 0xff,
    ]);
    replay(
        &Enc::new(1)
            .begin(RTA_ACCEL_BVH, RTA_MOTION_STATIC)
            .push(
                &[-1e19, -1e19, 0.0, 1e19, -1e19, 0.0, 0.0, 1e19, 1e19],
                &[0, 1, 2],
            )
            .end()
            .stats(LAST)
            .bytes(),
    );
}

// Finding 3. BUG: a ray whose direction components are all below 1e-30 in magnitude but not all zero
// (a valid, traceable ray: only zero or NaN directions are degenerate) misses what it passes
// through. Every axis then counts as "parallel" (`RayPre::parallel`, |d| < 1e-30), so the box
// tests decide each axis by whether the origin lies inside the box, and a ray from outside
// never enters one. (At 1e-30 and above, or with one axis above it, such rays now hit.)
// Sequence: rta_begin_object(ctx, RTA_ACCEL_BVH, RTA_MOTION_STATIC, &id);
// rta_push_triangles(ctx, {-1,-1,5, 1,-1,5, 0,1,5}, 3, {0,1,2}, 1); rta_end_object(ctx);
// rta_instantiate(ctx, id, &inst); rta_end_frame(ctx);
// rta_trace(ctx, &ray, &hit, 1, 0) with ray = {org (0.125, 0, 0), tnear 0,
// dir (1e-40, 1e-40, 9.9e-32), tfar INFINITY}.
// Expected: a hit on prim 0 at t = 5 / 9.9e-32 = 5.05e31 (finite in float). Actual: a miss
// (t = INFINITY, ids RTA_INVALID_ID), from rta_trace, rta_occluded and the packet calls alike.
#[test]
fn tiny_direction_rays_hit() {
    let tiny = |d: [f32; 3]| ray([0.125, 0.0, 0.0], d);
    // Through the harness: the brute force sees the hit the library misses.
    replay(
        &Enc::new(1)
            .begin(RTA_ACCEL_BVH, RTA_MOTION_STATIC)
            .push(
                &[-1.0, -1.0, 5.0, 1.0, -1.0, 5.0, 0.0, 1.0, 5.0],
                &[0, 1, 2],
            )
            .end()
            .instantiate(LAST)
            .end_frame()
            .rays(&[
                tiny([0.0, 0.0, 1.0]),
                tiny([0.0, 0.0, 1e-30]),
                tiny([1e-40, -1e-40, 1e-30]),
                tiny([0.0, 0.0, 1.75e-30]),
                tiny([1e-40, 1e-40, 9.9e-32]),
            ])
            .bytes(),
    );
}

// Finding 4 (fixed in 36bf19c, "tnear = -inf reaching empty lanes"; found here at 20d20ec):
// rta_trace and rta_occluded on a valid ray with tnear = -INFINITY whose direction
// components are all negative panic inside the 8-wide BVH traversal
// (src/accel/bvh/traverse_wide.rs:488 in closest, :516 in any: "index out of bounds: the len
// is 2 but the index is 4294967295"), which the C boundary reports as RTA_ERROR_INTERNAL. An
// empty lane of a wide node has min = max = +inf; on an axis with a negative direction its
// slab is [-inf, -inf], so with tnear = -inf the box test gives lo = hi = -inf, `lo <= hi`
// holds, and the EMPTY child (UINT32_MAX) is pushed and dereferenced. (With any positive
// component, lo becomes +inf and the lane is skipped; with tnear finite, lo > hi.)
// Sequence: rta_begin_object(ctx, RTA_ACCEL_BVH, RTA_MOTION_STATIC, &id);
// rta_push_triangles(ctx, {0,0,0, 1,0,0, 0,1,0, 2,0,0, 3,0,0, 2,1,0}, 6, {0,1,2, 3,4,5}, 2);
// rta_end_object(ctx); rta_instantiate(ctx, id, &inst); rta_end_frame(ctx);
// rta_trace(ctx, &ray, &hit, 1, 0) with ray = {org (0.75, 0.75, 5), tnear -INFINITY,
// dir (-0.125, -0.125, -1), tfar INFINITY}.
// Expected: RTA_OK, a hit on prim 0 at t = 5 (as with tnear = 0). Actual: RTA_ERROR_INTERNAL
// (rta_occluded likewise; rta_trace_packet too, as packets trace each ray through it).
#[test]
fn rays_starting_at_minus_infinity_do_not_panic() {
    // Crash input: 84 copies of one triangle, 31 rays with tnear = -inf.
    replay(&[
        0x1c, 0xf7, 0x00, 0x00, 0x00, 0x00, 0x03, 0x15, 0x1e, 0x1e, 0xff, 0xff, 0xff, 0x1e, 0x1e,
        0x1e, 0x1e, 0x1e, 0x0e, 0x00, 0x1e, 0xff,
    ]);
}

#[test]
fn rays_starting_at_minus_infinity_do_not_panic_by_hand() {
    let r = program::ray(
        [0.75, 0.75, 5.0],
        [-0.125, -0.125, -1.0],
        f32::NEG_INFINITY,
        f32::INFINITY,
    );
    replay(
        &Enc::new(1)
            .begin(RTA_ACCEL_BVH, RTA_MOTION_STATIC)
            .push(
                &[
                    0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 2.0, 0.0, 0.0, 3.0, 0.0, 0.0, 2.0,
                    1.0, 0.0,
                ],
                &[0, 1, 2, 3, 4, 5],
            )
            .end()
            .instantiate(LAST)
            .end_frame()
            .rays(&[r])
            .bytes(),
    );
}

// Finding 5 (fixed in 36bf19c, "boxes behind the origin culled for tnear < 0"; found here at
// c555826): hits behind the origin (t < 0, inside an interval with tnear < 0) on a flat box were
// not found by rta_trace, rta_occluded or a one-ray packet. The box tests widen the slab exit
// as `exit * (1 + 2 gamma(3))` (Ize 2013), which is conservative only for exit >= 0; for a
// negative exit it moves the exit toward -inf, and for a box flat along an axis the ray is not
// parallel to (entry = exit on that axis) the box is culled. The same happens in the
// top-level BVH's binary node test, so in a packet another ray that does enter the instance box
// can pull the hit in: packets and single rays then disagree (how the fuzzer found it).
// Sequence: rta_begin_object(ctx, RTA_ACCEL_BVH, RTA_MOTION_STATIC, &id);
// rta_push_triangles(ctx, {-4,-4,-1, 4,-4,-1, 0,4,-1}, 3, {0,1,2}, 1); rta_end_object(ctx);
// rta_instantiate(ctx, id, &inst); rta_end_frame(ctx);
// rta_trace(ctx, &ray, &hit, 1, 0) with ray = {org (0, 0, 1), tnear -5, dir (0, 0, 1), tfar 5}
// (or dir (0.1, 0.1, 1)). Expected: a hit on prim 0 at t = -2. Actual: t = INFINITY, no ids.
#[test]
fn hits_behind_the_origin_are_found() {
    // Crash input (minimized): the triangle, then a packet of 240 rays with a common origin,
    // whose ray 30 (tnear -0.735, a hit at t = -0.623) the packet finds and rta_trace misses.
    let crash: &[u8] = &[
        0x00, 0x00, 0x01, 0x00, 0x02, 0x01, 0x03, 0x48, 0x48, 0x60, 0x88, 0x48, 0x60, 0x68, 0x88,
        0x60, 0x01, 0x00, 0x01, 0x02, 0x02, 0x2f, 0x03, 0x0e, 0xc8, 0x02, 0x7a, 0x12, 0x01, 0x11,
        0xef, 0xef, 0xef, 0xef, 0x63, 0x63, 0x63, 0x63, 0x63,
    ];
    replay(crash);
}

#[test]
fn hits_behind_the_origin_are_found_by_hand() {
    let tri = [-4.0, -4.0, -1.0, 4.0, -4.0, -1.0, 0.0, 4.0, -1.0];
    let behind = |d: [f32; 3]| program::ray([0.0, 0.0, 1.0], d, -5.0, 5.0);
    // One ray that enters the instance box, then the rays behind: the packet finds them, a
    // single ray does not; the brute force agrees with the packet.
    replay(
        &Enc::new(1)
            .begin(RTA_ACCEL_BVH, RTA_MOTION_STATIC)
            .push(&tri, &[0, 1, 2])
            .end()
            .instantiate(LAST)
            .end_frame()
            .rays(&[
                ray([0.0, 0.0, 1.0], [0.0, 0.0, -1.0]),
                behind([0.0, 0.0, 1.0]),
                behind([0.125, 0.125, 1.0]),
            ])
            .bytes(),
    );
}

// Finding 6. BUG: a hit on an instance whose (accepted) transform scales one axis far more than
// the others gets the normal (0, 0, 0). The world normal is the object normal times the inverse
// transpose, normalised in single precision: with a scale of 1e-20 on x the inverse holds 1e20,
// the squared length overflows `float`, and normalize_or_zero gives zero (src/scene/frame.rs,
// make_hit). Expected: the unit normal of the world triangle, here (-1, 0, 0) or (1, 0, 0).
// Sequence: rta_scale(ctx, 1e-20, 1, 1) -> RTA_OK; rta_begin_object(ctx, RTA_ACCEL_BVH,
// RTA_MOTION_STATIC, &id); rta_push_triangles(ctx, {0,-1,-1, 0,1,-1, 0,0,1}, 3, {0,1,2}, 1);
// rta_end_object(ctx); rta_instantiate(ctx, id, &inst); rta_end_frame(ctx);
// rta_trace(ctx, &ray, &hit, 1, 0) with ray = {org (-1, 0, 0), tnear 0, dir (1, 0, 0),
// tfar INFINITY} -> RTA_OK, t = 1, prim 0, but ng = (0, 0, 0).
#[test]
fn normal_under_a_strongly_anisotropic_transform_is_unit() {
    // Crash input (minimized): rta_mult_matrix by diag(1e-20, -1.375, -1.375) plus a
    // translation, a soup of 1020 triangles placed with it, 152 rays.
    replay(&[
        0x00, 0x68, 0x70, 0x68, 0x01, 0x00, 0x01, 0xf0, 0x02, 0x02, 0x00, 0x00, 0x00, 0x27, 0x97,
        0x97, 0x97, 0x97, 0x00, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x97, 0x97, 0x97, 0x97,
        0x97, 0x97, 0x97, 0x97, 0xb9,
    ]);
}

#[test]
fn normal_under_a_strongly_anisotropic_transform_is_unit_by_hand() {
    replay(
        &Enc::new(1)
            .scale([1e-20, 1.0, 1.0])
            .begin(RTA_ACCEL_BVH, RTA_MOTION_STATIC)
            .push(
                &[0.0, -1.0, -1.0, 0.0, 1.0, -1.0, 0.0, 0.0, 1.0],
                &[0, 1, 2],
            )
            .end()
            .instantiate(LAST)
            .end_frame()
            .rays(&[ray([-1.0, 0.0, 0.0], [1.0, 0.0, 0.0])])
            .bytes(),
    );
}

// Finding 7 (a harness error, found by the CI fuzz run at 8e5eac4): a ray with a huge direction
// (dir = (0, -1, -3e38)) hits at t = 6.7e-39, below the normal range of single precision,
// which the library cannot compute and reports as a miss; the harness demanded the hit. It now
// asks only for distances single precision computes (1e-30 < |t| < 1e37), as for hits beyond
// the float range behind an origin with tnear = -inf.
#[test]
fn hits_at_subnormal_distances_are_not_demanded() {
    replay(&[
        0x01, 0x17, 0x02, 0x12, 0x00, 0x00, 0x00, 0x28, 0xd6, 0x03, 0x17, 0x01, 0xff, 0xd6, 0x00,
        0x00, 0x00, 0x01, 0x12, 0x01, 0x15, 0x00, 0x00, 0x12, 0x01, 0x15, 0x00, 0x00, 0x00, 0xff,
        0xef, 0x03, 0x00, 0x00, 0x01, 0x12, 0x10, 0x07, 0x68, 0x68, 0x68, 0x68, 0x68, 0x68, 0x68,
        0xd3, 0xd2, 0x68, 0x68, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e,
        0x6e, 0x00, 0xff, 0xef, 0x03, 0x00, 0x00, 0x01, 0x12, 0x10, 0x07, 0x68, 0x68, 0x68, 0x68,
        0x68, 0x68, 0x68, 0xd3, 0xd2, 0x68, 0x68, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e,
        0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e,
        0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e,
        0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x20, 0x00, 0x6e, 0x6e, 0x68, 0x68, 0x68, 0x70, 0xd3,
        0x68, 0x68, 0x68, 0x68, 0xd3, 0x68, 0x70, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e,
        0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x6e, 0x68, 0x68, 0x68, 0x70, 0xd3, 0x68, 0x68,
        0x68, 0x68, 0xd3, 0x68, 0x70, 0xd3, 0x68, 0x68, 0x68, 0x70, 0x68, 0x68, 0x70, 0x70, 0x68,
        0x68, 0x68, 0xd2, 0x68, 0xd3, 0x68, 0x68, 0x68, 0x70, 0x68, 0x68, 0x70, 0x70, 0x68, 0x68,
        0x68, 0xd2, 0x68, 0x68, 0x70, 0x70, 0x59, 0x68, 0x68, 0x68, 0x78, 0x68, 0x68, 0x60, 0xdb,
        0xea, 0x58, 0xda, 0x68, 0xe2, 0x70, 0xe3, 0xd3, 0x00, 0x00, 0x01, 0x0b, 0xe5, 0xe5, 0xe5,
        0x0e, 0x00, 0x02, 0x11, 0x12, 0x01, 0x16, 0x00, 0x00, 0x00, 0xff, 0xd6, 0x01, 0x00, 0x30,
        0x02, 0x02, 0x01,
    ]);
}

/// Finding 8 (fixed in the same session it was found, at `057792e`): on a flat scene (an
/// instance scaled by 3.6e-15 along z, so thousands of triangles lie nearly on top of each
/// other), a packet returned a triangle 1 ulp farther than the one `rta_trace` found (t =
/// 3.4963233 against 3.496323). Box tests culled by the exact closest `t`: a box whose entry
/// rounds just above `t` was skipped although a triangle on its face lay at `tt < t`, so the
/// result depended on which of the two triangles was found first, and packets (which visit
/// leaves in their first ray's order) and single rays disagreed. Box tests now widen `t` by
/// 2^-19 (`traverse_wide::WIDEN_T`); triangle tests keep it exact.
///
/// Crash input: 3640 triangles squashed by the matrix stack, 245 rays of coordinates ~1e19.
#[test]
fn nearly_coincident_triangles_agree_in_packets_and_single_rays() {
    replay(&[
        0x01, 0x00, 0x00, 0x00, 0x01, 0x1b, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff,
        0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff,
        0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff,
        0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff,
        0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff,
        0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff,
        0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2,
        0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2,
        0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xe2, 0xff, 0xff, 0xff,
        0xff, 0xff, 0xff, 0xc8, 0x03, 0x1c, 0xc8, 0x04, 0x04, 0xc8, 0x00, 0x0a, 0x00, 0x00, 0x00,
        0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f,
        0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x4f,
        0x4f, 0x4f, 0x4f, 0x4f, 0x4f, 0x01, 0x01, 0xfd, 0xf3, 0xff, 0xf6, 0x87, 0x97, 0x97, 0xf3,
        0x80, 0x68, 0x70, 0x68, 0x0b, 0x6c, 0x6c, 0x64, 0x0e, 0xc8, 0x02, 0x0d, 0x0e, 0xc8, 0x02,
        0x08, 0x01, 0x21, 0x21, 0x21, 0x21, 0x21, 0x21, 0x21, 0x21, 0x21, 0x21, 0x21, 0x68, 0x60,
        0x68, 0x6c, 0x70, 0x68, 0x68, 0xdf, 0xdf, 0xdf, 0xdf, 0x28, 0x95, 0x97, 0x97, 0x70, 0x50,
        0x02, 0x0e, 0xc8, 0x02, 0x11, 0x12, 0x01, 0x0e, 0x00, 0x00, 0x00, 0xf4, 0xff, 0x04, 0x00,
        0x00, 0x35, 0x03, 0x01, 0x01, 0x01, 0x00, 0x02, 0x11, 0x12, 0x01, 0x0b, 0x00, 0x00, 0x00,
        0x00, 0x00, 0x7f, 0x03, 0xff, 0xff, 0xff, 0xff, 0x1b, 0xc8, 0x04, 0x2d, 0x11, 0x12, 0x01,
        0x01, 0x01, 0x02, 0x02, 0x03, 0x00, 0x00, 0xfa, 0x00, 0xc8, 0x03, 0x01, 0x03, 0x0e, 0xc8,
        0x02, 0x01, 0x11, 0x12, 0x01, 0x0c, 0x00, 0x00, 0x00, 0x3f, 0x03, 0x00, 0x00, 0x00, 0x01,
        0x1e, 0xc8, 0x02,
    ]);
}
