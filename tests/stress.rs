//! Concurrency stress through the C API: three threads trace (`rta_trace`, `rta_occluded`,
//! `rta_trace_packet`, `rta_occluded_packet`, chosen at random per call) while one thread edits
//! and commits frames as fast as it can, for `RTANIM_STRESS_SECS` seconds (default 3).
//!
//! Every frame moves a rigid instance (`rta_set_transform`), deforms a refitted grid and an
//! asynchronously rebuilt one, jitters a dynamic triangle soup (rebuilt, with its builder
//! changed every few frames), adds and removes instances of a small object, creates objects and
//! deletes old ones with their instances.
//!
//! Each call identifies the frame it saw: the frame number is written in binary by marker
//! quads far from the rest of the scene (bit `i` present or not), and every call carries one
//! marker ray per bit. The editor records each frame's world-space triangles before committing
//! it, and every answer of the call, marker rays included, is checked against the
//! double-precision brute force of exactly that frame (tests/common's tolerance rules). A
//! call must also see a frame at least as new as the last one committed before it started
//! (no stale frame), no newer than the last one begun when it returned, and no older than the
//! previous call of its thread. A torn frame (parts of two frames) would disagree with the
//! brute force of whichever frame its markers name.

mod common;

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::*;
use rtanim::ffi::*;
use rtanim::io::MeshData;

/// Bits of the frame number written by markers (frames are capped below 2^BITS).
const BITS: usize = 20;
const TRACERS: u64 = 3;
/// The scene's moving parts stay inside this box, far from the markers.
const LO: [f32; 3] = [-14.0, -14.0, -8.0];
const HI: [f32; 3] = [14.0, 14.0, 8.0];

fn marker_xy(bit: usize) -> (f32, f32) {
    (1000.0 + 4.0 * bit as f32, 1000.0)
}

/// The ray that sees marker `bit` (well inside its quad), and only it.
fn marker_ray(bit: usize) -> RtaRay {
    let (x, y) = marker_xy(bit);
    ray(
        [x + 0.1, y + 0.2, 50.0],
        [0.0, 0.0, -1.0],
        0.0,
        f32::INFINITY,
    )
}

// ----- geometry --------------------------------------------------------------------------------

/// An `n` x `n` grid over `[x0, x0 + size] x [y0, y0 + size]` at z = 0.
fn grid(n: usize, x0: f32, y0: f32, size: f32) -> MeshData {
    let mut m = MeshData::default();
    for j in 0..=n {
        for i in 0..=n {
            m.vertices.push([
                x0 + size * i as f32 / n as f32,
                y0 + size * j as f32 / n as f32,
                0.0,
            ]);
        }
    }
    let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    for j in 0..n {
        for i in 0..n {
            m.triangles.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            m.triangles.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    m
}

/// `n` random triangles of edge up to `size` inside the box `lo..hi`.
fn soup(rng: &mut Rng, n: usize, lo: [f32; 3], hi: [f32; 3], size: f32) -> MeshData {
    let mut m = MeshData::default();
    for t in 0..n as u32 {
        let c: Vec<f32> = (0..3).map(|k| rng.range(lo[k], hi[k])).collect();
        for _ in 0..3 {
            m.vertices.push([
                c[0] + rng.range(-size, size),
                c[1] + rng.range(-size, size),
                c[2] + rng.range(-size, size),
            ]);
        }
        m.triangles.push([3 * t, 3 * t + 1, 3 * t + 2]);
    }
    m
}

fn tetrahedron() -> MeshData {
    MeshData {
        vertices: vec![
            [1.0, 1.0, 1.0],
            [1.0, -1.0, -1.0],
            [-1.0, 1.0, -1.0],
            [-1.0, -1.0, 1.0],
        ],
        triangles: vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]],
    }
}

/// Rotation by `a` about the unit `axis`, scaled by `s`, then translated by `t` (3x4 row-major).
fn matrix(axis: [f32; 3], a: f32, s: f32, t: [f32; 3]) -> [f32; 12] {
    let [x, y, z] = norm(axis);
    let (sn, c) = a.sin_cos();
    let r = [
        [
            c + x * x * (1.0 - c),
            x * y * (1.0 - c) - z * sn,
            x * z * (1.0 - c) + y * sn,
        ],
        [
            y * x * (1.0 - c) + z * sn,
            c + y * y * (1.0 - c),
            y * z * (1.0 - c) - x * sn,
        ],
        [
            z * x * (1.0 - c) - y * sn,
            z * y * (1.0 - c) + x * sn,
            c + z * z * (1.0 - c),
        ],
    ];
    let mut m = [0.0; 12];
    for i in 0..3 {
        for j in 0..3 {
            m[4 * i + j] = s * r[i][j];
        }
        m[4 * i + 3] = t[i];
    }
    m
}

