//! The matrix stack and instances.

use glam::Vec3;

use super::context::RtaContext;
use super::guard::{non_null, with_context};
use super::status::RtaStatus;
use super::types::{RtaInstanceId, RtaObjectId};
use crate::error::Result;
use crate::math::affine_from_rows;

/// Reads a 3x4 row-major matrix.
///
/// # Safety
/// `m` is NULL or points to 12 floats.
unsafe fn matrix(m: *const f32) -> Result<glam::Affine3A> {
    non_null(m, "matrix")?;
    // SAFETY: non-null, 12 floats per the contract; read unaligned to demand nothing.
    let rows: [f32; 12] = unsafe { (m as *const [f32; 12]).read_unaligned() };
    Ok(affine_from_rows(&rows))
}

/// Sets the current matrix to the identity.
///
/// # Safety
/// `ctx` is a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_load_identity(ctx: *mut RtaContext) -> RtaStatus {
    with_context(ctx, |c| {
        c.scene().matrices().load_identity();
        Ok(())
    })
}

/// Sets the current matrix to `m` (3x4, row-major; translation in m[3], m[7], m[11]).
///
/// # Safety
/// `ctx` is a live context; `m` points to 12 floats.
#[no_mangle]
pub unsafe extern "C" fn rta_load_matrix(ctx: *mut RtaContext, m: *const f32) -> RtaStatus {
    with_context(ctx, |c| {
        let m = unsafe { matrix(m)? };
        c.scene().matrices().load(m)
    })
}

/// Post-multiplies the current matrix by `m`: `current = current * m`.
///
/// # Safety
/// `ctx` is a live context; `m` points to 12 floats.
#[no_mangle]
pub unsafe extern "C" fn rta_mult_matrix(ctx: *mut RtaContext, m: *const f32) -> RtaStatus {
    with_context(ctx, |c| {
        let m = unsafe { matrix(m)? };
        c.scene().matrices().mult(m)
    })
}

/// Post-multiplies the current matrix by a translation.
///
/// # Safety
/// `ctx` is a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_translate(ctx: *mut RtaContext, x: f32, y: f32, z: f32) -> RtaStatus {
    with_context(ctx, |c| c.scene().matrices().translate(Vec3::new(x, y, z)))
}

/// Post-multiplies the current matrix by a rotation of `degrees` about the axis `(ax, ay, az)`.
///
/// # Safety
/// `ctx` is a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_rotate(
    ctx: *mut RtaContext,
    degrees: f32,
    ax: f32,
    ay: f32,
    az: f32,
) -> RtaStatus {
    with_context(ctx, |c| {
        c.scene().matrices().rotate(degrees, Vec3::new(ax, ay, az))
    })
}

/// Post-multiplies the current matrix by a (non-zero) scale.
///
/// # Safety
/// `ctx` is a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_scale(ctx: *mut RtaContext, x: f32, y: f32, z: f32) -> RtaStatus {
    with_context(ctx, |c| c.scene().matrices().scale(Vec3::new(x, y, z)))
}

/// Saves the current matrix on the stack.
///
/// # Safety
/// `ctx` is a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_push_matrix(ctx: *mut RtaContext) -> RtaStatus {
    with_context(ctx, |c| c.scene().matrices().push())
}

/// Restores the last saved matrix; fails on an empty stack.
///
/// # Safety
/// `ctx` is a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_pop_matrix(ctx: *mut RtaContext) -> RtaStatus {
    with_context(ctx, |c| c.scene().matrices().pop())
}

/// Places `object` with the current matrix, visible from the next frame on.
///
/// # Safety
/// `ctx` is a live context; `out_instance` is writable.
#[no_mangle]
pub unsafe extern "C" fn rta_instantiate(
    ctx: *mut RtaContext,
    object: RtaObjectId,
    out_instance: *mut RtaInstanceId,
) -> RtaStatus {
    with_context(ctx, |c| {
        non_null(out_instance, "out_instance")?;
        let id = c.scene().instantiate(object)?;
        // SAFETY: checked non-null; writable per the contract.
        unsafe { out_instance.write_unaligned(id) };
        Ok(())
    })
}

/// Replaces an instance's object-to-world matrix (3x4, row-major) from the next frame on.
///
/// # Safety
/// `ctx` is a live context; `m` points to 12 floats.
#[no_mangle]
pub unsafe extern "C" fn rta_set_transform(
    ctx: *mut RtaContext,
    instance: RtaInstanceId,
    m: *const f32,
) -> RtaStatus {
    with_context(ctx, |c| {
        let m = unsafe { matrix(m)? };
        c.scene().set_transform(instance, m)
    })
}

/// Sets an instance's 32-bit mask from the next frame on (all ones until set): rays traced
/// with a mask (`rta_trace_masked` and the other `_masked` calls) skip the instance when
/// `ray_mask & mask == 0`; rays traced without one have mask all ones, so a mask of 0 hides
/// the instance from every ray.
///
/// # Safety
/// `ctx` is a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_set_instance_mask(
    ctx: *mut RtaContext,
    instance: RtaInstanceId,
    mask: u32,
) -> RtaStatus {
    with_context(ctx, |c| c.scene().set_instance_mask(instance, mask))
}

/// Points an instance at another built object from the next frame on, keeping its transform
/// and mask: pose switching (prebuilt poses of an animated character, each its own object).
///
/// # Safety
/// `ctx` is a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_set_instance_object(
    ctx: *mut RtaContext,
    instance: RtaInstanceId,
    object: RtaObjectId,
) -> RtaStatus {
    with_context(ctx, |c| c.scene().set_instance_object(instance, object))
}

/// Removes an instance from the next frame on. Its id is never reused.
///
/// # Safety
/// `ctx` is a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_remove_instance(
    ctx: *mut RtaContext,
    instance: RtaInstanceId,
) -> RtaStatus {
    with_context(ctx, |c| c.scene().remove_instance(instance))
}
