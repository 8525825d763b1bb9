//! The Embree 3 side (feature `embree`): the same scenario replayed through the few rtc* calls
//! it needs, declared by hand below (Embree 3.13.5's ABI: RTC_MAX_INSTANCE_LEVEL_COUNT 1, no
//! RTC_MIN_WIDTH). Two levels like rtanim: one RTCScene per object holding its one triangle
//! geometry, and a top-level scene of instance geometries attached with geomID = the
//! scenario's instance key, committed every frame.
//!
//! - static objects: scene and geometry quality MEDIUM (Embree's default);
//! - deformable: RTC_SCENE_FLAG_DYNAMIC, scene LOW, geometry RTC_BUILD_QUALITY_REFIT: new
//!   positions are copied into the Embree-owned vertex buffer, rtcUpdateGeometryBuffer,
//!   rtcCommitGeometry and rtcCommitScene refit it;
//! - dynamic: RTC_SCENE_FLAG_DYNAMIC, scene and geometry LOW: rebuilt at every commit;
//! - top level: RTC_SCENE_FLAG_DYNAMIC, quality LOW, rebuilt per frame.
//!
//! Conventions: Embree reports hits in the closed interval [tnear, tfar] and rtanim in the open
//! one, a ray needs tnear >= 0 and tnear <= tfar, and rtcOccluded1 marks an occluded ray by
//! setting tfar to -inf. The MXCSR is left as the process starts (no flush-to-zero or
//! denormals-are-zero), for both engines, as bench/embree_vs_rtanim.c does, so that both
//! trace with the same floating-point mode; `info` reports it.

use std::ffi::{c_char, c_void, CStr};
use std::sync::{Mutex, OnceLock};

use glam::{Affine3A, Mat3, Vec3};
use rtanim::{Motion, Ray};

use super::pipeline::{PipeError, Pipeline, StructStats, TileSet};
use super::rays::{HitRec, MISS};
use super::scenario::{grow, Edit, InstKey, MotionClass, ObjKey};

type Device = *mut c_void;
type Scene = *mut c_void;
type Geometry = *mut c_void;

const INVALID: u32 = u32::MAX;
const QUALITY_LOW: u32 = 0;
const QUALITY_MEDIUM: u32 = 1;
const QUALITY_REFIT: u32 = 3;
const SCENE_FLAG_DYNAMIC: u32 = 1;
const GEOMETRY_TRIANGLE: u32 = 0;
const GEOMETRY_INSTANCE: u32 = 121;
const BUFFER_INDEX: u32 = 0;
const BUFFER_VERTEX: u32 = 1;
const FORMAT_UINT3: u32 = 0x5003;
const FORMAT_FLOAT3: u32 = 0x9003;
const FORMAT_FLOAT3X4_COLUMN_MAJOR: u32 = 0x9234;
const CONTEXT_COHERENT: u32 = 1;
const PROPERTY_VERSION: u32 = 0;
const PROPERTY_NATIVE_RAY16: u32 = 34;
const PROPERTY_TASKING: u32 = 128;

#[repr(C, align(16))]
#[derive(Clone, Copy)]
struct RTCRay {
    org: [f32; 3],
    tnear: f32,
    dir: [f32; 3],
    time: f32,
    tfar: f32,
    mask: u32,
    id: u32,
    flags: u32,
}

#[repr(C, align(16))]
#[derive(Clone, Copy)]
struct RTCHit {
    ng: [f32; 3],
    u: f32,
    v: f32,
    prim_id: u32,
    geom_id: u32,
    inst_id: [u32; 1],
}

#[repr(C)]
#[derive(Clone, Copy)]
struct RTCRayHit {
    ray: RTCRay,
    hit: RTCHit,
}

#[repr(C, align(64))]
struct RTCRay16 {
    org_x: [f32; 16],
    org_y: [f32; 16],
    org_z: [f32; 16],
    tnear: [f32; 16],
    dir_x: [f32; 16],
    dir_y: [f32; 16],
    dir_z: [f32; 16],
    time: [f32; 16],
    tfar: [f32; 16],
    mask: [u32; 16],
    id: [u32; 16],
    flags: [u32; 16],
}

