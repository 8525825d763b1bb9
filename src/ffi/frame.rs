//! Committing frames and tracing. Tracing calls never take the scene lock: they load the last
//! committed frame once and trace all their rays against it.

use std::cell::RefCell;
use std::ptr::{addr_of, addr_of_mut};

use super::context::RtaContext;
use super::guard::{c_slice, c_slice_mut, check_array, check_disjoint, non_null, with_context};
use super::status::RtaStatus;
use super::types::{
    RtaFrameStats, RtaHit, RtaPacket, RtaPacketHit, RtaRay, RTA_PACKET_COMMON_ORIGIN,
    RTA_PACKET_MAX, RTA_TRACE_COHERENT,
};
use crate::error::{Error, Result, Status};
use crate::{PacketHits, PacketRays, Ray};

/// Commits the edits made since the last frame: applies vertex updates, builds the top level
/// and makes the new frame the one tracing calls see. Frames being traced stay valid. A failure
/// changes nothing: the committed frame and the pending edits stay as they were, and the call
/// can be retried. A commit that succeeds though an object's asynchronous rebuild had failed in
/// the background (the object keeps refitting its previous tree, and a new rebuild starts)
/// returns `RTA_OK` and leaves a description in `rta_last_error`.
///
/// # Safety
/// `ctx` is a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_end_frame(ctx: *mut RtaContext) -> RtaStatus {
    with_context(ctx, |c| {
        let mut scene = c.scene();
        scene.end_frame()?;
        if let Some(w) = scene.commit_warning() {
            c.set_error(&Error::new(Status::Internal, w));
        }
        Ok(())
    })
}

/// What the last `rta_end_frame` did: times, what happened to each kind of object, instance
/// and triangle counts, memory (all zero before the first commit).
///
/// # Safety
/// `ctx` is a live context; `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn rta_frame_stats(
    ctx: *const RtaContext,
    out: *mut RtaFrameStats,
) -> RtaStatus {
    with_context(ctx, |c| {
        non_null(out, "out")?;
        let s = c.scene().frame_stats();
        let stats = RtaFrameStats {
            frame: s.frame,
            update_ms: s.update_ms,
            top_level_ms: s.top_level_ms,
            commit_ms: s.commit_ms,
            objects: s.objects,
            built: s.built,
            rebuilt: s.rebuilt,
            refitted: s.refitted,
            swapped: s.swapped,
            unchanged: s.unchanged,
            instances: s.instances,
            triangles: s.triangles,
            memory_bytes: s.memory_bytes,
        };
        // SAFETY: checked non-null; writable per the contract.
        unsafe { out.write_unaligned(stats) };
        Ok(())
    })
}

fn check_flags(flags: u32, known: u32, what: &str) -> Result<()> {
    if flags & !known != 0 {
        return Err(Error::invalid_argument(format!(
            "{what} has unknown bits 0x{:x}",
            flags & !known
        )));
    }
    Ok(())
}

/// Closest hits of `count` rays against the last committed frame.
///
/// # Safety
/// `ctx` is a live context; `rays` and `hits` hold `count` elements.
#[no_mangle]
pub unsafe extern "C" fn rta_trace(
    ctx: *const RtaContext,
    rays: *const RtaRay,
    hits: *mut RtaHit,
    count: usize,
    flags: u32,
) -> RtaStatus {
    // SAFETY: the caller's contract, passed on.
    unsafe { rta_trace_masked(ctx, rays, hits, count, flags, u32::MAX) }
}

/// `rta_trace` for rays of mask `ray_mask`: an instance whose mask (`rta_set_instance_mask`)
/// shares no bit with it is invisible to them.
///
/// # Safety
/// `ctx` is a live context; `rays` and `hits` hold `count` elements.
#[no_mangle]
pub unsafe extern "C" fn rta_trace_masked(
    ctx: *const RtaContext,
    rays: *const RtaRay,
    hits: *mut RtaHit,
    count: usize,
    flags: u32,
    ray_mask: u32,
) -> RtaStatus {
    with_context(ctx, |c| {
        check_flags(flags, RTA_TRACE_COHERENT, "flags")?;
        // SAFETY: sizes are the caller's contract.
        // NULL and size errors first, then overlap, and only then the slices.
        check_array(rays, count, "rays")?;
        check_array(hits as *const RtaHit, count, "hits")?;
        check_disjoint(rays, count, hits, count, "rays and hits")?;
        let rays = unsafe { c_slice(rays, count, "rays")? };
        let hits = unsafe { c_slice_mut(hits, count, "hits")? };
        c.frames.with(|f| {
            let t = f.with_mask(ray_mask);
            if flags & RTA_TRACE_COHERENT != 0 {
                t.intersect_coherent_by(
                    rays.len(),
                    |i| Ray::from(&rays[i]),
                    |i, h| hits[i] = RtaHit::from(&h),
                )
            } else {
                for (r, h) in rays.iter().zip(hits.iter_mut()) {
                    *h = RtaHit::from(&t.intersect(&Ray::from(r)));
                }
                Ok(())
            }
        })
    })
}

