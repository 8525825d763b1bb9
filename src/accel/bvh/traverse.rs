//! Stack traversal of a binary BVH, shared by object BVHs and the top level: single rays
//! (closest hit, any hit) and packets with first-active-ray tracking (after DynBVH, reference
//! section 6.2.2: a node is entered for the packet when any ray from the first active one on
//! hits it, and rays before that one are skipped below it).

use std::mem::MaybeUninit;

use super::built::BINARY_STACK;
use super::node::Node;
use crate::accel::PacketQuery;
use crate::math::RayPre;

/// Children of an inner node, nearer-by-direction first along the split axis.
#[inline]
fn ordered_children(n: &Node, r: &RayPre) -> (u32, u32) {
    if r.dir[n.axis()] >= 0.0 {
        (n.offset, n.offset + 1)
    } else {
        (n.offset + 1, n.offset)
    }
}

/// Closest-hit traversal. `leaf(first, count, tfar)` intersects a leaf's primitive range and
/// lowers `tfar` when it finds a closer hit.
#[inline]
pub fn closest(
    nodes: &[Node],
    r: &RayPre,
    tnear: f32,
    tfar: &mut f32,
    mut leaf: impl FnMut(u32, u32, &mut f32),
) {
    // Not zero-filled (see `traverse_wide`): only entries below `sp` are read.
    let mut stack = [MaybeUninit::<u32>::uninit(); BINARY_STACK];
    stack[0].write(0);
    let mut sp = 1;
    while sp > 0 {
        sp -= 1;
        // SAFETY: entries below `sp` were written.
        let n = &nodes[unsafe { stack[sp].assume_init() } as usize];
        if n.hit(r, tnear, *tfar).is_none() {
            continue;
        }
        if n.is_leaf() {
            leaf(n.offset, n.count(), tfar);
        } else {
            let (near, far) = ordered_children(n, r);
            stack[sp].write(far);
            stack[sp + 1].write(near);
            sp += 2;
        }
    }
}

/// Any-hit traversal: returns true as soon as `leaf(first, count)` reports a hit.
#[inline]
pub fn any(
    nodes: &[Node],
    r: &RayPre,
    tnear: f32,
    tfar: f32,
    mut leaf: impl FnMut(u32, u32) -> bool,
) -> bool {
    // Not zero-filled (see `traverse_wide`): only entries below `sp` are read.
    let mut stack = [MaybeUninit::<u32>::uninit(); BINARY_STACK];
    stack[0].write(0);
    let mut sp = 1;
    while sp > 0 {
        sp -= 1;
        // SAFETY: entries below `sp` were written.
        let n = &nodes[unsafe { stack[sp].assume_init() } as usize];
        if n.hit(r, tnear, tfar).is_none() {
            continue;
        }
        if n.is_leaf() {
            if leaf(n.offset, n.count()) {
                return true;
            }
        } else {
            let (near, far) = ordered_children(n, r);
            stack[sp].write(far);
            stack[sp + 1].write(near);
            sp += 2;
        }
    }
    false
}

/// Packet traversal over rays `first..q.len`. A node is entered with the index of the first
/// active ray that hits it; `leaf(q, prim_first, prim_count, ray_first)` then handles rays from
/// that index on. Traversal order follows the first active ray's direction. When `any_hit`,
/// the walk ends once no ray is left active.
pub fn packet(
    nodes: &[Node],
    q: &mut PacketQuery,
    first: usize,
    any_hit: bool,
    mut leaf: impl FnMut(&mut PacketQuery, u32, u32, usize),
) {
    let mut stack = [(0u32, 0u32); BINARY_STACK];
    stack[0] = (0, first as u32);
    let mut sp = 1;
    while sp > 0 {
        sp -= 1;
        let (ni, from) = stack[sp];
        let n = &nodes[ni as usize];
        let Some(f) = (from as usize..q.len)
            .find(|&i| q.active(i) && n.hit(&q.ray(i), q.tnear[i], q.t[i]).is_some())
        else {
            continue;
        };
        if n.is_leaf() {
            leaf(q, n.offset, n.count(), f);
            if any_hit && !(first..q.len).any(|i| q.active(i)) {
                return;
            }
        } else {
            let (near, far) = ordered_children(n, &q.ray(f));
            stack[sp] = (far, f as u32);
            stack[sp + 1] = (near, f as u32);
            sp += 2;
        }
    }
}
