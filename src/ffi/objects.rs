//! Object definition and update: `rta_begin_object` ... `rta_end_object`, vertex updates.

use super::context::RtaContext;
use super::guard::{c_slice, non_null, with_context};
use super::status::RtaStatus;
use super::types::{
    accel_from_c, build_from_c, motion_from_c, update_from_c, RtaAccel, RtaBuild, RtaGridFlags,
    RtaMotion, RtaObjectId, RtaObjectStats, RtaUpdate, RTA_GRID_DEFAULT, RTA_GRID_MACROCELLS,
    RTA_GRID_MAILBOX,
};
use crate::error::{Error, Result};

/// Vertices as `[f32; 3]` from a C array of `3 * vertex_count` floats.
///
/// # Safety
/// `xyz` is NULL or points to `3 * vertex_count` floats.
unsafe fn vertices<'a>(xyz: *const f32, vertex_count: u32) -> Result<&'a [[f32; 3]]> {
    // SAFETY: `[f32; 3]` has the layout and alignment of three floats.
    unsafe { c_slice(xyz as *const [f32; 3], vertex_count as usize, "xyz") }
}

/// Vertices and triangles as read from C.
type MeshArrays<'a> = (&'a [[f32; 3]], &'a [[u32; 3]]);

/// A mesh from C arrays: `3 * vertex_count` floats and `3 * triangle_count` indices.
///
/// # Safety
/// Each pointer is NULL or points to its count of elements.
unsafe fn mesh<'a>(
    xyz: *const f32,
    vertex_count: u32,
    indices: *const u32,
    triangle_count: u32,
) -> Result<MeshArrays<'a>> {
    // SAFETY: passed on; vertices are checked first, as always.
    let v = unsafe { vertices(xyz, vertex_count)? };
    // SAFETY: `[u32; 3]` has the layout and alignment of three indices.
    let t = unsafe {
        c_slice(
            indices as *const [u32; 3],
            triangle_count as usize,
            "indices",
        )?
    };
    Ok((v, t))
}

/// Opens a new object using the given structure and motion; its id is written to `out_object`.
///
/// # Safety
/// `ctx` is a live context; `out_object` is writable (NULL is rejected).
#[no_mangle]
pub unsafe extern "C" fn rta_begin_object(
    ctx: *mut RtaContext,
    accel: RtaAccel,
    motion: RtaMotion,
    out_object: *mut RtaObjectId,
) -> RtaStatus {
    with_context(ctx, |c| {
        non_null(out_object, "out_object")?;
        let (accel, motion) = (accel_from_c(accel)?, motion_from_c(motion)?);
        let id = c.scene().begin_object(accel, motion)?;
        // SAFETY: checked non-null; writable per the contract.
        unsafe { out_object.write_unaligned(id) };
        Ok(())
    })
}

/// Appends `triangle_count` triangles (3 indices each, into this call's `vertex_count`
/// vertices of 3 floats each) to the open object. Triangles are numbered in push order.
///
/// # Safety
/// `ctx` is a live context; the arrays hold the given counts (or are NULL with count 0).
#[no_mangle]
pub unsafe extern "C" fn rta_push_triangles(
    ctx: *mut RtaContext,
    xyz: *const f32,
    vertex_count: u32,
    indices: *const u32,
    triangle_count: u32,
) -> RtaStatus {
    with_context(ctx, |c| {
        // SAFETY: the arrays' sizes are the caller's contract.
        let (v, t) = unsafe { mesh(xyz, vertex_count, indices, triangle_count)? };
        c.scene().push_triangles(v, t)
    })
}

/// Gives a dynamic object a new mesh from the next frame on: `triangle_count` triangles (3
/// indices each, into `vertex_count` vertices of 3 floats each), numbered as given and built
/// at the next `rta_end_frame` with the object's builder (a topology change). Validated as
/// `rta_push_triangles`; objects created with another motion refuse it
/// (`RTA_ERROR_INVALID_OPERATION`). Until that commit, `rta_update_vertices` takes the new
/// mesh's vertex count and moves its vertices.
///
/// # Safety
/// `ctx` is a live context; the arrays hold the given counts (or are NULL with count 0).
#[no_mangle]
pub unsafe extern "C" fn rta_replace_triangles(
    ctx: *mut RtaContext,
    object: RtaObjectId,
    xyz: *const f32,
    vertex_count: u32,
    indices: *const u32,
    triangle_count: u32,
) -> RtaStatus {
    with_context(ctx, |c| {
        // SAFETY: the arrays' sizes are the caller's contract.
        let (v, t) = unsafe { mesh(xyz, vertex_count, indices, triangle_count)? };
        c.scene().replace_triangles(object, v, t)
    })
}