#[repr(C, align(64))]
struct RTCHit16 {
    ng_x: [f32; 16],
    ng_y: [f32; 16],
    ng_z: [f32; 16],
    u: [f32; 16],
    v: [f32; 16],
    prim_id: [u32; 16],
    geom_id: [u32; 16],
    inst_id: [[u32; 16]; 1],
}

#[repr(C)]
struct RTCRayHit16 {
    ray: RTCRay16,
    hit: RTCHit16,
}

#[repr(C)]
struct RTCIntersectContext {
    flags: u32,
    filter: *const c_void,
    inst_id: [u32; 1],
}

// The layouts of rtcore_ray.h / rtcore_common.h.
const _: () = {
    assert!(std::mem::size_of::<RTCRay>() == 48);
    assert!(std::mem::size_of::<RTCHit>() == 32);
    assert!(std::mem::size_of::<RTCRayHit>() == 80);
    assert!(std::mem::size_of::<RTCRay16>() == 768);
    assert!(std::mem::size_of::<RTCHit16>() == 512);
    assert!(std::mem::size_of::<RTCIntersectContext>() == 24);
};

type ErrorFn = unsafe extern "C" fn(user: *mut c_void, code: u32, msg: *const c_char);

#[link(name = "embree3")]
extern "C" {
    fn rtcNewDevice(config: *const c_char) -> Device;
    fn rtcGetDeviceProperty(device: Device, prop: u32) -> isize;
    fn rtcGetDeviceError(device: Device) -> u32;
    fn rtcSetDeviceErrorFunction(device: Device, f: Option<ErrorFn>, user: *mut c_void);
    fn rtcNewScene(device: Device) -> Scene;
    fn rtcReleaseScene(scene: Scene);
    fn rtcSetSceneFlags(scene: Scene, flags: u32);
    fn rtcSetSceneBuildQuality(scene: Scene, quality: u32);
    fn rtcCommitScene(scene: Scene);
    fn rtcAttachGeometry(scene: Scene, geometry: Geometry) -> u32;
    fn rtcAttachGeometryByID(scene: Scene, geometry: Geometry, id: u32);
    fn rtcDetachGeometry(scene: Scene, id: u32);
    fn rtcNewGeometry(device: Device, kind: u32) -> Geometry;
    fn rtcReleaseGeometry(geometry: Geometry);
    fn rtcCommitGeometry(geometry: Geometry);
    fn rtcSetGeometryBuildQuality(geometry: Geometry, quality: u32);
    fn rtcSetNewGeometryBuffer(
        geometry: Geometry,
        kind: u32,
        slot: u32,
        format: u32,
        stride: usize,
        count: usize,
    ) -> *mut c_void;
    fn rtcUpdateGeometryBuffer(geometry: Geometry, kind: u32, slot: u32);
    fn rtcSetGeometryInstancedScene(geometry: Geometry, scene: Scene);
    fn rtcSetGeometryTransform(geometry: Geometry, step: u32, format: u32, xfm: *const c_void);
    fn rtcIntersect1(scene: Scene, ctx: *mut RTCIntersectContext, rayhit: *mut RTCRayHit);
    fn rtcOccluded1(scene: Scene, ctx: *mut RTCIntersectContext, ray: *mut RTCRay);
    fn rtcIntersect16(
        valid: *const i32,
        scene: Scene,
        ctx: *mut RTCIntersectContext,
        rayhit: *mut RTCRayHit16,
    );
}

/// Errors Embree reported through its callback since the last check.
static ERRORS: Mutex<Vec<String>> = Mutex::new(Vec::new());

unsafe extern "C" fn on_error(_user: *mut c_void, code: u32, msg: *const c_char) {
    let m = if msg.is_null() {
        String::from("(no message)")
    } else {
        // SAFETY: Embree passes a NUL-terminated message valid for the call.
        unsafe { CStr::from_ptr(msg) }
            .to_string_lossy()
            .into_owned()
    };
    if let Ok(mut e) = ERRORS.lock() {
        e.push(format!("Embree error {code}: {m}"));
    }
}

fn check() -> Result<(), PipeError> {
    let mut e = ERRORS
        .lock()
        .map_err(|_| PipeError::Failed("error log poisoned".into()))?;
    if e.is_empty() {
        Ok(())
    } else {
        Err(PipeError::Failed(std::mem::take(&mut *e).join("; ")))
    }
}

