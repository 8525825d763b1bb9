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
use crate::accel::bvh::wide::{leaf_range, WideBvh, WideNode, EMPTY};
use crate::accel::hit::ObjHit;
use crate::accel::kernels::simd::L8;
use crate::accel::packet::{PacketQuery, RaySet, PACKET_MAX};
use crate::accel::packet_stats::PacketStats;
use rays::{active, prepare, Prepared, Rays, GROUPS};
use traverse::{groups_of, leaf_rays, walk, Entry, Leaves, Triangles};

thread_local! {
    /// The traversal's state beyond the packet (masks and interval tables, about 15 KB),
    /// one per thread: a packet costs no allocation and no clearing.
    static SCRATCH: std::cell::RefCell<Option<Box<Rays>>> =
        const { std::cell::RefCell::new(None) };
    /// The same for the walk of a top level, which holds its own while the objects below
    /// take `SCRATCH`.
    static TOP_SCRATCH: std::cell::RefCell<Option<Box<Rays>>> =
        const { std::cell::RefCell::new(None) };
}

fn zeroed_rays() -> Box<Rays> {
    // SAFETY: all fields are numbers, for which zero bits are valid.
    unsafe { Box::new_zeroed().assume_init() }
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
    let r = slot.get_or_insert_with(zeroed_rays);
    // Rays by axis permutation: the triangle test needs one for the whole packet, so
    // each permutation with enough rays is traced as a packet of its own (a tile on the
    // boundary between dominant axes takes two passes), and the others go ray by ray.
    let mut stats = PacketStats::default();
    let mut done = 0u8; // bit p: permutation p traced
    loop {
        let perm = q.perm[i0];
        let Prepared { others, packet } = prepare(q, first, r, Some(perm));
        done |= 1 << perm;
        if packet {
            stats.packets += 1;
            stats.common_origin += r.common as u64;
            match (r.parallel != 0, r.common) {
                (true, true) => triangles::<ANY, true, true>(w, q, r, first, &mut stats),
                (true, false) => triangles::<ANY, true, false>(w, q, r, first, &mut stats),
                (false, true) => triangles::<ANY, false, true>(w, q, r, first, &mut stats),
                (false, false) => triangles::<ANY, false, false>(w, q, r, first, &mut stats),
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

/// The walk of an object's tree, down to its triangles.
#[inline(always)]
unsafe fn triangles<const ANY: bool, const PAR: bool, const CO: bool>(
    w: &WideBvh,
    q: &mut PacketQuery,
    r: &Rays,
    first: usize,
    stats: &mut PacketStats,
) {
    let mut leaves = Triangles::<ANY, PAR, CO> {
        w,
        tv: [[L8([0.0; 8]); 3]; 3],
    };
    walk::<PAR, _>(&w.nodes, w.root, q, r, first, stats, &mut leaves);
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

/// A leaf of a top level: a range of instance slots, each handed the rays that reach the
/// leaf's box.
struct Instances<'a, F, const PAR: bool> {
    nodes: &'a [WideNode],
    slots: &'a [u32],
    any: bool,
    visit: F,
}

impl<F: FnMut(&mut PacketQuery, u32, &RaySet), const PAR: bool> Leaves for Instances<'_, F, PAR> {
    #[inline(always)]
    unsafe fn visit(&mut self, q: &mut PacketQuery, r: &Rays, e: &Entry) -> bool {
        let mut set = RaySet {
            groups: [0; GROUPS],
            first: PACKET_MAX,
        };
        let mut c = groups_of(e);
        while c != 0 {
            let g = c.trailing_zeros() as usize;
            c &= c - 1;
            let m = leaf_rays::<PAR>(self.nodes, q, r, e, g);
            set.groups[g] = m as u8;
            if m != 0 && set.first == PACKET_MAX {
                set.first = 8 * g + m.trailing_zeros() as usize;
            }
        }
        if set.first == PACKET_MAX {
            return false;
        }
        let (first, count) = leaf_range(e.node);
        for &slot in &self.slots[first..first + count] {
            (self.visit)(q, slot, &set);
        }
        self.any && (r.g0..r.groups).all(|g| active(q, r, g) == 0)
    }
}

/// Walks the world-space packet `q` through a top level collapsed into `nodes` from `root`,
/// whose leaves are ranges of `slots`, with the objects' packet walk (DynBVH per child, the
/// frustum of the rays still in play); `visit(q, slot, rays)` gets each instance of a leaf
/// the packet reaches with the rays that enter the leaf's box. With `any`, the walk ends
/// once no ray is left active. Returns false, having visited nothing, when the packet has
/// too few rays or directions too spread for a packet walk (the caller walks it otherwise).
///
/// # Safety
/// The CPU must support AVX2; `nodes` and `root` come from `wide::collapse_nodes` with leaf
/// references into `slots`.
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn instances(
    nodes: &[WideNode],
    root: u32,
    slots: &[u32],
    q: &mut PacketQuery,
    any: bool,
    visit: impl FnMut(&mut PacketQuery, u32, &RaySet),
) -> bool {
    if root == EMPTY || q.len == 0 {
        return true;
    }
    let mut slot = TOP_SCRATCH.with(|c| c.borrow_mut().take());
    let r = slot.get_or_insert_with(zeroed_rays);
    let walked = prepare(q, 0, r, None).packet;
    if walked {
        // The objects count their own walks; the top level's decisions are not theirs.
        let mut stats = PacketStats::default();
        if r.parallel != 0 {
            let mut leaves = Instances::<_, true> {
                nodes,
                slots,
                any,
                visit,
            };
            walk::<true, _>(nodes, root, q, r, 0, &mut stats, &mut leaves);
        } else {
            let mut leaves = Instances::<_, false> {
                nodes,
                slots,
                any,
                visit,
            };
            walk::<false, _>(nodes, root, q, r, 0, &mut stats, &mut leaves);
        }
    }
    TOP_SCRATCH.with(|c| *c.borrow_mut() = slot);
    walked
}