/// For each of `count` rays, 1 if anything lies within `(tnear, tfar)`, else 0.
///
/// # Safety
/// `ctx` is a live context; `rays` and `occluded` hold `count` elements.
#[no_mangle]
pub unsafe extern "C" fn rta_occluded(
    ctx: *const RtaContext,
    rays: *const RtaRay,
    occluded: *mut u8,
    count: usize,
    flags: u32,
) -> RtaStatus {
    // SAFETY: the caller's contract, passed on.
    unsafe { rta_occluded_masked(ctx, rays, occluded, count, flags, u32::MAX) }
}

/// `rta_occluded` for rays of mask `ray_mask` (as `rta_trace_masked`).
///
/// # Safety
/// `ctx` is a live context; `rays` and `occluded` hold `count` elements.
#[no_mangle]
pub unsafe extern "C" fn rta_occluded_masked(
    ctx: *const RtaContext,
    rays: *const RtaRay,
    occluded: *mut u8,
    count: usize,
    flags: u32,
    ray_mask: u32,
) -> RtaStatus {
    with_context(ctx, |c| {
        check_flags(flags, RTA_TRACE_COHERENT, "flags")?;
        // SAFETY: sizes are the caller's contract.
        check_array(rays, count, "rays")?;
        check_array(occluded as *const u8, count, "occluded")?;
        check_disjoint(rays, count, occluded, count, "rays and occluded")?;
        let rays = unsafe { c_slice(rays, count, "rays")? };
        let out = unsafe { c_slice_mut(occluded, count, "occluded")? };
        c.frames.with(|f| {
            let t = f.with_mask(ray_mask);
            if flags & RTA_TRACE_COHERENT != 0 {
                // Rays and results are converted one by one as the frame reads and writes
                // them, so the call needs no buffer whatever its size.
                t.occluded_coherent_by(rays.len(), |i| Ray::from(&rays[i]), |i, o| out[i] = o as u8)
            } else {
                for (r, o) in rays.iter().zip(out.iter_mut()) {
                    *o = t.occluded(&Ray::from(r)) as u8;
                }
                Ok(())
            }
        })
    })
}

thread_local! {
    /// Each thread's packet and results in the safe API's form (17 KB, zeroed once): a
    /// packet call copies the caller's arrays in and out without touching the rest.
    static PACKETS: RefCell<Option<Box<(PacketRays, PacketHits)>>> =
        const { RefCell::new(None) };
}

/// Runs `f` on this thread's packet buffers.
fn with_packets<R>(f: impl FnOnce(&mut PacketRays, &mut PacketHits) -> R) -> R {
    let mut slot = PACKETS.with(|c| c.borrow_mut().take());
    let b = slot.get_or_insert_with(|| {
        // SAFETY: numbers only, for which all-zero bits are valid.
        unsafe { Box::new_zeroed().assume_init() }
    });
    let r = f(&mut b.0, &mut b.1);
    PACKETS.with(|c| *c.borrow_mut() = slot);
    r
}

/// Reads and validates a packet into `rays`, without requiring any alignment: each array's
/// first `count` entries are copied as bytes.
///
/// # Safety
/// `p` is NULL or points to a readable `RtaPacket`.
unsafe fn read_packet(p: *const RtaPacket, rays: &mut PacketRays) -> Result<()> {
    non_null(p, "packet")?;
    // SAFETY: readable per the contract; every read is unaligned.
    let (count, flags) = unsafe {
        (
            addr_of!((*p).count).read_unaligned(),
            addr_of!((*p).flags).read_unaligned(),
        )
    };
    check_flags(flags, RTA_PACKET_COMMON_ORIGIN, "packet flags")?;
    let n = count as usize;
    if n == 0 || n > RTA_PACKET_MAX {
        return Err(Error::invalid_argument(format!(
            "packet count {count} is not in 1..={RTA_PACKET_MAX}"
        )));
    }
    rays.count = n;
    let copy = |from: *const [f32; RTA_PACKET_MAX], to: &mut [f32; RTA_PACKET_MAX]| {
        // SAFETY: `from` is inside the readable packet, n <= RTA_PACKET_MAX, and `to` is ours.
        unsafe {
            std::ptr::copy_nonoverlapping(from as *const u8, to.as_mut_ptr() as *mut u8, 4 * n)
        }
    };
    unsafe {
        copy(addr_of!((*p).org_x), &mut rays.org[0]);
        copy(addr_of!((*p).org_y), &mut rays.org[1]);
        copy(addr_of!((*p).org_z), &mut rays.org[2]);
        copy(addr_of!((*p).dir_x), &mut rays.dir[0]);
        copy(addr_of!((*p).dir_y), &mut rays.dir[1]);
        copy(addr_of!((*p).dir_z), &mut rays.dir[2]);
        copy(addr_of!((*p).tnear), &mut rays.tnear);
        copy(addr_of!((*p).tfar), &mut rays.tfar);
    }
    Ok(())
}

