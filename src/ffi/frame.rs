//! Committing frames and tracing. Tracing calls never take the scene lock: they load the last
//! committed frame once and trace all their rays against it.

use std::ptr::{addr_of, addr_of_mut};

use super::context::RtaContext;
use super::guard::{
    c_slice, c_slice_mut, check_array, check_disjoint, non_null, with_context, RtaStatus,
};
use super::types::{
    RtaHit, RtaPacket, RtaPacketHit, RtaRay, RTA_PACKET_COMMON_ORIGIN, RTA_PACKET_MAX,
    RTA_TRACE_COHERENT,
};
use crate::error::{Error, Result};
use crate::{Hit, Ray};

/// Commits the edits made since the last frame: applies vertex updates, builds the top level
/// and makes the new frame the one tracing calls see. Frames being traced stay valid.
///
/// # Safety
/// `ctx` is a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_end_frame(ctx: *mut RtaContext) -> RtaStatus {
    with_context(ctx, |c| c.scene().end_frame().map(|_| ()))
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
            if flags & RTA_TRACE_COHERENT != 0 {
                trace_coherent(f, rays, hits)
            } else {
                for (r, h) in rays.iter().zip(hits.iter_mut()) {
                    *h = RtaHit::from(&f.intersect(&Ray::from(r)));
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
    with_context(ctx, |c| {
        check_flags(flags, RTA_TRACE_COHERENT, "flags")?;
        // SAFETY: sizes are the caller's contract.
        check_array(rays, count, "rays")?;
        check_array(occluded as *const u8, count, "occluded")?;
        check_disjoint(rays, count, occluded, count, "rays and occluded")?;
        let rays = unsafe { c_slice(rays, count, "rays")? };
        let out = unsafe { c_slice_mut(occluded, count, "occluded")? };
        c.frames.with(|f| {
            if flags & RTA_TRACE_COHERENT != 0 {
                occluded_coherent(f, rays, out)
            } else {
                for (r, o) in rays.iter().zip(out.iter_mut()) {
                    *o = f.occluded(&Ray::from(r)) as u8;
                }
                Ok(())
            }
        })
    })
}

/// Rays converted per `Frame::intersect_coherent` call: bounds the temporary memory of a call
/// with millions of rays.
const COHERENT_CHUNK: usize = 1 << 14;

/// `RTA_TRACE_COHERENT`: grouped into packets by the frame (see `Frame::intersect_coherent`).
fn trace_coherent(f: &crate::Frame, rays: &[RtaRay], hits: &mut [RtaHit]) -> Result<()> {
    in_chunks(
        rays,
        hits,
        Hit::MISS,
        |r, h| f.intersect_coherent(r, h),
        |h| RtaHit::from(h),
    )
}

fn occluded_coherent(f: &crate::Frame, rays: &[RtaRay], out: &mut [u8]) -> Result<()> {
    in_chunks(
        rays,
        out,
        false,
        |r, o| f.occluded_coherent(r, o),
        |&b| b as u8,
    )
}

/// Converts `rays` to the safe API's rays `COHERENT_CHUNK` at a time, traces them with
/// `trace` and converts the results back into `out`.
fn in_chunks<C, T: Clone>(
    rays: &[RtaRay],
    out: &mut [C],
    empty: T,
    trace: impl Fn(&[Ray], &mut [T]) -> Result<()>,
    back: impl Fn(&T) -> C,
) -> Result<()> {
    let n = COHERENT_CHUNK.min(rays.len());
    let (mut rs, mut ts) = (Vec::new(), Vec::new());
    rs.try_reserve_exact(n)?;
    ts.try_reserve_exact(n)?;
    for (rc, oc) in rays
        .chunks(COHERENT_CHUNK)
        .zip(out.chunks_mut(COHERENT_CHUNK))
    {
        rs.clear();
        rs.extend(rc.iter().map(Ray::from));
        ts.clear();
        ts.resize(rc.len(), empty.clone());
        trace(&rs, &mut ts)?;
        for (o, t) in oc.iter_mut().zip(&ts) {
            *o = back(t);
        }
    }
    Ok(())
}

/// Reads and validates a packet into rays, without requiring any alignment.
///
/// # Safety
/// `p` is NULL or points to a readable `RtaPacket`.
unsafe fn read_packet(p: *const RtaPacket, rays: &mut [Ray; RTA_PACKET_MAX]) -> Result<usize> {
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
    let lane = |a: *const [f32; RTA_PACKET_MAX], i: usize| unsafe {
        (a as *const f32).add(i).read_unaligned()
    };
    for (i, r) in rays.iter_mut().enumerate().take(n) {
        // SAFETY: i < RTA_PACKET_MAX, inside each array.
        unsafe {
            r.org = glam::Vec3::new(
                lane(addr_of!((*p).org_x), i),
                lane(addr_of!((*p).org_y), i),
                lane(addr_of!((*p).org_z), i),
            );
            r.dir = glam::Vec3::new(
                lane(addr_of!((*p).dir_x), i),
                lane(addr_of!((*p).dir_y), i),
                lane(addr_of!((*p).dir_z), i),
            );
            r.tnear = lane(addr_of!((*p).tnear), i);
            r.tfar = lane(addr_of!((*p).tfar), i);
        }
    }
    Ok(n)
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
    with_context(ctx, |c| {
        let mut rays = [Ray::new(glam::Vec3::ZERO, glam::Vec3::X); RTA_PACKET_MAX];
        let n = unsafe { read_packet(packet, &mut rays)? };
        non_null(out, "out")?;
        let mut hits = [Hit::MISS; RTA_PACKET_MAX];
        c.frames
            .with(|f| f.intersect_packet(&rays[..n], &mut hits[..n]))?;
        for (i, h) in hits[..n].iter().enumerate() {
            // SAFETY: `out` is writable per the contract and i < RTA_PACKET_MAX.
            unsafe {
                let put_f = |a: *mut [f32; RTA_PACKET_MAX], v: f32| {
                    (a as *mut f32).add(i).write_unaligned(v)
                };
                let put_u = |a: *mut [u32; RTA_PACKET_MAX], v: u32| {
                    (a as *mut u32).add(i).write_unaligned(v)
                };
                put_f(addr_of_mut!((*out).t), h.t);
                put_f(addr_of_mut!((*out).u), h.u);
                put_f(addr_of_mut!((*out).v), h.v);
                put_f(addr_of_mut!((*out).ng_x), h.normal.x);
                put_f(addr_of_mut!((*out).ng_y), h.normal.y);
                put_f(addr_of_mut!((*out).ng_z), h.normal.z);
                put_u(addr_of_mut!((*out).prim_id), h.prim_id);
                put_u(addr_of_mut!((*out).object_id), h.object_id);
                put_u(addr_of_mut!((*out).instance_id), h.instance_id);
            }
        }
        Ok(())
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
    with_context(ctx, |c| {
        let mut rays = [Ray::new(glam::Vec3::ZERO, glam::Vec3::X); RTA_PACKET_MAX];
        let n = unsafe { read_packet(packet, &mut rays)? };
        let out = unsafe { c_slice_mut(occluded, n, "occluded")? };
        let mut occ = [false; RTA_PACKET_MAX];
        c.frames
            .with(|f| f.occluded_packet(&rays[..n], &mut occ[..n]))?;
        for (o, &b) in out.iter_mut().zip(&occ[..n]) {
            *o = b as u8;
        }
        Ok(())
    })
}
