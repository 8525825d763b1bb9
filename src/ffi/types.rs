//! C-visible value types and constants.

use crate::accel::PACKET_MAX;
use crate::error::{Error, Result};
use crate::types::{AccelKind, BuildKind, Hit, Motion, UpdateKind, INVALID_ID};
use crate::Ray;

pub type RtaObjectId = u32;
pub type RtaInstanceId = u32;

/// The id no object or instance has; reported in hits that miss.
pub const RTA_INVALID_ID: u32 = u32::MAX;
const _: () = assert!(RTA_INVALID_ID == INVALID_ID);
/// Largest number of rays in an `RtaPacket`.
pub const RTA_PACKET_MAX: usize = 256;
const _: () = assert!(RTA_PACKET_MAX == PACKET_MAX);
/// Hint for `rta_trace` / `rta_occluded`: the rays are coherent (neighbouring pixels, say), so
/// the library groups them into packets of neighbouring directions (any order will do; each
/// batch of 4096 rays is sorted by direction) and traces those with the packet traversal.
/// Results are those of single rays, except which triangle wins an exact tie.
pub const RTA_TRACE_COHERENT: u32 = 1;
/// Flag of `RtaPacket.flags`, accepted and ignored: the packet traversal finds out itself,
/// exactly, whether the rays share one origin (and then translates each leaf's vertices once
/// for the packet), so a wrong hint can never change a result.
pub const RTA_PACKET_COMMON_ORIGIN: u32 = 1;

/// Acceleration structure of an object (`RTA_ACCEL_*`). Passed as a plain integer so that any
/// value a C caller sends is defined behaviour; unknown values are rejected.
pub type RtaAccel = u32;
pub const RTA_ACCEL_AUTO: RtaAccel = 0;
pub const RTA_ACCEL_BVH: RtaAccel = 1;
pub const RTA_ACCEL_KDTREE: RtaAccel = 2;
pub const RTA_ACCEL_GRID: RtaAccel = 3;

/// Expected motion of an object (`RTA_MOTION_*`), as an integer for the same reason.
pub type RtaMotion = u32;
pub const RTA_MOTION_STATIC: RtaMotion = 0;
pub const RTA_MOTION_DEFORMABLE: RtaMotion = 1;
pub const RTA_MOTION_DYNAMIC: RtaMotion = 2;

/// How an object's structure is built (`RTA_BUILD_*`). Each engine supports its own builders
/// (`rta_object_set_build` rejects the others): 1-15 are the BVH's, 16-31 the kd-tree's,
/// 32-47 are kept for the grid's.
pub type RtaBuild = u32;
pub const RTA_BUILD_DEFAULT: RtaBuild = 0;
pub const RTA_BUILD_SWEEP_SAH: RtaBuild = 1;
pub const RTA_BUILD_BINNED_SAH: RtaBuild = 2;
pub const RTA_BUILD_SPATIAL_MEDIAN: RtaBuild = 3;
pub const RTA_BUILD_MORTON: RtaBuild = 4;
/// kd-tree: the exact SAH with perfect splits (Wald and Havran 2006), the kd-tree's default
/// for static objects.
pub const RTA_BUILD_KD_EXACT_SAH: RtaBuild = 16;
/// kd-tree: binned SAH with perfect splits (Popov et al. 2006), the kd-tree's default for
/// deformable and dynamic objects, which it rebuilds whenever they change.
pub const RTA_BUILD_KD_BINNED_SAH: RtaBuild = 18;
/// Uniform grid: each triangle in every cell its bounding box overlaps (Ize et al. 2006),
/// the fastest rebuild; the grid's default for deformable and dynamic objects.
pub const RTA_BUILD_GRID_BOUNDS: RtaBuild = 32;
/// Uniform grid: each triangle only in the cells it overlaps (a triangle-box test), fewer
/// tests per ray for a slower build; the grid's default for static objects.
pub const RTA_BUILD_GRID_OVERLAP: RtaBuild = 33;

/// Traversal options of a grid object (`rta_object_set_grid_options`), or-ed together.
pub type RtaGridFlags = u32;
/// Cross empty blocks of 4x4x4 cells in one step (macrocells).
pub const RTA_GRID_MACROCELLS: RtaGridFlags = 1;
/// Test a triangle that lies in several cells once per ray (mailboxing).
pub const RTA_GRID_MAILBOX: RtaGridFlags = 2;
/// What a grid object uses until told otherwise: both.
pub const RTA_GRID_DEFAULT: RtaGridFlags = RTA_GRID_MACROCELLS | RTA_GRID_MAILBOX;