/// The device is made once per process, with 2 build threads like rtanim's scenes.
struct DeviceHandle(Device);
// SAFETY: an RTCDevice may be used from any thread (Embree's API is thread-safe for it).
unsafe impl Send for DeviceHandle {}
unsafe impl Sync for DeviceHandle {}

fn device() -> Result<Device, PipeError> {
    static DEV: OnceLock<Result<DeviceHandle, String>> = OnceLock::new();
    match DEV.get_or_init(|| {
        // SAFETY: a NUL-terminated config string; a null result is checked.
        let d = unsafe { rtcNewDevice(c"threads=2".as_ptr()) };
        if d.is_null() {
            // SAFETY: a null device asks for the error of the failed creation.
            return Err(format!("rtcNewDevice failed (error {})", unsafe {
                rtcGetDeviceError(std::ptr::null_mut())
            }));
        }
        // SAFETY: a live device and a callback with the declared signature.
        unsafe { rtcSetDeviceErrorFunction(d, Some(on_error), std::ptr::null_mut()) };
        Ok(DeviceHandle(d))
    }) {
        Ok(d) => Ok(d.0),
        Err(e) => Err(PipeError::Failed(e.clone())),
    }
}

fn mxcsr() -> Option<u32> {
    #[cfg(target_arch = "x86_64")]
    {
        let mut v: u32 = 0;
        // SAFETY: stmxcsr stores the 32-bit MXCSR to the given address.
        unsafe { std::arch::asm!("stmxcsr [{}]", in(reg) &mut v, options(nostack)) };
        Some(v)
    }
    #[cfg(not(target_arch = "x86_64"))]
    None
}

/// Version, packet and tasking properties, and the MXCSR mode, for the bench's header.
pub fn info() -> String {
    let d = match device() {
        Ok(d) => d,
        Err(e) => return format!("Embree unavailable: {e}"),
    };
    // SAFETY: property queries on a live device.
    let (v, n16, task) = unsafe {
        (
            rtcGetDeviceProperty(d, PROPERTY_VERSION),
            rtcGetDeviceProperty(d, PROPERTY_NATIVE_RAY16),
            rtcGetDeviceProperty(d, PROPERTY_TASKING),
        )
    };
    let task = match task {
        0 => "internal",
        1 => "TBB",
        2 => "PPL",
        _ => "?",
    };
    let fp = match mxcsr() {
        Some(m) => format!(
            "MXCSR {m:#06x} (flush-to-zero {}, denormals-are-zero {}; the same for both engines)",
            if m & 0x8000 != 0 { "on" } else { "off" },
            if m & 0x40 != 0 { "on" } else { "off" }
        ),
        None => String::new(),
    };
    format!(
        "Embree {}.{}.{} (native 16-wide packets: {}, tasking: {task}), device \"threads=2\"; {fp}",
        v / 10000,
        (v / 100) % 100,
        v % 100,
        if n16 != 0 { "yes" } else { "no" }
    )
}

struct Object {
    scene: Scene,
    geom: Geometry,
    vertices: *mut f32,
    vertex_count: usize,
    instances: Vec<InstKey>,
}

struct Instance {
    geom: Geometry,
    object: ObjKey,
    /// Object-space normals to world space (inverse transpose), for `finish_normals`.
    normal_to_world: Mat3,
}

pub struct EmbreePipe {
    device: Device,
    top: Scene,
    objects: Vec<Option<Object>>,
    instances: Vec<Option<Instance>>,
    dirty: Vec<ObjKey>,
    motion: MotionClass,
    packet: Box<RTCRayHit16>,
}

fn normal_matrix(m: &Affine3A) -> Mat3 {
    Mat3::from(m.matrix3).inverse().transpose()
}

impl EmbreePipe {
    pub fn new(motion: MotionClass) -> Result<Self, PipeError> {
        let device = device()?;
        // SAFETY: scene calls on a live device; the scene is released in Drop.
        let top = unsafe {
            let s = rtcNewScene(device);
            rtcSetSceneFlags(s, SCENE_FLAG_DYNAMIC);
            rtcSetSceneBuildQuality(s, QUALITY_LOW);
            s
        };
        check()?;
        // SAFETY: RTCRayHit16 is plain numbers; all zeros is a valid value.
        let packet: Box<RTCRayHit16> = unsafe { Box::new(std::mem::zeroed()) };
        Ok(Self {
            device,
            top,
            objects: Vec::new(),
            instances: Vec::new(),
            dirty: Vec::new(),
            motion,
            packet,
        })
    }