fn random_matrix(rng: &mut Rng, lo: f32, hi: f32) -> [f32; 12] {
    let axis = [
        rng.range(-1.0, 1.0),
        rng.range(-1.0, 1.0),
        rng.range(0.1, 1.0),
    ];
    let t = [rng.range(lo, hi), rng.range(lo, hi), rng.range(-5.0, 5.0)];
    matrix(
        axis,
        rng.range(0.0, std::f32::consts::TAU),
        rng.range(0.5, 2.0),
        t,
    )
}

// ----- the editor's record of the scene --------------------------------------------------------

/// What one committed frame holds, for the brute force.
struct FrameModel {
    tris: Vec<RefTri>,
    object_of: HashMap<RtaInstanceId, RtaObjectId>,
}

/// The scene as the editor last edited it (vertex updates included: they apply at the commit).
#[derive(Default)]
struct Mirror {
    meshes: HashMap<RtaObjectId, MeshData>,
    instances: BTreeMap<RtaInstanceId, (RtaObjectId, [f32; 12])>,
}

impl Mirror {
    fn model(&self) -> FrameModel {
        let mut tris = Vec::new();
        let mut object_of = HashMap::new();
        for (&inst, &(obj, m)) in &self.instances {
            let w = world_triangles(&self.meshes[&obj], &m);
            tris.extend(w.into_iter().enumerate().map(|(p, t)| (t, p as u32, inst)));
            object_of.insert(inst, obj);
        }
        FrameModel { tris, object_of }
    }
}

/// State shared by the editor and the tracers.
struct Shared {
    /// Recorded frames still needed by some tracer, by number.
    frames: Mutex<BTreeMap<u64, Arc<FrameModel>>>,
    /// Number of the frame being committed (stored before `rta_end_frame`).
    begun: AtomicU64,
    /// Number of the last frame whose `rta_end_frame` returned.
    committed: AtomicU64,
    /// Per tracer: every frame it may still decode is at least this (for pruning `frames`).
    low_water: Vec<AtomicU64>,
    done: AtomicBool,
}

struct Editor<'a> {
    ctx: &'a Ctx,
    rng: Rng,
    mirror: Mirror,
    marker_obj: RtaObjectId,
    markers: [Option<RtaInstanceId>; BITS],
    rigid_inst: RtaInstanceId,
    soft: (RtaObjectId, MeshData),
    lazy: (RtaObjectId, MeshData),
    dynamic: (RtaObjectId, MeshData),
    tetra: RtaObjectId,
    churn: Vec<RtaInstanceId>,
    transient: Vec<RtaObjectId>,
    ops: HashMap<&'static str, u64>,
}

impl<'a> Editor<'a> {
    fn add(&mut self, motion: RtaMotion, mesh: MeshData) -> RtaObjectId {
        let id = self.ctx.add_mesh(RTA_ACCEL_BVH, motion, &mesh);
        self.mirror.meshes.insert(id, mesh);
        id
    }

    fn place(&mut self, obj: RtaObjectId, m: [f32; 12]) -> RtaInstanceId {
        let id = self.ctx.instantiate(obj, &m);
        self.mirror.instances.insert(id, (obj, m));
        *self.ops.entry("instances added").or_default() += 1;
        id
    }

    fn remove(&mut self, inst: RtaInstanceId) {
        let c = self.ctx;
        c.ok(unsafe { rta_remove_instance(c.0, inst) }, "remove_instance");
        self.mirror.instances.remove(&inst);
        *self.ops.entry("instances removed").or_default() += 1;
    }

    fn update(&mut self, obj: RtaObjectId, v: Vec<[f32; 3]>) {
        let c = self.ctx;
        c.ok(
            unsafe { rta_update_vertices(c.0, obj, v.as_ptr() as *const f32, v.len() as u32) },
            "update_vertices",
        );
        self.mirror.meshes.get_mut(&obj).unwrap().vertices = v;
    }