/// Closes the open object and builds its acceleration structure on the context's threads.
///
/// # Safety
/// `ctx` is a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_end_object(ctx: *mut RtaContext) -> RtaStatus {
    with_context(ctx, |c| c.scene().end_object().map(|_| ()))
}

/// Gives a deformable or dynamic object new positions for all its vertices (in push order),
/// applied at the next `rta_end_frame`.
///
/// # Safety
/// `ctx` is a live context; `xyz` holds `3 * vertex_count` floats.
#[no_mangle]
pub unsafe extern "C" fn rta_update_vertices(
    ctx: *mut RtaContext,
    object: RtaObjectId,
    xyz: *const f32,
    vertex_count: u32,
) -> RtaStatus {
    with_context(ctx, |c| {
        let mut scene = c.scene();
        // Check the id first, so an unknown object is reported as such, not as a NULL array.
        scene.object_vertex_count(object)?;
        // SAFETY: the array's size is the caller's contract.
        let v = unsafe { vertices(xyz, vertex_count)? };
        scene.update_vertices(object, v)
    })
}

/// Deletes an object and all its instances from the next frame on. Its id is never reused.
///
/// # Safety
/// `ctx` is a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_delete_object(ctx: *mut RtaContext, object: RtaObjectId) -> RtaStatus {
    with_context(ctx, |c| c.scene().delete_object(object))
}

/// Chooses how an object's structure is built. For an open object it applies at
/// `rta_end_object`; for a built one at the next `rta_end_frame`, which rebuilds it. A builder
/// the object's engine does not have fails with `RTA_ERROR_INVALID_ARGUMENT`, naming the
/// engine's builders.
///
/// # Safety
/// `ctx` is a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_object_set_build(
    ctx: *mut RtaContext,
    object: RtaObjectId,
    build: RtaBuild,
) -> RtaStatus {
    with_context(ctx, |c| c.scene().set_build(object, build_from_c(build)?))
}

/// Chooses how a built object's structure follows `rta_update_vertices` from now on. An update
/// the object's engine does not support, or any but `RTA_UPDATE_DEFAULT` for a static object,
/// fails with `RTA_ERROR_INVALID_ARGUMENT` and changes nothing.
///
/// # Safety
/// `ctx` is a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_object_set_update(
    ctx: *mut RtaContext,
    object: RtaObjectId,
    update: RtaUpdate,
) -> RtaStatus {
    with_context(ctx, |c| {
        c.scene().set_update(object, update_from_c(update)?)
    })
}

/// Sets the factor (>= 1, default 1.5) by which the SAH cost may grow over its value at the
/// last build before `RTA_UPDATE_REFIT_OR_REBUILD` rebuilds.
///
/// # Safety
/// `ctx` is a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_object_set_rebuild_threshold(
    ctx: *mut RtaContext,
    object: RtaObjectId,
    factor: f32,
) -> RtaStatus {
    with_context(ctx, |c| c.scene().set_rebuild_threshold(object, factor))
}

/// Settings and figures of a built object's structure, as of its last build or update.
///
/// # Safety
/// `ctx` is a live context; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn rta_object_stats(
    ctx: *const RtaContext,
    object: RtaObjectId,
    out: *mut RtaObjectStats,
) -> RtaStatus {
    with_context(ctx, |c| {
        non_null(out, "out")?;
        let s = c.scene().object_stats(object)?;
        let stats = RtaObjectStats {
            accel: s.accel as u32,
            build: s.build as u32,
            update: s.update as u32,
            triangles: s.triangles as u32,
            last_update_ms: s.last_update_ms,
            sah_cost: s.sah_cost,
            sah_cost_at_build: s.sah_cost_at_build,
            memory_bytes: s.memory_bytes,
        };
        // SAFETY: checked non-null; writable per the contract.
        unsafe { out.write_unaligned(stats) };
        Ok(())
    })
}

