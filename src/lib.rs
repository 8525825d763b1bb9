//! rtanim: an embeddable ray tracing engine for animated scenes.
//!
//! Layers, bottom up: `math` (boxes, transforms, rays on glam), `geometry` (meshes and the
//! watertight triangle test), `accel` (the engines behind one trait), `scene` (objects,
//! instances, immutable frames with a top-level BVH) and `ffi` (the C ABI, a thin validating
//! layer over the safe API re-exported here).

pub(crate) mod accel;
mod error;
#[doc(hidden)]
pub mod fault;
pub mod ffi;
pub mod geometry;
pub mod io;
pub mod math;
pub mod scene;
mod types;

pub use accel::PACKET_MAX;
pub use error::{Error, Result, Status};
pub use math::Ray;
pub use scene::{Frame, FrameSource, FrameStats, HitFilter, MatrixStack, Scene, Tracer};
pub use types::{
    AccelKind, BuildKind, GridOptions, Hit, InstanceId, Motion, ObjectId, PacketHits, PacketRays,
    UpdateKind, INVALID_ID,
};
