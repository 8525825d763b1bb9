//! Grouping a batch of rays into packets of neighbouring directions (`RTA_TRACE_COHERENT`):
//! each batch is sorted by the Morton code of its directions, so a packet takes a compact
//! bundle whatever order the caller gave the rays in.

use std::cell::RefCell;

use glam::Vec3;

use crate::accel::{PacketQuery, PooledPacket, PACKET_MAX};
use crate::error::Result;
use crate::math::Ray;

/// Rays grouped per sort by `intersect_coherent`: large enough that a batch of pixel rows
/// makes square-ish packets, small enough that the sort stays cheap.
pub(crate) const COHERENT_BATCH: usize = 4096;

thread_local! {
    /// Each thread's sort keys for [`coherent_order`] (`COHERENT_BATCH` of them, 32 KB,
    /// reserved by the thread's first coherent call): later calls allocate nothing.
    static ORDER_KEYS: RefCell<Vec<u64>> = const { RefCell::new(Vec::new()) };
}

/// Traces rays `0..n` (ray `i` is `ray(i)`) as packets of neighbouring directions: each batch
/// of up to [`COHERENT_BATCH`] rays is sorted by [`coherent_order`], and each run of up to
/// `PACKET_MAX` of the sorted rays is loaded into one packet and handed to `trace` with the
/// indices of its lanes' rays. Allocates nothing after the thread's first call; fails only
/// with `OutOfMemory`, when that first call cannot reserve the sort keys.
pub(super) fn coherent_packets(
    n: usize,
    ray: impl Fn(usize) -> Ray,
    mut trace: impl FnMut(&mut PacketQuery, &[u32]),
) -> Result<()> {
    if n == 0 {
        return Ok(());
    }
    // Taken out of the thread's slot for the call (a nested call, or one during thread
    // teardown, would just use a buffer of its own) and put back after.
    let mut keys = ORDER_KEYS.try_with(|k| k.take()).unwrap_or_default();
    // The whole batch's worth on the first call, whatever `n`: a later, larger call must not
    // grow it.
    keys.clear();
    keys.try_reserve_exact(COHERENT_BATCH)?;
    let mut q = PooledPacket::take();
    let mut rays = [Ray::new(Vec3::ZERO, Vec3::Z); PACKET_MAX];
    let mut lanes = [0u32; PACKET_MAX];
    for start in (0..n).step_by(COHERENT_BATCH) {
        let len = COHERENT_BATCH.min(n - start);
        coherent_order(len, |i| ray(start + i), &mut keys);
        for group in keys.chunks(PACKET_MAX) {
            for ((r, l), &k) in rays.iter_mut().zip(lanes.iter_mut()).zip(group) {
                let i = start + (k & 0xFFF) as usize;
                *r = ray(i);
                *l = i as u32;
            }
            let m = group.len();
            q.load(&rays[..m]);
            trace(&mut q, &lanes[..m]);
        }
    }
    let _ = ORDER_KEYS.try_with(|k| *k.borrow_mut() = keys);
    Ok(())
}

/// Sorts rays `0..len` (ray `i` is `ray(i)`, `len` at most `COHERENT_BATCH`) by the Morton
/// code of their directions on the octahedron, quantized over the batch's own range, so runs
/// of the result are bundles of nearby directions. Untraceable rays sort last; packets skip
/// them. `keys` gets one key per ray, in sorted order, whose low 12 bits are the ray's index;
/// it must have room for `len` keys (it is not grown).
fn coherent_order(len: usize, ray: impl Fn(usize) -> Ray, keys: &mut Vec<u64>) {
    debug_assert!(len <= COHERENT_BATCH && keys.capacity() >= len);
    fn spread(x: u32) -> u64 {
        let mut x = x as u64 & 0xFFFF;
        x = (x | (x << 8)) & 0x00FF_00FF;
        x = (x | (x << 4)) & 0x0F0F_0F0F;
        x = (x | (x << 2)) & 0x3333_3333;
        (x | (x << 1)) & 0x5555_5555
    }
    /// No octahedral point (a zero or non-finite direction): both halves are NaN bits, which
    /// no point has.
    const NONE: u64 = u64::MAX;
    // First pass: the octahedral map of each direction onto [-1, 1]^2 (the lower hemisphere
    // folded outwards), its two coordinates' bits held in the key's place, and their range.
    keys.clear();
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for i in 0..len {
        let d = ray(i).dir;
        let l1 = d.x.abs() + d.y.abs() + d.z.abs();
        keys.push(if l1 > 0.0 && l1.is_finite() {
            let (u, v) = (d.x / l1, d.y / l1);
            let p = if d.z < 0.0 {
                [(1.0 - v.abs()) * u.signum(), (1.0 - u.abs()) * v.signum()]
            } else {
                [u, v]
            };
            for a in 0..2 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
            ((p[0].to_bits() as u64) << 32) | p[1].to_bits() as u64
        } else {
            NONE
        });
    }
    let scale = [0, 1].map(|a| {
        if hi[a] > lo[a] {
            65535.0 / (hi[a] - lo[a])
        } else {
            0.0
        }
    });
    // Second pass: the quantized Morton code above the index.
    for (i, k) in keys.iter_mut().enumerate() {
        let code = if *k == NONE {
            u32::MAX as u64
        } else {
            let p = [f32::from_bits((*k >> 32) as u32), f32::from_bits(*k as u32)];
            let q = |a: usize| (((p[a] - lo[a]) * scale[a]) as u32).min(65535);
            spread(q(0)) | (spread(q(1)) << 1)
        };
        *k = (code << 12) | i as u64;
    }
    keys.sort_unstable();
}