/// Builds an object lazily (`lazy` = 1) or at once (0, the default). A lazy kd-tree builds the
/// top of its tree when the object is built and the subtree of each of its cells (a few
/// hundred to a few thousand triangles) the first time a ray reaches that cell, on the
/// tracing thread; other rays reaching the cell meanwhile wait for that build only, and
/// results are those of an eager build. Engines that always build at once (the BVH) refuse
/// 1 with `RTA_ERROR_INVALID_ARGUMENT`. For an open object it applies at `rta_end_object`;
/// for a built one at the next `rta_end_frame`, which rebuilds it.
///
/// # Safety
/// `ctx` is a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_object_set_lazy_build(
    ctx: *mut RtaContext,
    object: RtaObjectId,
    lazy: u32,
) -> RtaStatus {
    with_context(ctx, |c| {
        if lazy > 1 {
            return Err(Error::invalid_argument(format!(
                "lazy is {lazy}; it must be 0 or 1"
            )));
        }
        c.scene().set_lazy_build(object, lazy == 1)
    })
}

/// Sets a grid object's density, `cells_per_triangle` (0 for the default of 2; otherwise a
/// positive finite number: more cells mean fewer triangles per cell and more steps per ray),
/// and its traversal options, `flags` from `RTA_GRID_*` (`RTA_GRID_DEFAULT` for both; 0 turns
/// macrocells and mailboxing off, for comparison). Objects of other engines refuse it with
/// `RTA_ERROR_INVALID_ARGUMENT`, as do unknown flags and a negative, infinite or NaN density.
/// For an open object it applies at `rta_end_object`; for a built one at the next
/// `rta_end_frame`, which rebuilds it.
///
/// # Safety
/// `ctx` is a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_object_set_grid_options(
    ctx: *mut RtaContext,
    object: RtaObjectId,
    cells_per_triangle: f32,
    flags: RtaGridFlags,
) -> RtaStatus {
    with_context(ctx, |c| {
        if flags & !RTA_GRID_DEFAULT != 0 {
            return Err(Error::invalid_argument(format!(
                "flags has unknown bits 0x{:x}",
                flags & !RTA_GRID_DEFAULT
            )));
        }
        let options = crate::types::GridOptions {
            cells_per_triangle,
            macrocells: flags & RTA_GRID_MACROCELLS != 0,
            mailbox: flags & RTA_GRID_MAILBOX != 0,
        };
        c.scene().set_grid_options(object, options)
    })
}

/// How much of a built object's structure has been built so far: nodes, and triangle
/// references (a triangle counts once per leaf holding it). For a lazy build they grow as
/// rays reach new cells; otherwise they are fixed when the object is built. Both outputs
/// must be writable. `RtaObjectStats` cannot hold these without changing its size.
///
/// # Safety
/// `ctx` is a live context; `nodes` and `triangle_refs` are writable.
#[no_mangle]
pub unsafe extern "C" fn rta_object_built_so_far(
    ctx: *const RtaContext,
    object: RtaObjectId,
    nodes: *mut u64,
    triangle_refs: *mut u64,
) -> RtaStatus {
    with_context(ctx, |c| {
        non_null(nodes, "nodes")?;
        non_null(triangle_refs, "triangle_refs")?;
        let s = c.scene().object_stats(object)?;
        // SAFETY: checked non-null; writable per the contract.
        unsafe {
            nodes.write_unaligned(s.nodes_built);
            triangle_refs.write_unaligned(s.triangle_refs_built);
        }
        Ok(())
    })
}

/// How many of a built object's asynchronous rebuilds failed in the background (out of memory,
/// or an internal error) since it was built, counted by the commits that found them (each also
/// returned `RTA_OK` with a description in `rta_last_error`). The object kept refitting its
/// previous tree each time. `RtaObjectStats` cannot hold this without changing its size.
///
/// # Safety
/// `ctx` is a live context; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn rta_object_background_failures(
    ctx: *const RtaContext,
    object: RtaObjectId,
    out: *mut u64,
) -> RtaStatus {
    with_context(ctx, |c| {
        non_null(out, "out")?;
        let n = c.scene().object_stats(object)?.background_failures;
        // SAFETY: checked non-null; writable per the contract.
        unsafe { out.write_unaligned(n) };
        Ok(())
    })
}
