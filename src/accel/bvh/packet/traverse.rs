//! The packet traversal proper: DynBVH (Algorithm 2) per child of each wide node, nearest
//! child first, with first- and last-active-ray ranges, down to the leaves' eight-ray
//! triangle test.

use super::boxes::{box8, find_first, find_last, frustum_misses};
use super::rays::{active, range_ia, Rays};
use crate::accel::bvh::built::WIDE_STACK;
use crate::accel::bvh::traverse_wide::{self, box_ray_of, Avx2, BoxTest};
use crate::accel::bvh::wide::{is_leaf, leaf_range, WideBvh, WideNode, EMPTY, WIDTH};
use crate::accel::hit::ObjHit;
use crate::accel::kernels::eight_rays::{block_rays8, translate, Translated};
use crate::accel::packet::PacketQuery;
use crate::accel::packet_stats::PacketStats;
use crate::accel::widen::widen_t;

#[derive(Clone, Copy)]
pub(super) struct Entry {
    pub(super) node: u32,
    /// The first and last ray that may hit the node (rays outside missed an ancestor).
    pub(super) first: u16,
    pub(super) last: u16,
    /// The wide node holding this child's box, and its lane (`EMPTY` for a root leaf).
    pub(super) parent: u32,
    pub(super) lane: u32,
}

/// Inserts `(entry, distance)` into `order[..k]`, kept farthest first (ties keep lane
/// order, as the single-ray traversal).
#[inline(always)]
pub(super) fn insert(order: &mut [(Entry, f32); WIDTH], k: &mut usize, e: Entry, d: f32) {
    let mut j = *k;
    while j > 0 && order[j - 1].1 < d {
        order[j] = order[j - 1];
        j -= 1;
    }
    order[j] = (e, d);
    *k += 1;
}

#[inline(always)]
pub(super) fn lane_box(nodes: &[WideNode], parent: u32, lane: u32) -> ([f32; 3], [f32; 3]) {
    let n = &nodes[parent as usize];
    let l = lane as usize;
    (
        [n.min[0][l], n.min[1][l], n.min[2][l]],
        [n.max[0][l], n.max[1][l], n.max[2][l]],
    )
}

/// What the walk does at a leaf: `visit` handles the rays of `e.first..=e.last` that reach
/// leaf `e.node` and returns true when the packet is done (occlusion: no ray left active).
pub(super) trait Leaves {
    unsafe fn visit(&mut self, q: &mut PacketQuery, r: &Rays, e: &Entry) -> bool;

    /// Traces the rays of `e.first..=e.last` through the subtree of `e.node` one by one,
    /// if this walk does that for a range that narrow (see [`ALONE_SPAN`]); returns
    /// `Some(done)` then, `None` if the packet goes on.
    #[inline(always)]
    unsafe fn alone(&mut self, _q: &mut PacketQuery, _r: &Rays, _e: &Entry) -> Option<bool> {
        None
    }
}

/// A range of at most this many rays finishes a subtree ray by ray (the hybrid traversal of
/// Benthin et al. 2012, reference 6.2.2's packets that lose coherence): deep in the tree, or
/// where an instance small on screen split the packet, a few rays cost less alone than the
/// packet's per-node bookkeeping.
pub(super) const ALONE_SPAN: usize = 4;

/// The mask of group `g`'s rays that may reach the leaf of `e`: active, in `e.first..=e.last`,
/// and entering the leaf's lane box (a root leaf has none).
#[inline(always)]
pub(super) unsafe fn leaf_rays<const PAR: bool>(
    nodes: &[WideNode],
    q: &PacketQuery,
    r: &Rays,
    e: &Entry,
    g: usize,
) -> u32 {
    let (f, last) = (e.first as usize, e.last as usize);
    let mut m = active(q, r, g);
    if g == f / 8 {
        m &= !0u32 << (f % 8);
    }
    if g == last / 8 {
        m &= !(!1u32 << (last % 8));
    }
    if m != 0 && e.parent != EMPTY {
        let (bmin, bmax) = lane_box(nodes, e.parent, e.lane);
        m &= box8::<PAR>(q, r, g, bmin, bmax).0;
    }
    m
}

/// The groups of `e.first..=e.last` as bits (cheaper to walk than the range).
#[inline(always)]
pub(super) fn groups_of(e: &Entry) -> u32 {
    (!0u32 << (e.first / 8)) & (!0u32 >> (31 - e.last / 8))
}

/// A leaf of an object's tree: a block of triangles, tested eight rays at a time. `CO`: the
/// rays share an origin, so the block's vertices are translated once per leaf.
pub(super) struct Triangles<'a, const ANY: bool, const PAR: bool, const CO: bool> {
    pub(super) w: &'a WideBvh,
    pub(super) tv: Translated,
}