/// How an object's structure follows `rta_update_vertices` (`RTA_UPDATE_*`).
pub type RtaUpdate = u32;
pub const RTA_UPDATE_DEFAULT: RtaUpdate = 0;
pub const RTA_UPDATE_REFIT: RtaUpdate = 1;
pub const RTA_UPDATE_REBUILD: RtaUpdate = 2;
pub const RTA_UPDATE_REFIT_OR_REBUILD: RtaUpdate = 3;
pub const RTA_UPDATE_ASYNC_REBUILD: RtaUpdate = 4;

pub(crate) fn build_from_c(v: RtaBuild) -> Result<BuildKind> {
    match v {
        RTA_BUILD_DEFAULT => Ok(BuildKind::Default),
        RTA_BUILD_SWEEP_SAH => Ok(BuildKind::SweepSah),
        RTA_BUILD_BINNED_SAH => Ok(BuildKind::BinnedSah),
        RTA_BUILD_SPATIAL_MEDIAN => Ok(BuildKind::SpatialMedian),
        RTA_BUILD_MORTON => Ok(BuildKind::Morton),
        RTA_BUILD_KD_EXACT_SAH => Ok(BuildKind::KdExactSah),
        RTA_BUILD_KD_BINNED_SAH => Ok(BuildKind::KdBinnedSah),
        RTA_BUILD_GRID_BOUNDS => Ok(BuildKind::GridBounds),
        RTA_BUILD_GRID_OVERLAP => Ok(BuildKind::GridOverlap),
        _ => Err(Error::invalid_argument(format!(
            "{v} is not an RtaBuild value"
        ))),
    }
}

pub(crate) fn update_from_c(v: RtaUpdate) -> Result<UpdateKind> {
    match v {
        RTA_UPDATE_DEFAULT => Ok(UpdateKind::Default),
        RTA_UPDATE_REFIT => Ok(UpdateKind::Refit),
        RTA_UPDATE_REBUILD => Ok(UpdateKind::Rebuild),
        RTA_UPDATE_REFIT_OR_REBUILD => Ok(UpdateKind::RefitOrRebuild),
        RTA_UPDATE_ASYNC_REBUILD => Ok(UpdateKind::AsyncRebuild),
        _ => Err(Error::invalid_argument(format!(
            "{v} is not an RtaUpdate value"
        ))),
    }
}

/// Settings and figures of an object's structure (`rta_object_stats`). `accel`, `build` and
/// `update` are the ones in force (what `RTA_ACCEL_AUTO` chose, the engine's default builder
/// for `RTA_BUILD_DEFAULT`, the motion's update for `RTA_UPDATE_DEFAULT`; `RTA_UPDATE_DEFAULT`
/// for static objects, which are never updated).
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RtaObjectStats {
    pub accel: RtaAccel,
    pub build: RtaBuild,
    pub update: RtaUpdate,
    pub triangles: u32,
    /// Time of the last build or update of the structure.
    pub last_update_ms: f64,
    /// SAH cost now, and right after the last (re)build, under the shared cost model.
    pub sah_cost: f32,
    pub sah_cost_at_build: f32,
    /// Heap bytes of the structure and the object's mesh.
    pub memory_bytes: u64,
}

/// What the last `rta_end_frame` did (`rta_frame_stats`).
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RtaFrameStats {
    /// The frame's number: 0 before the first commit, then 1, 2, ... per `rta_end_frame`.
    pub frame: u64,
    /// Milliseconds spent updating objects (refits, rebuilds), collecting the instances and
    /// building the top level, and in the whole commit.
    pub update_ms: f64,
    pub top_level_ms: f64,
    pub commit_ms: f64,
    /// Live objects, and what the commit did with them: first built since the previous
    /// commit (`rta_end_object`), rebuilt, refitted, given a finished asynchronous rebuild, or
    /// left alone.
    pub objects: u32,
    pub built: u32,
    pub rebuilt: u32,
    pub refitted: u32,
    pub swapped: u32,
    pub unchanged: u32,
    /// Instances in the frame (those of empty objects left out), and the triangles they show
    /// (an object's triangles once per instance).
    pub instances: u64,
    pub triangles: u64,
    /// Heap bytes of every object's structure and mesh and of the frame's top level.
    pub memory_bytes: u64,
}

