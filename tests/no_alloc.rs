//! No heap allocation per call on any trace path (issue 11): after a thread's first call of each
//! kind, `rta_trace` and `rta_occluded` (with and without `RTA_TRACE_COHERENT`, batches of 1 to
//! 17,000 rays), `rta_trace_packet` / `rta_occluded_packet` (1 to `RTA_PACKET_MAX` rays) and
//! their counterparts on `Frame` allocate nothing.
//!
//! A counting global allocator counts every allocation made on any thread while a check is
//! armed, and separately those made on the tracing thread: the context's build pool is idle
//! during tracing, so any allocation on another thread would mean a call handed work to it.
//! Everything runs in one test function so that no other test thread allocates meanwhile.
//! Every case is checked and the failures are listed together at the end.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use common::*;
use rtanim::ffi::*;
use rtanim::geometry::shapes::{sphere, torus};
use rtanim::io::MeshData;
use rtanim::{Hit, PacketHits, PacketRays, Ray, Scene};

struct Counting;

static ARMED: AtomicBool = AtomicBool::new(false);
static ALL: AtomicU64 = AtomicU64::new(0);

thread_local! {
    /// Allocations by this thread while armed (a `const` cell: reading it never allocates).
    static MINE: Cell<u64> = const { Cell::new(0) };
}