impl<const ANY: bool, const PAR: bool, const CO: bool> Leaves for Triangles<'_, ANY, PAR, CO> {
    #[inline(always)]
    unsafe fn visit(&mut self, q: &mut PacketQuery, r: &Rays, e: &Entry) -> bool {
        let (bi, count) = leaf_range(e.node);
        let block = &self.w.blocks[bi];
        let mut hit_any = false;
        let mut translated = false;
        let mut c = groups_of(e);
        while c != 0 {
            let g = c.trailing_zeros() as usize;
            c &= c - 1;
            let m = leaf_rays::<PAR>(&self.w.nodes, q, r, e, g);
            if m == 0 {
                continue;
            }
            if CO && !translated {
                translate(r.k, r.corg, block, &mut self.tv);
                translated = true;
            }
            let h = block_rays8::<ANY, CO>(q, r.k, g, m, block, count, &self.tv);
            if ANY && h != 0 {
                hit_any = true;
                let mut hm = h;
                while hm != 0 {
                    let i = 8 * g + hm.trailing_zeros() as usize;
                    hm &= hm - 1;
                    q.record(i, f32::NEG_INFINITY, 0.0, 0.0, 0);
                }
            }
        }
        ANY && hit_any && (r.g0..r.groups).all(|g| active(q, r, g) == 0)
    }

    #[inline(always)]
    unsafe fn alone(&mut self, q: &mut PacketQuery, r: &Rays, e: &Entry) -> Option<bool> {
        let (f, last) = (e.first as usize, e.last as usize);
        if last - f >= ALONE_SPAN {
            return None;
        }
        let mut hit_any = false;
        for i in f..=last {
            if r.lanes[i / 8] >> (i % 8) & 1 == 0 || !q.active(i) {
                continue;
            }
            let ray = &q.ray(i);
            if ANY {
                if traverse_wide::any_from_avx2(self.w, e.node, ray, q.tnear[i], q.t[i]) {
                    q.record(i, f32::NEG_INFINITY, 0.0, 0.0, 0);
                    hit_any = true;
                }
            } else {
                let mut h = ObjHit::miss(q.t[i]);
                if traverse_wide::closest_from_avx2(self.w, e.node, ray, q.tnear[i], &mut h) {
                    q.record(i, h.t, h.u, h.v, h.prim);
                }
            }
        }
        Some(ANY && hit_any && (r.g0..r.groups).all(|g| active(q, r, g) == 0))
    }
}

/// The walk of `nodes` from `root` for the rays `first..` of `q` (prepared in `r`), handing
/// each leaf reached to `leaves`; ends early when a leaf says the packet is done.
#[inline(always)]
pub(super) unsafe fn walk<const PAR: bool, L: Leaves>(
    nodes: &[WideNode],
    root: u32,
    q: &mut PacketQuery,
    r: &Rays,
    first: usize,
    stats: &mut PacketStats,
    leaves: &mut L,
) {
    // Not zero-filled (11 KB per packet); only entries below `sp` are read.
    let mut stack = [std::mem::MaybeUninit::<Entry>::uninit(); WIDE_STACK];
    stack[0].write(Entry {
        node: root,
        first: first as u16,
        last: (q.len - 1) as u16,
        parent: EMPTY,
        lane: 0,
    });
    let mut sp = 1;
    let mut tbuf = [0f32; WIDTH];
    while sp > 0 {
        sp -= 1;
        // SAFETY: entries below `sp` were written.
        let e = unsafe { stack[sp].assume_init() };
        let f = e.first as usize;
        let last = e.last as usize;
        if is_leaf(e.node) {
            if leaves.visit(q, r, &e) {
                return;
            }
            continue;
        }
        if let Some(done) = leaves.alone(q, r, &e) {
            if done {
                return;
            }
            continue;
        }
        // Inner node: decide each child for the packet (Algorithm 2 per child).
        let n = &nodes[e.node as usize];
        let mut early = if q.active(f) {
            let (o, i) = (&q.org, &q.inv_dir);
            let br = box_ray_of(
                [o[0][f], o[1][f], o[2][f]],
                [i[0][f], i[1][f], i[2][f]],
                q.parallel[f],
            );
            Avx2::hits::<PAR>(
                n,
                &br,
                q.tnear[f].max(-f32::MAX),
                widen_t(q.t[f]).min(f32::MAX),
                &mut tbuf,
            )
        } else {
            0
        };
        let mut valid = 0u32;
        for (i, &c) in n.child.iter().enumerate() {
            valid |= ((c != EMPTY) as u32) << i;
        }
        early &= valid;
        let mut rest = valid & !early;
        stats.early_hit += early.count_ones() as u64;
        if rest != 0 {
            // The frustum of the rays that can still reach this node (first..last):
            // much tighter than the whole packet's deep in the tree.
            let ia = range_ia(r, f / 8, last / 8);
            let culled = frustum_misses(r, &ia, n) & rest;
            stats.frustum_exit += culled.count_ones() as u64;
            rest &= !culled;
        }
        let mut order = [(e, 0f32); WIDTH];
        let mut k = 0;
        let mut m = early;
        while m != 0 {
            let i = m.trailing_zeros() as usize;
            m &= m - 1;
            let (bmin, bmax) = lane_box(nodes, e.node, i as u32);
            let child = Entry {
                node: n.child[i],
                first: f as u16,
                last: find_last::<PAR>(q, r, f, last, bmin, bmax) as u16,
                parent: e.node,
                lane: i as u32,
            };
            insert(&mut order, &mut k, child, tbuf[i]);
        }
        let mut m = rest;
        while m != 0 {
            let i = m.trailing_zeros() as usize;
            m &= m - 1;
            stats.last_resort += 1;
            let (bmin, bmax) = lane_box(nodes, e.node, i as u32);
            if let Some((fi, d)) = find_first::<PAR>(q, r, f, last, bmin, bmax) {
                let child = Entry {
                    node: n.child[i],
                    first: fi as u16,
                    last: find_last::<PAR>(q, r, fi, last, bmin, bmax) as u16,
                    parent: e.node,
                    lane: i as u32,
                };
                insert(&mut order, &mut k, child, d);
            }
        }
        for (s, o) in stack[sp..sp + k].iter_mut().zip(&order[..k]) {
            s.write(o.0);
        }
        sp += k;
    }
}