/// Closest hits of a packet of rays traced together; writes entries `0..count` of `out`.
///
/// # Safety
/// `ctx` is a live context; `packet` is readable and `out` writable.
#[no_mangle]
pub unsafe extern "C" fn rta_trace_packet(
    ctx: *const RtaContext,
    packet: *const RtaPacket,
    out: *mut RtaPacketHit,
) -> RtaStatus {
    // SAFETY: the caller's contract, passed on.
    unsafe { rta_trace_packet_masked(ctx, packet, out, u32::MAX) }
}

/// `rta_trace_packet` for rays of mask `ray_mask` (as `rta_trace_masked`).
///
/// # Safety
/// `ctx` is a live context; `packet` is readable and `out` writable.
#[no_mangle]
pub unsafe extern "C" fn rta_trace_packet_masked(
    ctx: *const RtaContext,
    packet: *const RtaPacket,
    out: *mut RtaPacketHit,
    ray_mask: u32,
) -> RtaStatus {
    with_context(ctx, |c| {
        with_packets(|rays, hits| {
            unsafe { read_packet(packet, rays)? };
            non_null(out, "out")?;
            c.frames
                .with(|f| f.with_mask(ray_mask).intersect_packet_soa(rays, hits))?;
            let n = rays.count;
            fn put<T>(from: &[T; RTA_PACKET_MAX], to: *mut [T; RTA_PACKET_MAX], n: usize) {
                // SAFETY: `to` is inside the writable `out` (any alignment: bytes are
                // copied), n <= RTA_PACKET_MAX.
                unsafe {
                    std::ptr::copy_nonoverlapping(
                        from.as_ptr() as *const u8,
                        to as *mut u8,
                        std::mem::size_of::<T>() * n,
                    )
                }
            }
            // SAFETY (the field addresses): `out` is non-null and writable per the contract.
            unsafe {
                put(&hits.t, addr_of_mut!((*out).t), n);
                put(&hits.u, addr_of_mut!((*out).u), n);
                put(&hits.v, addr_of_mut!((*out).v), n);
                put(&hits.normal[0], addr_of_mut!((*out).ng_x), n);
                put(&hits.normal[1], addr_of_mut!((*out).ng_y), n);
                put(&hits.normal[2], addr_of_mut!((*out).ng_z), n);
                put(&hits.prim_id, addr_of_mut!((*out).prim_id), n);
                put(&hits.object_id, addr_of_mut!((*out).object_id), n);
                put(&hits.instance_id, addr_of_mut!((*out).instance_id), n);
            }
            Ok(())
        })
    })
}

/// Occlusion of a packet of rays traced together; writes `occluded[0..count]` (1 or 0).
///
/// # Safety
/// `ctx` is a live context; `packet` is readable and `occluded` holds `RTA_PACKET_MAX` bytes.
#[no_mangle]
pub unsafe extern "C" fn rta_occluded_packet(
    ctx: *const RtaContext,
    packet: *const RtaPacket,
    occluded: *mut u8,
) -> RtaStatus {
    // SAFETY: the caller's contract, passed on.
    unsafe { rta_occluded_packet_masked(ctx, packet, occluded, u32::MAX) }
}

/// `rta_occluded_packet` for rays of mask `ray_mask` (as `rta_trace_masked`).
///
/// # Safety
/// `ctx` is a live context; `packet` is readable and `occluded` holds `RTA_PACKET_MAX` bytes.
#[no_mangle]
pub unsafe extern "C" fn rta_occluded_packet_masked(
    ctx: *const RtaContext,
    packet: *const RtaPacket,
    occluded: *mut u8,
    ray_mask: u32,
) -> RtaStatus {
    with_context(ctx, |c| {
        with_packets(|rays, _| {
            unsafe { read_packet(packet, rays)? };
            let n = rays.count;
            let out = unsafe { c_slice_mut(occluded, n, "occluded")? };
            let mut occ = [false; RTA_PACKET_MAX];
            c.frames.with(|f| {
                f.with_mask(ray_mask)
                    .occluded_packet_soa(rays, &mut occ[..n])
            })?;
            for (o, &b) in out.iter_mut().zip(&occ[..n]) {
                *o = b as u8;
            }
            Ok(())
        })
    })
}
