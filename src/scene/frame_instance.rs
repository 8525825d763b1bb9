//! One instance as a committed frame holds it: its object, its transforms both ways and the
//! padded world box the top level is built over.

use std::sync::Arc;

use glam::{Affine3A, Mat3A};

use super::filter::HitFilter;
use super::object::ObjectGeom;
use crate::math::{Aabb, Ray, RayPre};
use crate::types::{InstanceId, ObjectId};

/// One instance as the frame sees it.
#[derive(Clone)]
pub(crate) struct FrameInstance {
    pub geom: Arc<ObjectGeom>,
    pub object_id: ObjectId,
    pub instance_id: InstanceId,
    pub to_object: Affine3A,
    /// Maps object-space normals to the normal of the world-space triangle: the inverse
    /// transpose, negated for mirroring transforms so that the orientation stays
    /// `(w1 - w0) x (w2 - w0)` of the transformed vertices.
    pub normal_to_world: Mat3A,
    /// The transform is the identity: rays enter the object unchanged (no transform and no
    /// second precomputation, in single rays and packets alike).
    pub identity: bool,
    /// Rays skip the instance when their mask shares no bit with it.
    pub mask: u32,
    /// The object's hit filter as of this frame's commit.
    pub filter: Option<Arc<dyn HitFilter>>,
    /// The instance's box in world space, padded (see `world_bounds`).
    pub world: Aabb,
}

impl FrameInstance {
    pub fn new(
        geom: Arc<ObjectGeom>,
        object_id: ObjectId,
        instance_id: InstanceId,
        to_world: Affine3A,
        mask: u32,
        filter: Option<Arc<dyn HitFilter>>,
    ) -> Self {
        let to_object = to_world.inverse();
        let mirror = to_world.matrix3.determinant().signum();
        let world = world_bounds(geom.bounds, &to_world);
        Self {
            world,
            geom,
            object_id,
            instance_id,
            to_object,
            normal_to_world: to_object.matrix3.transpose() * mirror,
            identity: to_world == Affine3A::IDENTITY,
            mask,
            filter,
        }
    }

    /// The ray precomputed in object space (`pre` is its world-space precomputation, which
    /// identity instances reuse). `None` when the transform overflows single precision (a
    /// huge origin through a huge matrix gives infinities, or NaN from their difference): the
    /// instance cannot be met by that ray in single precision.
    #[inline]
    pub(super) fn object_ray(&self, ray: &Ray, pre: &RayPre) -> Option<RayPre> {
        if self.identity {
            Some(*pre)
        } else {
            let o = ray.transformed(&self.to_object);
            o.is_traceable().then(|| RayPre::new(o.org, o.dir))
        }
    }
}

/// The world box of an object box placed by `to_world`, padded by a few ulps of its
/// coordinates: the transformed corners are rounded, and a box tighter than the object-space
/// test would cull rays that graze the instance at its corners.
fn world_bounds(object: Aabb, to_world: &Affine3A) -> Aabb {
    let b = object.transformed(to_world);
    let pad = b.min.abs().max(b.max.abs()) * (8.0 * f32::EPSILON);
    Aabb::new(b.min - pad, b.max + pad)
}