    fn new(ctx: &'a Ctx) -> Self {
        let mut e = Editor {
            ctx,
            rng: Rng(0x5eed),
            mirror: Mirror::default(),
            marker_obj: 0,
            markers: [None; BITS],
            rigid_inst: 0,
            soft: (0, grid(12, 2.0, -5.0, 10.0)),
            lazy: (0, grid(10, -12.0, 3.0, 9.0)),
            dynamic: (0, MeshData::default()),
            tetra: 0,
            churn: Vec::new(),
            transient: Vec::new(),
            ops: HashMap::new(),
        };
        e.marker_obj = e.add(RTA_MOTION_STATIC, grid(1, -1.0, -1.0, 2.0));
        let rigid = e.add(RTA_MOTION_STATIC, grid(8, -4.0, -4.0, 8.0));
        e.rigid_inst = e.place(rigid, IDENTITY);
        e.soft.0 = e.add(RTA_MOTION_DEFORMABLE, e.soft.1.clone());
        e.place(e.soft.0, IDENTITY);
        e.lazy.0 = e.add(RTA_MOTION_DEFORMABLE, e.lazy.1.clone());
        let c = ctx;
        c.ok(
            unsafe { rta_object_set_update(c.0, e.lazy.0, RTA_UPDATE_ASYNC_REBUILD) },
            "set_update",
        );
        e.place(e.lazy.0, IDENTITY);
        e.dynamic.1 = soup(&mut e.rng, 60, [-4.0, -12.0, -3.0], [4.0, -4.0, 3.0], 1.5);
        e.dynamic.0 = e.add(RTA_MOTION_DYNAMIC, e.dynamic.1.clone());
        e.place(e.dynamic.0, IDENTITY);
        e.tetra = e.add(RTA_MOTION_STATIC, tetrahedron());
        e
    }

    /// The edits that make frame `k`.
    fn edit(&mut self, k: u64) {
        let f = k as f32;
        // Rigid motion.
        let m = matrix(
            [0.2, 1.0, 0.3],
            0.07 * f,
            1.0,
            [-6.0 + 2.0 * (0.05 * f).sin(), 0.0, 0.5],
        );
        let c = self.ctx;
        c.ok(
            unsafe { rta_set_transform(c.0, self.rigid_inst, m.as_ptr()) },
            "set_transform",
        );
        self.mirror.instances.get_mut(&self.rigid_inst).unwrap().1 = m;
        *self.ops.entry("transforms").or_default() += 1;
        // Waves: a refitted grid and an asynchronously rebuilt one.
        for (obj, phase) in [(self.soft.0, 0.13 * f), (self.lazy.0, -0.21 * f)] {
            let base = if obj == self.soft.0 {
                &self.soft.1
            } else {
                &self.lazy.1
            };
            let v = base
                .vertices
                .iter()
                .map(|p| {
                    [
                        p[0],
                        p[1],
                        3.0 * (0.6 * p[0] + phase).sin() * (0.4 * p[1]).cos(),
                    ]
                })
                .collect();
            self.update(obj, v);
            *self.ops.entry("deformations").or_default() += 1;
        }
        // The dynamic soup jitters (rebuilt every frame), its builder changing now and then.
        let v = self.dynamic.1.vertices.iter().map(|p| {
            [
                p[0] + self.rng.range(-0.3, 0.3),
                p[1] + self.rng.range(-0.3, 0.3),
                p[2],
            ]
        });
        let v: Vec<[f32; 3]> = v.collect();
        self.update(self.dynamic.0, v);
        *self.ops.entry("rebuilds").or_default() += 1;
        if k.is_multiple_of(5) {
            let build = [
                RTA_BUILD_SWEEP_SAH,
                RTA_BUILD_BINNED_SAH,
                RTA_BUILD_SPATIAL_MEDIAN,
                RTA_BUILD_MORTON,
            ][(k / 5 % 4) as usize];
            c.ok(
                unsafe { rta_object_set_build(c.0, self.dynamic.0, build) },
                "set_build",
            );
            *self.ops.entry("builder changes").or_default() += 1;
        }
        // Instances come and go.
        if self.churn.len() < 12 && self.rng.f32() < 0.6 {
            let m = random_matrix(&mut self.rng, -10.0, 10.0);
            let i = self.place(self.tetra, m);
            self.churn.push(i);
        }
        if !self.churn.is_empty() && self.rng.f32() < 0.5 {
            let i = self
                .churn
                .swap_remove((self.rng.u64() % self.churn.len() as u64) as usize);
            self.remove(i);
        }
        // Objects come and go, deleted with their instances.
        if k.is_multiple_of(4) {
            let mut rng = Rng(k);
            let mesh = soup(&mut rng, 30, [-3.0; 3], [3.0; 3], 1.0);
            let obj = self.add(RTA_MOTION_STATIC, mesh);
            for _ in 0..1 + k % 2 {
                let m = random_matrix(&mut self.rng, -8.0, 8.0);
                self.place(obj, m);
            }
            self.transient.push(obj);
            *self.ops.entry("objects created").or_default() += 1;
            if self.transient.len() > 4 {
                let old = self.transient.remove(0);
                c.ok(unsafe { rta_delete_object(c.0, old) }, "delete_object");
                self.mirror.meshes.remove(&old);
                self.mirror.instances.retain(|_, (o, _)| *o != old);
                *self.ops.entry("objects deleted").or_default() += 1;
            }
        }
        // The frame number in binary.
        for bit in 0..BITS {
            let want = (k >> bit) & 1 == 1;
            match (self.markers[bit], want) {
                (None, true) => {
                    let (x, y) = marker_xy(bit);
                    let m = [1.0, 0.0, 0.0, x, 0.0, 1.0, 0.0, y, 0.0, 0.0, 1.0, 0.0];
                    self.markers[bit] = Some(self.place(self.marker_obj, m));
                }
                (Some(i), false) => {
                    self.remove(i);
                    self.markers[bit] = None;
                }
                _ => {}
            }
        }
    }