    fn add_object(
        &mut self,
        key: ObjKey,
        motion: Motion,
        mesh: &rtanim::io::MeshData,
    ) -> Result<(), PipeError> {
        let (flags, scene_q, geom_q) = match motion {
            Motion::Static => (0, QUALITY_MEDIUM, QUALITY_MEDIUM),
            Motion::Deformable => (SCENE_FLAG_DYNAMIC, QUALITY_LOW, QUALITY_REFIT),
            Motion::Dynamic => (SCENE_FLAG_DYNAMIC, QUALITY_LOW, QUALITY_LOW),
        };
        let nv = mesh.vertices.len();
        let nt = mesh.triangles.len();
        // SAFETY: Embree allocates both buffers (with the tail padding it needs) for exactly nv
        // vertices and nt triangles, which the copies fill; handles are kept and released later.
        let obj = unsafe {
            let scene = rtcNewScene(self.device);
            rtcSetSceneFlags(scene, flags);
            rtcSetSceneBuildQuality(scene, scene_q);
            let geom = rtcNewGeometry(self.device, GEOMETRY_TRIANGLE);
            rtcSetGeometryBuildQuality(geom, geom_q);
            let v =
                rtcSetNewGeometryBuffer(geom, BUFFER_VERTEX, 0, FORMAT_FLOAT3, 12, nv) as *mut f32;
            let i =
                rtcSetNewGeometryBuffer(geom, BUFFER_INDEX, 0, FORMAT_UINT3, 12, nt) as *mut u32;
            if v.is_null() || i.is_null() {
                check()?;
                return Err(PipeError::Failed(
                    "rtcSetNewGeometryBuffer returned null".into(),
                ));
            }
            std::ptr::copy_nonoverlapping(mesh.vertices.as_ptr() as *const f32, v, 3 * nv);
            std::ptr::copy_nonoverlapping(mesh.triangles.as_ptr() as *const u32, i, 3 * nt);
            rtcCommitGeometry(geom);
            rtcAttachGeometry(scene, geom);
            rtcCommitScene(scene);
            Object {
                scene,
                geom,
                vertices: v,
                vertex_count: nv,
                instances: Vec::new(),
            }
        };
        check()?;
        grow(&mut self.objects, key as usize);
        self.objects[key as usize] = Some(obj);
        Ok(())
    }

    fn object(&mut self, key: ObjKey) -> Result<&mut Object, PipeError> {
        self.objects
            .get_mut(key as usize)
            .and_then(Option::as_mut)
            .ok_or_else(|| PipeError::Failed(format!("unknown object key {key}")))
    }

    fn remove_instance(&mut self, key: InstKey) -> Result<(), PipeError> {
        let inst = self
            .instances
            .get_mut(key as usize)
            .and_then(Option::take)
            .ok_or_else(|| PipeError::Failed(format!("unknown instance key {key}")))?;
        // SAFETY: the instance is attached under `key` and its handle is ours to release.
        unsafe {
            rtcDetachGeometry(self.top, key);
            rtcReleaseGeometry(inst.geom);
        }
        if let Some(Some(o)) = self.objects.get_mut(inst.object as usize) {
            o.instances.retain(|&k| k != key);
        }
        Ok(())
    }

    fn context(coherent: bool) -> RTCIntersectContext {
        RTCIntersectContext {
            flags: if coherent { CONTEXT_COHERENT } else { 0 },
            filter: std::ptr::null(),
            inst_id: [INVALID],
        }
    }
}

fn ray1(r: &Ray) -> RTCRay {
    RTCRay {
        org: r.org.into(),
        tnear: r.tnear,
        dir: r.dir.into(),
        time: 0.0,
        tfar: r.tfar,
        mask: u32::MAX,
        id: 0,
        flags: 0,
    }
}

impl Pipeline for EmbreePipe {
    fn labels(&self) -> (String, String, String) {
        let build = match self.motion {
            MotionClass::Rigid => "medium",
            MotionClass::Deformable => "refit",
            MotionClass::Dynamic => "low",
        };
        ("embree".into(), build.into(), "-".into())
    }

