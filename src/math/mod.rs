//! Vector math on glam: axis-aligned boxes, affine transforms and rays.

mod aabb;
mod affine;
mod ray;

pub use aabb::Aabb;
pub use affine::{affine_from_rows, affine_to_rows, validate_affine, AffineError};
pub use glam::{Affine3A, Mat3, Vec3, Vec3A};
#[cfg(test)]
pub(crate) use ray::COMPONENTS;
pub use ray::{Ray, RayPre};
pub(crate) use ray::{MAX_DIRECTION, MIN_DIRECTION, PERM, TINY};