    /// Records frame `k`, then commits it.
    fn commit(&mut self, k: u64, sh: &Shared) {
        let model = Arc::new(self.mirror.model());
        {
            let mut frames = sh.frames.lock().unwrap();
            let keep = sh
                .low_water
                .iter()
                .map(|w| w.load(Ordering::Acquire))
                .min()
                .unwrap_or(0);
            // Frames below every tracer's low-water mark can no longer be decoded.
            frames.retain(|&n, _| n >= keep);
            frames.insert(k, model);
        }
        sh.begun.store(k, Ordering::Release);
        self.ctx.end_frame();
        sh.committed.store(k, Ordering::Release);
    }
}

// ----- the tracers -----------------------------------------------------------------------------

#[derive(Default)]
struct TracerStats {
    calls: [u64; 4],
    rays: u64,
    edge: usize,
    frames: BTreeSet<u64>,
}

const CALLS: [&str; 4] = [
    "rta_trace",
    "rta_occluded",
    "rta_trace_packet",
    "rta_occluded_packet",
];

fn tracer(ctx: &Ctx, sh: &Shared, tid: usize) -> TracerStats {
    let mut rng = Rng(1000 + tid as u64);
    let mut st = TracerStats::default();
    let mut last = 0;
    while !sh.done.load(Ordering::Acquire) {
        let kind = (rng.u64() % 4) as usize;
        // Packets take up to RTA_PACKET_MAX rays, including the markers.
        let extra = match kind {
            0 | 1 => 44,
            _ => 1 + (rng.u64() % (RTA_PACKET_MAX - BITS) as u64) as usize,
        };
        let mut rays: Vec<RtaRay> = (0..BITS).map(marker_ray).collect();
        rays.extend(random_rays(LO, HI, extra, rng.u64()));
        let occlusion = matches!(kind, 1 | 3);
        if occlusion {
            // Occlusion over cut intervals too.
            for r in rays[BITS..].iter_mut() {
                if rng.f32() < 0.5 {
                    r.tfar = rng.range(0.05, 1.0);
                }
            }
        }
        let floor = sh.committed.load(Ordering::Acquire);
        sh.low_water[tid].store(floor, Ordering::Release);
        let (hits, occ) = match kind {
            0 => (ctx.trace(&rays), vec![]),
            1 => (vec![], ctx.occluded(&rays)),
            2 => (ctx.trace_packets(&rays, rays.len()), vec![]),
            _ => (vec![], ctx.occluded_packets(&rays, rays.len())),
        };
        let ceiling = sh.begun.load(Ordering::Acquire);
        let marked = |bit: usize| {
            if !occlusion {
                hits[bit].instance_id != RTA_INVALID_ID
            } else {
                occ[bit] == 1
            }
        };
        let k = (0..BITS).fold(0u64, |k, bit| k | (marked(bit) as u64) << bit);
        let label = format!(
            "thread {tid} call {} ({}), frame {k}",
            st.calls.iter().sum::<u64>(),
            CALLS[kind]
        );
        assert!(
            k >= floor,
            "{label}: stale, frame {floor} was committed before the call"
        );
        assert!(
            k <= ceiling,
            "{label}: frame {ceiling} was the newest begun when the call returned"
        );
        assert!(
            k >= last,
            "{label}: older than frame {last} seen by the previous call"
        );
        last = k;
        let model = sh.frames.lock().unwrap().get(&k).cloned();
        let model = model.unwrap_or_else(|| panic!("{label}: no such frame recorded"));
        if !occlusion {
            st.edge += compare(&label, &model.tris, &rays, &hits).edge;
            for (i, h) in hits.iter().enumerate() {
                if h.instance_id != RTA_INVALID_ID {
                    assert_eq!(
                        Some(&h.object_id),
                        model.object_of.get(&h.instance_id),
                        "{label}: ray {i} reports the wrong object for instance {}",
                        h.instance_id
                    );
                }
            }
        } else {
            st.edge += compare_occlusion(&label, &model.tris, &rays, &occ);
        }
        st.calls[kind] += 1;
        st.rays += rays.len() as u64;
        st.frames.insert(k);
    }
    st
}