pub(crate) fn accel_from_c(v: RtaAccel) -> Result<AccelKind> {
    match v {
        RTA_ACCEL_AUTO => Ok(AccelKind::Auto),
        RTA_ACCEL_BVH => Ok(AccelKind::Bvh),
        RTA_ACCEL_KDTREE => Ok(AccelKind::KdTree),
        RTA_ACCEL_GRID => Ok(AccelKind::Grid),
        _ => Err(Error::invalid_argument(format!(
            "{v} is not an RtaAccel value"
        ))),
    }
}

pub(crate) fn motion_from_c(v: RtaMotion) -> Result<Motion> {
    match v {
        RTA_MOTION_STATIC => Ok(Motion::Static),
        RTA_MOTION_DEFORMABLE => Ok(Motion::Deformable),
        RTA_MOTION_DYNAMIC => Ok(Motion::Dynamic),
        _ => Err(Error::invalid_argument(format!(
            "{v} is not an RtaMotion value"
        ))),
    }
}

/// One ray; hits are reported for `tnear < t < tfar`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RtaRay {
    pub org_x: f32,
    pub org_y: f32,
    pub org_z: f32,
    pub tnear: f32,
    pub dir_x: f32,
    pub dir_y: f32,
    pub dir_z: f32,
    pub tfar: f32,
}

impl From<&RtaRay> for Ray {
    fn from(r: &RtaRay) -> Ray {
        Ray {
            org: glam::Vec3::new(r.org_x, r.org_y, r.org_z),
            dir: glam::Vec3::new(r.dir_x, r.dir_y, r.dir_z),
            tnear: r.tnear,
            tfar: r.tfar,
        }
    }
}

impl From<&Ray> for RtaRay {
    fn from(r: &Ray) -> RtaRay {
        RtaRay {
            org_x: r.org.x,
            org_y: r.org.y,
            org_z: r.org.z,
            tnear: r.tnear,
            dir_x: r.dir.x,
            dir_y: r.dir.y,
            dir_z: r.dir.z,
            tfar: r.tfar,
        }
    }
}

/// Result for one ray. A miss has `t = INFINITY` and all ids `RTA_INVALID_ID`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RtaHit {
    pub t: f32,
    pub u: f32,
    pub v: f32,
    pub ng_x: f32,
    pub ng_y: f32,
    pub ng_z: f32,
    pub prim_id: u32,
    pub object_id: u32,
    pub instance_id: u32,
}

impl From<&Hit> for RtaHit {
    fn from(h: &Hit) -> RtaHit {
        RtaHit {
            t: h.t,
            u: h.u,
            v: h.v,
            ng_x: h.normal.x,
            ng_y: h.normal.y,
            ng_z: h.normal.z,
            prim_id: h.prim_id,
            object_id: h.object_id,
            instance_id: h.instance_id,
        }
    }
}

/// Up to `RTA_PACKET_MAX` rays, structure of arrays. `count` is 1..=RTA_PACKET_MAX; only the
/// first `count` entries are read. No alignment beyond `float`'s is required.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct RtaPacket {
    pub count: u32,
    pub flags: u32,
    pub org_x: [f32; RTA_PACKET_MAX],
    pub org_y: [f32; RTA_PACKET_MAX],
    pub org_z: [f32; RTA_PACKET_MAX],
    pub dir_x: [f32; RTA_PACKET_MAX],
    pub dir_y: [f32; RTA_PACKET_MAX],
    pub dir_z: [f32; RTA_PACKET_MAX],
    pub tnear: [f32; RTA_PACKET_MAX],
    pub tfar: [f32; RTA_PACKET_MAX],
}

/// Results for a packet, structure of arrays; only the first `count` entries are written.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct RtaPacketHit {
    pub t: [f32; RTA_PACKET_MAX],
    pub u: [f32; RTA_PACKET_MAX],
    pub v: [f32; RTA_PACKET_MAX],
    pub ng_x: [f32; RTA_PACKET_MAX],
    pub ng_y: [f32; RTA_PACKET_MAX],
    pub ng_z: [f32; RTA_PACKET_MAX],
    pub prim_id: [u32; RTA_PACKET_MAX],
    pub object_id: [u32; RTA_PACKET_MAX],
    pub instance_id: [u32; RTA_PACKET_MAX],
}
