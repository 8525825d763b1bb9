//! Packet traversal of the 8-wide BVH, SIMD over rays: the DynBVH algorithm (Wald, Boulos,
//! Shirley 2007; reference section 6.2.2, Algorithm 2) applied to each child box of a wide node.
//!
//! A child is entered by the whole packet as soon as one ray hits it, and below it only rays
//! from that one on are considered (first-active tracking). Each child is decided by at most
//! three steps, counted for the reference's Table 2 ([`PacketStats`]):
//! 1. early hit: the parent's first active ray hits the child (one 8-wide test decides all
//!    eight children at once);
//! 2. frustum exit: interval arithmetic over the packet's origins and reciprocal directions
//!    shows that no ray can hit it (also eight children at once);
//! 3. last resort: rays are tested eight at a time until one hits.
//!
//! At a leaf, every group of eight rays from the first active one on is tested against the
//! leaf's box and only groups with a ray inside intersect the triangles (the variant the
//! reference credits to Wald et al. 2007b, which beats the last-active-ray range on coherent
//! tiles). The triangle test is the watertight one of `geometry::triangle`, with the same
//! operations in the same order per ray as the single-ray kernels, so packets and single rays
//! give bit-identical hits. It needs one axis permutation for all rays, so each permutation in
//! the packet is traced as a packet of its own. Rays of a permutation held by fewer than 8
//! rays or a quarter of the packet, and incoherent packets, go ray by ray (see `x86::prepare`).

mod boxes;
mod rays;
#[cfg(test)]
mod tests;
mod traverse;

use crate::accel::bvh::traverse_wide;
use crate::accel::bvh::wide::{WideBvh, EMPTY};
use crate::accel::hit::ObjHit;
use crate::accel::packet::PacketQuery;
use crate::accel::packet_stats::PacketStats;
use rays::{prepare, Prepared, Rays};
use traverse::traverse;

thread_local! {
    /// The traversal's state beyond the packet (masks and interval tables, about 15 KB),
    /// one per thread: a packet costs no allocation and no clearing.
    static SCRATCH: std::cell::RefCell<Option<Box<Rays>>> =
        const { std::cell::RefCell::new(None) };
}

#[target_feature(enable = "avx2")]
unsafe fn run<const ANY: bool>(w: &WideBvh, q: &mut PacketQuery, first: usize) {
    // Before the scratch is taken: every path from there on puts it back.
    let Some(mut i0) = (first..q.len)
        .find(|&i| q.active(i))
        .filter(|_| w.root != EMPTY)
    else {
        return;
    };
    let mut slot = SCRATCH.with(|c| c.borrow_mut().take());
    let r = slot.get_or_insert_with(|| {
        // SAFETY: all fields are numbers, for which zero bits are valid.
        unsafe { Box::new_zeroed().assume_init() }
    });
    // Rays by axis permutation: the triangle test needs one for the whole packet, so
    // each permutation with enough rays is traced as a packet of its own (a tile on the
    // boundary between dominant axes takes two passes), and the others go ray by ray.
    let mut stats = PacketStats::default();
    let mut done = 0u8; // bit p: permutation p traced
    loop {
        let perm = q.perm[i0];
        let Prepared { others, packet } = prepare(q, first, r, perm);
        done |= 1 << perm;
        if packet {
            stats.packets += 1;
            stats.common_origin += r.common as u64;
            match (r.parallel != 0, r.common) {
                (true, true) => traverse::<ANY, true, true>(w, q, r, first, &mut stats),
                (true, false) => traverse::<ANY, true, false>(w, q, r, first, &mut stats),
                (false, true) => traverse::<ANY, false, true>(w, q, r, first, &mut stats),
                (false, false) => traverse::<ANY, false, false>(w, q, r, first, &mut stats),
            }
        } else {
            stats.fallback_packets += 1;
            for g in r.g0..r.groups {
                let mut m = r.lanes[g];
                while m != 0 {
                    let i = 8 * g + m.trailing_zeros() as usize;
                    m &= m - 1;
                    single::<ANY>(w, q, i);
                }
            }
        }
        if others == 0 {
            break;
        }
        // The next permutation not traced yet (rays traced above may have become
        // inactive, which only shortens the search).
        match (i0 + 1..q.len).find(|&i| q.active(i) && done & (1 << q.perm[i]) == 0) {
            Some(i) => i0 = i,
            None => break,
        }
    }
    q.stats.add(&stats);
    SCRATCH.with(|c| *c.borrow_mut() = slot);
}

/// Ray `i` alone, with the single-ray traversal.
#[inline(always)]
unsafe fn single<const ANY: bool>(w: &WideBvh, q: &mut PacketQuery, i: usize) {
    let ray = &q.ray(i);
    if ANY {
        if traverse_wide::any_avx2(w, ray, q.tnear[i], q.t[i]) {
            q.record(i, f32::NEG_INFINITY, 0.0, 0.0, 0);
        }
    } else {
        let mut h = ObjHit::miss(q.t[i]);
        if traverse_wide::closest_avx2(w, ray, q.tnear[i], &mut h) {
            q.record(i, h.t, h.u, h.v, h.prim);
        }
    }
}

/// Closest hits of rays `first..q.len`.
///
/// # Safety
/// The CPU must support AVX2.
pub unsafe fn closest(w: &WideBvh, q: &mut PacketQuery, first: usize) {
    run::<false>(w, q, first)
}

/// Occlusion of rays `first..q.len` (occluded rays get `t = -inf`).
///
/// # Safety
/// The CPU must support AVX2.
pub unsafe fn any(w: &WideBvh, q: &mut PacketQuery, first: usize) {
    run::<true>(w, q, first)
}