#[test]
fn tracing_while_editing_and_committing() {
    let secs: f64 = std::env::var("RTANIM_STRESS_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3.0);
    let ctx = Ctx::new(2);
    let mut ed = Editor::new(&ctx);
    let sh = Shared {
        frames: Mutex::new(BTreeMap::new()),
        begun: AtomicU64::new(0),
        committed: AtomicU64::new(0),
        low_water: (0..TRACERS).map(|_| AtomicU64::new(0)).collect(),
        done: AtomicBool::new(false),
    };
    ed.edit(1);
    ed.commit(1, &sh);

    let start = Instant::now();
    let (k, stats) = std::thread::scope(|s| {
        let tracers: Vec<_> = (0..TRACERS as usize)
            .map(|tid| {
                let (ctx, sh) = (&ctx, &sh);
                s.spawn(move || tracer(ctx, sh, tid))
            })
            .collect();
        // Stop the tracers even if the editor fails.
        struct Stop<'a>(&'a AtomicBool);
        impl Drop for Stop<'_> {
            fn drop(&mut self) {
                self.0.store(true, Ordering::Release);
            }
        }
        let stop = Stop(&sh.done);
        let mut k = 1;
        while start.elapsed() < Duration::from_secs_f64(secs) && k + 1 < 1 << BITS {
            k += 1;
            ed.edit(k);
            ed.commit(k, &sh);
        }
        drop(stop);
        let stats: Vec<TracerStats> = tracers.into_iter().map(|t| t.join().unwrap()).collect();
        (k, stats)
    });
    let elapsed = start.elapsed().as_secs_f64();
    // Both sides did enough to mean something.
    let calls: u64 = stats.iter().flat_map(|s| s.calls).sum();
    let rays: u64 = stats.iter().map(|s| s.rays).sum();
    let seen: BTreeSet<u64> = stats
        .iter()
        .flat_map(|s| s.frames.iter().copied())
        .collect();
    let edge: usize = stats.iter().map(|s| s.edge).sum();
    let per_kind: Vec<String> = (0..4)
        .map(|i| {
            format!(
                "{} {}",
                stats.iter().map(|s| s.calls[i]).sum::<u64>(),
                CALLS[i]
            )
        })
        .collect();
    let mut ops: Vec<_> = ed.ops.iter().collect();
    ops.sort();
    eprintln!(
        "stress: {elapsed:.1} s, {k} frames committed ({ops:?}); {TRACERS} threads made {calls} calls \
         ({}), {rays} rays checked against the brute force of {} distinct frames; \
         {edge} near-edge disagreements",
        per_kind.join(", "),
        seen.len()
    );
    assert!(k >= 20, "only {k} frames committed");
    assert!(calls >= 40, "only {calls} calls checked");
    assert!(stats.iter().all(|s| s.calls.iter().sum::<u64>() > 0));
    assert!(
        seen.len() >= 10,
        "calls saw only {} distinct frames",
        seen.len()
    );
}