impl Counting {
    #[inline]
    fn note(&self) {
        if ARMED.load(Ordering::Relaxed) {
            ALL.fetch_add(1, Ordering::Relaxed);
            let _ = MINE.try_with(|c| c.set(c.get() + 1));
        }
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        self.note();
        unsafe { System.alloc(l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        self.note();
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        self.note();
        unsafe { System.realloc(p, l, new) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static COUNTING: Counting = Counting;

/// Allocations (on all threads, on this thread) while `f` runs.
fn allocations(f: impl FnOnce()) -> (u64, u64) {
    ALL.store(0, Ordering::SeqCst);
    MINE.with(|c| c.set(0));
    ARMED.store(true, Ordering::SeqCst);
    f();
    ARMED.store(false, Ordering::SeqCst);
    (ALL.load(Ordering::SeqCst), MINE.with(|c| c.get()))
}

/// Batch sizes of `rta_trace` / `rta_occluded`: around the packet size (256), the coherent
/// sort's batch (4096) and the 16,384 rays the C layer used to convert per chunk.
const BATCHES: [usize; 10] = [1, 2, 7, 64, 255, 256, 1000, 4096, 5000, 17000];
/// Packet sizes: around the eight-ray groups and up to `RTA_PACKET_MAX`.
const PACKETS: [usize; 8] = [1, 2, 7, 8, 64, 100, 255, 256];

/// Calls per case: thousands for small batches, at least a few for the largest.
fn calls_for(batch: usize) -> usize {
    (65536 / batch).clamp(4, 2000)
}

/// The window of `pool` used by call `k` of a case: a different one each call.
fn window(pool: &[RtaRay], k: usize, n: usize) -> &[RtaRay] {
    let at = (k * 97) % (pool.len() - n + 1);
    &pool[at..at + n]
}

fn mat(rows: [[f32; 4]; 3]) -> [f32; 12] {
    let mut m = [0.0; 12];
    for (i, r) in rows.iter().enumerate() {
        m[4 * i..4 * i + 4].copy_from_slice(r);
    }
    m
}

/// A rotation about y by `deg`, scaled by `s`, translated by `t`.
fn placed(deg: f32, s: f32, t: [f32; 3]) -> [f32; 12] {
    let (sn, cs) = deg.to_radians().sin_cos();
    mat([
        [s * cs, 0.0, s * sn, t[0]],
        [0.0, s, 0.0, t[1]],
        [-s * sn, 0.0, s * cs, t[2]],
    ])
}

fn torus_mesh() -> MeshData {
    torus(64, 32, 1.0, 0.35) // 4,096 triangles
}

fn sphere_mesh() -> MeshData {
    sphere(64, 0.6) // 4,096 triangles
}

/// The scenes: several instances of two objects (the top level has several leaves), and a lone
/// instance with and without a transform (the frame skips the top level for those).
fn c_scenes() -> Vec<(&'static str, Ctx)> {
    let many = Ctx::new(2);
    let t = many.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &torus_mesh());
    let s = many.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &sphere_mesh());
    many.instantiate(t, &IDENTITY);
    many.instantiate(t, &placed(70.0, 0.8, [2.2, 0.3, -1.0]));
    many.instantiate(s, &placed(0.0, 1.0, [-2.0, 0.0, 0.5]));
    many.instantiate(s, &placed(30.0, 1.5, [0.5, 1.2, -2.5]));
    many.end_frame();
    let lone = Ctx::new(1);
    let t = lone.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &torus_mesh());
    lone.instantiate(t, &IDENTITY);
    lone.end_frame();
    let moved = Ctx::new(1);
    let t = moved.add_mesh(RTA_ACCEL_BVH, RTA_MOTION_STATIC, &torus_mesh());
    moved.instantiate(t, &placed(20.0, 1.3, [0.4, -0.2, 0.3]));
    moved.end_frame();
    vec![
        ("four instances", many),
        ("lone instance", lone),
        ("lone moved instance", moved),
    ]
}

const LO: [f32; 3] = [-3.0, -1.5, -3.5];
const HI: [f32; 3] = [3.5, 2.5, 1.5];

/// Ray sets: rows of camera pixels (hits and misses, one origin), and the same with every
/// fourth ray replaced by an awkward or untraceable one (tied directions, intervals behind the
/// origin, far origins, tiny and huge directions, NaN, empty intervals, zero directions).
fn ray_sets() -> Vec<(&'static str, Vec<RtaRay>)> {
    let camera = camera_rays(LO, HI, 160, 128);
    let odd = awkward_rays(LO, HI, 1000, 7);
    let mut mixed = camera.clone();
    for (i, r) in mixed.iter_mut().enumerate().filter(|(i, _)| i % 4 == 1) {
        let c = *r;
        *r = match (i / 4) % 8 {
            0 => ray(
                [c.org_x, c.org_y, c.org_z],
                [c.dir_x * 1e-30, c.dir_y * 1e-30, c.dir_z * 1e-30],
                0.0,
                f32::INFINITY,
            ),
            1 => ray(
                [c.org_x, c.org_y, c.org_z],
                [c.dir_x * 1e30, c.dir_y * 1e30, c.dir_z * 1e30],
                0.0,
                f32::INFINITY,
            ),
            2 => RtaRay {
                org_x: f32::NAN,
                ..c
            },
            3 => RtaRay {
                tnear: 2.0,
                tfar: 1.0,
                ..c
            },
            4 => RtaRay {
                dir_x: 0.0,
                dir_y: 0.0,
                dir_z: 0.0,
                ..c
            },
            _ => odd[(i / 4) % odd.len()],
        };
    }
    vec![("camera rays", camera), ("mixed rays", mixed)]
}

/// Rays that every call must skip: empty intervals.
fn untraceable(pool: &[RtaRay]) -> Vec<RtaRay> {
    pool.iter()
        .map(|r| RtaRay {
            tnear: 1.0,
            tfar: 0.5,
            ..*r
        })
        .collect()
}

fn fill_packet_with(p: &mut RtaPacket, rays: &[RtaRay], flags: u32) {
    fill_packet(p, rays);
    p.flags = flags;
}

fn fill_soa(p: &mut PacketRays, rays: &[Ray]) {
    p.count = rays.len();
    for (i, r) in rays.iter().enumerate() {
        p.set(i, r);
    }
}

/// One case: a label, and the calls to count (every status must be `RTA_OK`).
struct Checks {
    failures: Vec<String>,
    cases: usize,
}

impl Checks {
    fn check(&mut self, label: impl FnOnce() -> String, calls: impl FnOnce() -> bool) {
        self.cases += 1;
        let mut ok = true;
        let (all, mine) = allocations(|| ok = calls());
        if !ok {
            self.failures.push(format!("{}: a call failed", label()));
        } else if all != 0 {
            self.failures.push(format!(
                "{}: {all} allocations ({mine} on the tracing thread, {} on others)",
                label(),
                all - mine
            ));
        }
    }
}

#[test]
fn trace_paths_allocate_nothing_after_the_first_call() {
    let scenes = c_scenes();
    let sets = ray_sets();
    let dead = untraceable(&sets[0].1);
    let max = *BATCHES.iter().max().unwrap();
    let mut hits = vec![miss_hit(); max];
    let mut occ = vec![0u8; max];
    let mut packet: Box<RtaPacket> = Box::new(unsafe { std::mem::zeroed() });
    let mut packet_hits: Box<RtaPacketHit> = Box::new(unsafe { std::mem::zeroed() });
    let mut packet_occ = [0u8; RTA_PACKET_MAX];
    let mut checks = Checks {
        failures: Vec::new(),
        cases: 0,
    };
    let ok = |s: RtaStatus| s == RtaStatus::RTA_OK;

    // A thread's first call of each kind may set up what later calls reuse.
    {
        let (ctx, rays) = (scenes[0].1 .0, &sets[1].1[..300]);
        unsafe {
            for flags in [0, RTA_TRACE_COHERENT] {
                let n = rays.len();
                assert!(ok(rta_trace(
                    ctx,
                    rays.as_ptr(),
                    hits.as_mut_ptr(),
                    n,
                    flags
                )));
                assert!(ok(rta_occluded(
                    ctx,
                    rays.as_ptr(),
                    occ.as_mut_ptr(),
                    n,
                    flags
                )));
            }
            fill_packet_with(&mut packet, &rays[..RTA_PACKET_MAX], 0);
            assert!(ok(rta_trace_packet(ctx, &*packet, &mut *packet_hits)));
            assert!(ok(rta_occluded_packet(
                ctx,
                &*packet,
                packet_occ.as_mut_ptr()
            )));
        }
    }

    for (scene, ctx) in &scenes {
        let ctx = ctx.0;
        for (set, pool) in &sets {
            for flags in [0, RTA_TRACE_COHERENT] {
                let mode = if flags == 0 {
                    ""
                } else {
                    " RTA_TRACE_COHERENT"
                };
                for n in BATCHES {
                    let calls = calls_for(n);
                    checks.check(
                        || format!("{scene}, {set}: {calls} x rta_trace({n}{mode})"),
                        || {
                            (0..calls).all(|k| unsafe {
                                let r = window(pool, k, n);
                                ok(rta_trace(ctx, r.as_ptr(), hits.as_mut_ptr(), n, flags))
                            })
                        },
                    );
                    checks.check(
                        || format!("{scene}, {set}: {calls} x rta_occluded({n}{mode})"),
                        || {
                            (0..calls).all(|k| unsafe {
                                let r = window(pool, k, n);
                                ok(rta_occluded(ctx, r.as_ptr(), occ.as_mut_ptr(), n, flags))
                            })
                        },
                    );
                }
            }
            for n in PACKETS {
                // Camera rays share their origin, so they may say so.
                let flag_sets: &[u32] = if *set == "camera rays" {
                    &[0, RTA_PACKET_COMMON_ORIGIN]
                } else {
                    &[0]
                };
                for &pf in flag_sets {
                    let mode = if pf == 0 {
                        ""
                    } else {
                        ", RTA_PACKET_COMMON_ORIGIN"
                    };
                    checks.check(
                        || format!("{scene}, {set}: 1000 x rta_trace_packet({n}{mode})"),
                        || {
                            (0..1000).all(|k| unsafe {
                                fill_packet_with(&mut packet, window(pool, k, n), pf);
                                ok(rta_trace_packet(ctx, &*packet, &mut *packet_hits))
                            })
                        },
                    );
                    checks.check(
                        || format!("{scene}, {set}: 1000 x rta_occluded_packet({n}{mode})"),
                        || {
                            (0..1000).all(|k| unsafe {
                                fill_packet_with(&mut packet, window(pool, k, n), pf);
                                ok(rta_occluded_packet(ctx, &*packet, packet_occ.as_mut_ptr()))
                            })
                        },
                    );
                }
            }
        }
        // Packets and batches in which no ray is traceable, each after an ordinary one, so
        // that whatever the ordinary calls set up must survive them. Such packets still reach
        // an object's packet traversal: with a lone instance the frame hands the packet over
        // as it is. (So does an occlusion packet in which the first instance of a top-level
        // leaf has blocked every ray, at the leaf's next instance.)
        for n in [8, 256] {
            checks.check(
                || format!("{scene}: 1000 x rta_trace_packet({n} untraceable rays)"),
                || {
                    (0..1000).all(|k| unsafe {
                        fill_packet_with(&mut packet, window(&sets[0].1, k, n), 0);
                        let ordinary = ok(rta_trace_packet(ctx, &*packet, &mut *packet_hits));
                        fill_packet_with(&mut packet, window(&dead, k, n), 0);
                        ordinary && ok(rta_trace_packet(ctx, &*packet, &mut *packet_hits))
                    })
                },
            );
            checks.check(
                || format!("{scene}: 1000 x rta_occluded_packet({n} untraceable rays)"),
                || {
                    (0..1000).all(|k| unsafe {
                        let out = packet_occ.as_mut_ptr();
                        fill_packet_with(&mut packet, window(&sets[0].1, k, n), 0);
                        let ordinary = ok(rta_occluded_packet(ctx, &*packet, out));
                        fill_packet_with(&mut packet, window(&dead, k, n), 0);
                        ordinary && ok(rta_occluded_packet(ctx, &*packet, out))
                    })
                },
            );
        }
        for flags in [0, RTA_TRACE_COHERENT] {
            let (n, mode) = (
                1000,
                if flags == 0 {
                    ""
                } else {
                    " RTA_TRACE_COHERENT"
                },
            );
            checks.check(
                || format!("{scene}: 100 x rta_trace({n} untraceable rays{mode})"),
                || {
                    (0..100).all(|k| unsafe {
                        let out = hits.as_mut_ptr();
                        let r = window(&sets[0].1, k, n);
                        let ordinary = ok(rta_trace(ctx, r.as_ptr(), out, n, flags));
                        let r = window(&dead, k, n);
                        ordinary && ok(rta_trace(ctx, r.as_ptr(), out, n, flags))
                    })
                },
            );
            checks.check(
                || format!("{scene}: 100 x rta_occluded({n} untraceable rays{mode})"),
                || {
                    (0..100).all(|k| unsafe {
                        let out = occ.as_mut_ptr();
                        let r = window(&sets[0].1, k, n);
                        let ordinary = ok(rta_occluded(ctx, r.as_ptr(), out, n, flags));
                        let r = window(&dead, k, n);
                        ordinary && ok(rta_occluded(ctx, r.as_ptr(), out, n, flags))
                    })
                },
            );
        }
    }

    rust_api(&mut checks);

    assert!(checks.cases > 300, "only {} cases", checks.cases);
    assert!(
        checks.failures.is_empty(),
        "{} of {} cases allocated:\n{}",
        checks.failures.len(),
        checks.cases,
        checks.failures.join("\n")
    );
}

/// The same scene through the Rust API: `Frame`'s single-ray, batch, coherent and packet calls.
fn rust_api(checks: &mut Checks) {
    let mut scene = Scene::new(2).unwrap();
    let add = |scene: &mut Scene, m: &MeshData| {
        scene
            .begin_object(rtanim::AccelKind::Bvh, rtanim::Motion::Static)
            .unwrap();
        scene.push_triangles(&m.vertices, &m.triangles).unwrap();
        scene.end_object().unwrap()
    };
    let (t, s) = (
        add(&mut scene, &torus_mesh()),
        add(&mut scene, &sphere_mesh()),
    );
    scene.instantiate(t).unwrap();
    scene
        .matrices()
        .translate(glam::Vec3::new(-2.0, 0.0, 0.5))
        .unwrap();
    scene.instantiate(s).unwrap();
    scene
        .matrices()
        .scale(glam::Vec3::new(1.5, 1.5, 1.5))
        .unwrap();
    scene.instantiate(s).unwrap();
    let frame = scene.end_frame().unwrap();
    assert_eq!(frame.instance_count(), 3);

    let sets: Vec<(&str, Vec<Ray>)> = ray_sets()
        .into_iter()
        .map(|(name, rays)| (name, rays.iter().map(Ray::from).collect()))
        .collect();
    let max = *BATCHES.iter().max().unwrap();
    let mut hits = vec![Hit::MISS; max];
    let mut occ = vec![false; max];
    let mut soa = PacketRays::new();
    let mut soa_hits: Box<PacketHits> = Box::new(unsafe { std::mem::zeroed() });
    // Call `k`'s window of a pool, as in `window`.
    let window = |pool: &[Ray], k: usize, n: usize| {
        let at = (k * 97) % (pool.len() - n + 1);
        at..at + n
    };

    // First calls.
    let r = &sets[1].1[..300];
    frame.intersect_coherent(r, &mut hits[..300]).unwrap();
    frame.occluded_coherent(r, &mut occ[..300]).unwrap();
    frame.intersect_packet(&r[..256], &mut hits[..256]).unwrap();
    frame.occluded_packet(&r[..256], &mut occ[..256]).unwrap();
    fill_soa(&mut soa, &r[..256]);
    frame.intersect_packet_soa(&soa, &mut soa_hits).unwrap();
    frame.occluded_packet_soa(&soa, &mut occ[..256]).unwrap();

    for (set, pool) in &sets {
        checks.check(
            || format!("Frame, {set}: 20000 x intersect and occluded"),
            || {
                for k in 0..20000 {
                    let r = &pool[k % pool.len()];
                    std::hint::black_box(frame.intersect(r));
                    std::hint::black_box(frame.occluded(r));
                }
                true
            },
        );
        for n in BATCHES {
            let calls = calls_for(n);
            type Batch<'a, T> = &'a dyn Fn(&[Ray], &mut [T]) -> rtanim::Result<()>;
            let hit_calls: [(&str, Batch<Hit>); 2] = [
                ("intersect_many", &|r, h| frame.intersect_many(r, h)),
                ("intersect_coherent", &|r, h| frame.intersect_coherent(r, h)),
            ];
            for (name, f) in hit_calls {
                checks.check(
                    || format!("Frame, {set}: {calls} x {name}({n})"),
                    || {
                        (0..calls).all(|k| {
                            let w = window(pool, k, n);
                            f(&pool[w], &mut hits[..n]).is_ok()
                        })
                    },
                );
            }
            let occ_calls: [(&str, Batch<bool>); 2] = [
                ("occluded_many", &|r, o| frame.occluded_many(r, o)),
                ("occluded_coherent", &|r, o| frame.occluded_coherent(r, o)),
            ];
            for (name, f) in occ_calls {
                checks.check(
                    || format!("Frame, {set}: {calls} x {name}({n})"),
                    || {
                        (0..calls).all(|k| {
                            let w = window(pool, k, n);
                            f(&pool[w], &mut occ[..n]).is_ok()
                        })
                    },
                );
            }
        }
        for n in PACKETS {
            checks.check(
                || format!("Frame, {set}: 1000 x intersect_packet({n}), occluded_packet({n})"),
                || {
                    (0..1000).all(|k| {
                        let w = window(pool, k, n);
                        frame
                            .intersect_packet(&pool[w.clone()], &mut hits[..n])
                            .is_ok()
                            && frame.occluded_packet(&pool[w], &mut occ[..n]).is_ok()
                    })
                },
            );
            checks.check(
                || {
                    format!(
                        "Frame, {set}: 1000 x intersect_packet_soa({n}), occluded_packet_soa({n})"
                    )
                },
                || {
                    (0..1000).all(|k| {
                        fill_soa(&mut soa, &pool[window(pool, k, n)]);
                        frame.intersect_packet_soa(&soa, &mut soa_hits).is_ok()
                            && frame.occluded_packet_soa(&soa, &mut occ[..n]).is_ok()
                    })
                },
            );
        }
    }
}