    fn apply(&mut self, edits: &[Edit]) -> Result<(), PipeError> {
        for e in edits {
            match e {
                Edit::AddObject { key, motion, mesh } => self.add_object(*key, *motion, mesh)?,
                Edit::DeleteObject(k) => {
                    let insts = std::mem::take(&mut self.object(*k)?.instances);
                    for i in insts {
                        self.remove_instance(i)?;
                    }
                    let o = self.objects[*k as usize].take().expect("checked");
                    // SAFETY: no instance refers to the scene any more; both handles are ours.
                    unsafe {
                        rtcReleaseGeometry(o.geom);
                        rtcReleaseScene(o.scene);
                    }
                    self.dirty.retain(|d| d != k);
                }
                Edit::UpdateVertices(k, v) => {
                    let o = self.object(*k)?;
                    if v.len() != o.vertex_count {
                        return Err(PipeError::Failed(format!(
                            "object {k}: vertex count changed"
                        )));
                    }
                    // SAFETY: the buffer holds vertex_count vertices of 3 floats.
                    unsafe {
                        std::ptr::copy_nonoverlapping(
                            v.as_ptr() as *const f32,
                            o.vertices,
                            3 * v.len(),
                        );
                        rtcUpdateGeometryBuffer(o.geom, BUFFER_VERTEX, 0);
                        rtcCommitGeometry(o.geom);
                    }
                    if !self.dirty.contains(k) {
                        self.dirty.push(*k);
                    }
                }
                Edit::Instantiate {
                    key,
                    object,
                    transform,
                } => {
                    let device = self.device;
                    let top = self.top;
                    let o = self.object(*object)?;
                    let cols = transform.to_cols_array();
                    // SAFETY: a new instance geometry of a live object scene; 12 floats in
                    // column-major 3x4 order as FLOAT3X4_COLUMN_MAJOR expects.
                    let geom = unsafe {
                        let g = rtcNewGeometry(device, GEOMETRY_INSTANCE);
                        rtcSetGeometryInstancedScene(g, o.scene);
                        rtcSetGeometryTransform(
                            g,
                            0,
                            FORMAT_FLOAT3X4_COLUMN_MAJOR,
                            cols.as_ptr() as *const c_void,
                        );
                        rtcCommitGeometry(g);
                        rtcAttachGeometryByID(top, g, *key);
                        g
                    };
                    o.instances.push(*key);
                    grow(&mut self.instances, *key as usize);
                    self.instances[*key as usize] = Some(Instance {
                        geom,
                        object: *object,
                        normal_to_world: normal_matrix(transform),
                    });
                }
                Edit::SetTransform(k, m) => {
                    let inst = self
                        .instances
                        .get_mut(*k as usize)
                        .and_then(Option::as_mut)
                        .ok_or_else(|| PipeError::Failed(format!("unknown instance key {k}")))?;
                    let cols = m.to_cols_array();
                    // SAFETY: a live instance geometry and 12 floats.
                    unsafe {
                        rtcSetGeometryTransform(
                            inst.geom,
                            0,
                            FORMAT_FLOAT3X4_COLUMN_MAJOR,
                            cols.as_ptr() as *const c_void,
                        );
                        rtcCommitGeometry(inst.geom);
                    }
                    inst.normal_to_world = normal_matrix(m);
                }
                Edit::RemoveInstance(k) => self.remove_instance(*k)?,
            }
        }
        check()
    }

    fn commit(&mut self) -> Result<(), PipeError> {
        // Instanced scenes first, then their instances, then the top level.
        for k in std::mem::take(&mut self.dirty) {
            if let Some(Some(o)) = self.objects.get(k as usize) {
                // SAFETY: live handles.
                unsafe { rtcCommitScene(o.scene) };
                for &i in &o.instances {
                    if let Some(Some(inst)) = self.instances.get(i as usize) {
                        // SAFETY: a live instance geometry.
                        unsafe { rtcCommitGeometry(inst.geom) };
                    }
                }
            }
        }
        // SAFETY: the live top-level scene.
        unsafe { rtcCommitScene(self.top) };
        check()
    }

