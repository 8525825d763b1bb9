//! Public value types of the safe API.

use crate::math::Vec3;

pub type ObjectId = u32;
pub type InstanceId = u32;

/// The id no object or instance ever has (`RTA_INVALID_ID`).
pub const INVALID_ID: u32 = u32::MAX;

/// Which acceleration structure an object uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AccelKind {
    /// Let rtanim choose (currently the BVH).
    Auto = 0,
    Bvh = 1,
    KdTree = 2,
    Grid = 3,
}

/// How an object will move, which decides how its structure is updated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Motion {
    /// Never changes after `end_object`; vertex updates are rejected.
    Static = 0,
    /// Vertices move with fixed connectivity: the structure is refitted.
    Deformable = 1,
    /// Vertices change arbitrarily: the structure is rebuilt on every update.
    Dynamic = 2,
}

/// Result of tracing one ray. A miss has `instance_id == INVALID_ID` and `t == inf`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance in units of the ray direction as given.
    pub t: f32,
    /// Barycentrics: the hit point is `(1 - u - v) v0 + u v1 + v v2`.
    pub u: f32,
    pub v: f32,
    /// Unit geometric normal in world space, oriented as `(v1 - v0) x (v2 - v0)`.
    pub normal: Vec3,
    /// Triangle index within its object, in push order.
    pub prim_id: u32,
    pub object_id: ObjectId,
    pub instance_id: InstanceId,
}

impl Hit {
    pub const MISS: Hit = Hit {
        t: f32::INFINITY,
        u: 0.0,
        v: 0.0,
        normal: Vec3::ZERO,
        prim_id: INVALID_ID,
        object_id: INVALID_ID,
        instance_id: INVALID_ID,
    };

    pub fn is_hit(&self) -> bool {
        self.instance_id != INVALID_ID
    }
}