    fn intersect(&mut self, rays: &[Ray], out: &mut [HitRec]) {
        let coherent = rays
            .first()
            .zip(rays.last())
            .is_some_and(|(a, b)| a.org == b.org);
        let mut ctx = Self::context(coherent);
        for (r, o) in rays.iter().zip(out.iter_mut()) {
            let mut rh = RTCRayHit {
                ray: ray1(r),
                hit: RTCHit {
                    ng: [0.0; 3],
                    u: 0.0,
                    v: 0.0,
                    prim_id: INVALID,
                    geom_id: INVALID,
                    inst_id: [INVALID],
                },
            };
            // SAFETY: a committed scene, an initialised context and ray.
            unsafe { rtcIntersect1(self.top, &mut ctx, &mut rh) };
            *o = if rh.hit.geom_id != INVALID {
                HitRec {
                    t: rh.ray.tfar,
                    inst: rh.hit.inst_id[0],
                    prim: rh.hit.prim_id,
                    normal: Vec3::from(rh.hit.ng),
                }
            } else {
                HitRec::NONE
            };
        }
    }

    fn intersect_tiles(&mut self, rays: &[Ray], tiles: &TileSet, out: &mut [HitRec]) {
        let mut ctx = Self::context(true);
        let mut valid = Valid16([0; 16]);
        let p = &mut *self.packet;
        for tile in tiles.t4.iter() {
            for j in 0..16 {
                if let Some(&i) = tile.get(j) {
                    let r = &rays[i as usize];
                    (p.ray.org_x[j], p.ray.org_y[j], p.ray.org_z[j]) = (r.org.x, r.org.y, r.org.z);
                    (p.ray.dir_x[j], p.ray.dir_y[j], p.ray.dir_z[j]) = (r.dir.x, r.dir.y, r.dir.z);
                    p.ray.tnear[j] = r.tnear;
                    p.ray.tfar[j] = r.tfar;
                    valid.0[j] = -1;
                } else {
                    p.ray.tnear[j] = 0.0;
                    p.ray.tfar[j] = f32::NEG_INFINITY;
                    valid.0[j] = 0;
                }
                p.ray.time[j] = 0.0;
                p.ray.mask[j] = u32::MAX;
                p.ray.id[j] = j as u32;
                p.ray.flags[j] = 0;
                p.hit.geom_id[j] = INVALID;
                p.hit.prim_id[j] = INVALID;
                p.hit.inst_id[0][j] = INVALID;
            }
            // SAFETY: a 64-byte aligned valid mask and packet, a committed scene.
            unsafe { rtcIntersect16(valid.0.as_ptr(), self.top, &mut ctx, p) };
            for (j, &i) in tile.iter().enumerate() {
                out[i as usize] = if p.hit.geom_id[j] != INVALID {
                    HitRec {
                        t: p.ray.tfar[j],
                        inst: p.hit.inst_id[0][j],
                        prim: p.hit.prim_id[j],
                        normal: Vec3::new(p.hit.ng_x[j], p.hit.ng_y[j], p.hit.ng_z[j]),
                    }
                } else {
                    HitRec::NONE
                };
            }
        }
    }

    fn occluded(&mut self, rays: &[Ray], out: &mut [bool]) {
        let mut ctx = Self::context(false);
        for (r, o) in rays.iter().zip(out.iter_mut()) {
            let mut ray = ray1(r);
            // SAFETY: a committed scene, an initialised context and ray.
            unsafe { rtcOccluded1(self.top, &mut ctx, &mut ray) };
            *o = ray.tfar == f32::NEG_INFINITY;
        }
    }

    fn finish_normals(&self, hits: &mut [HitRec]) {
        // Embree's Ng is unnormalised and in the instanced object's space.
        for h in hits.iter_mut().filter(|h| h.inst != MISS) {
            if let Some(Some(i)) = self.instances.get(h.inst as usize) {
                h.normal = (i.normal_to_world * h.normal).normalize_or_zero();
            }
        }
    }

    fn stats(&self) -> Option<StructStats> {
        None
    }
}

#[repr(C, align(64))]
struct Valid16([i32; 16]);

impl Drop for EmbreePipe {
    fn drop(&mut self) {
        // SAFETY: every handle is ours and released once.
        unsafe {
            for i in self.instances.iter_mut().filter_map(Option::take) {
                rtcReleaseGeometry(i.geom);
            }
            for o in self.objects.iter_mut().filter_map(Option::take) {
                rtcReleaseGeometry(o.geom);
                rtcReleaseScene(o.scene);
            }
            rtcReleaseScene(self.top);
        }
        let _ = check();
    }
}
