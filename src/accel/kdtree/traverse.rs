//! Single-ray traversal of the kd-tree: front to back with a stack of far cells (Havran's
//! recursive scheme made iterative; reference 5.1), stopping once the closest hit lies before
//! the next cell. Split distances carry three roundings, so each cell's interval is widened
//! at both ends: a ray visits every cell it touches.

use std::mem::MaybeUninit;

use super::node::KdNode;
use super::{lazy, KdTree, MAX_DEPTH};
use crate::accel::hit::ObjHit;
use crate::accel::isa::Isa;
use crate::accel::kernels::one_ray::{Kernel, Scalar};
use crate::accel::kernels::LANES;
use crate::accel::widen::widen_t;
use crate::geometry::TriangleMesh;
use crate::math::{Aabb, RayPre};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::*;
    use crate::accel::kernels::one_ray::Avx2;

    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn closest_avx2(
        t: &KdTree,
        mesh: &TriangleMesh,
        r: &RayPre,
        tnear: f32,
        hit: &mut ObjHit,
    ) -> bool {
        closest_with(t, mesh, r, tnear, hit, &mut Avx2)
    }

    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn any_avx2(
        t: &KdTree,
        mesh: &TriangleMesh,
        r: &RayPre,
        tnear: f32,
        tfar: f32,
    ) -> bool {
        any_with(t, mesh, r, tnear, tfar, &mut Avx2)
    }
}

/// Closest hit with `tnear < t < hit.t` in `t` over `mesh`; updates `hit`.
pub(super) fn closest(
    t: &KdTree,
    mesh: &TriangleMesh,
    r: &RayPre,
    tnear: f32,
    hit: &mut ObjHit,
) -> bool {
    match t.isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2` is only chosen when the CPU supports AVX2.
        Isa::Avx2 => unsafe { x86::closest_avx2(t, mesh, r, tnear, hit) },
        _ => closest_with(t, mesh, r, tnear, hit, &mut Scalar),
    }
}

/// Whether anything lies in `(tnear, tfar)`; stops at the first hit.
pub(super) fn any(t: &KdTree, mesh: &TriangleMesh, r: &RayPre, tnear: f32, tfar: f32) -> bool {
    match t.isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Isa::Avx2 => unsafe { x86::any_avx2(t, mesh, r, tnear, tfar) },
        _ => any_with(t, mesh, r, tnear, tfar, &mut Scalar),
    }
}

/// A far cell waiting on the stack, with the ray's interval in it.
#[derive(Clone, Copy)]
struct Entry {
    node: u32,
    tmin: f32,
    tmax: f32,
}

/// The cells waiting on one ray's traversal; at most one per level of the tree.
struct Stack {
    entries: [MaybeUninit<Entry>; MAX_DEPTH],
    len: usize,
}

impl Stack {
    #[inline(always)]
    fn new() -> Self {
        Self {
            entries: [const { MaybeUninit::uninit() }; MAX_DEPTH],
            len: 0,
        }
    }

    #[inline(always)]
    fn push(&mut self, node: usize, tmin: f32, tmax: f32) {
        debug_assert!(self.len < MAX_DEPTH);
        // SAFETY: a descent pushes at most once per level, and trees are at most `MAX_DEPTH`
        // levels deep (`cost::max_depth`).
        unsafe { self.entries.get_unchecked_mut(self.len) }.write(Entry {
            node: node as u32,
            tmin,
            tmax,
        });
        self.len += 1;
    }

    #[inline(always)]
    fn pop(&mut self) -> Option<Entry> {
        if self.len == 0 {
            return None;
        }
        self.len -= 1;
        // SAFETY: entries below `len` were written by `push`.
        Some(unsafe { self.entries.get_unchecked(self.len).assume_init() })
    }
}

/// The ray as the descent reads it: per axis (padded to four, so that an axis from a node's
/// two bits needs no bounds check) the origin, the reciprocal direction, and which child is
/// nearer.
struct KdRay {
    org: [f32; 4],
    inv: [f32; 4],
    /// Bit k: the direction's component k is negative, so the child above the plane is
    /// entered first.
    negative: u8,
    /// Bit k: the ray is parallel to axis k's planes (`RayPre::parallel`).
    parallel: u8,
}

impl KdRay {
    #[inline(always)]
    fn new(r: &RayPre) -> Self {
        let i = r.inv_dir;
        Self {
            org: [r.org.x, r.org.y, r.org.z, 0.0],
            inv: [i.x, i.y, i.z, 1.0],
            negative: (i.x < 0.0) as u8 | ((i.y < 0.0) as u8) << 1 | ((i.z < 0.0) as u8) << 2,
            parallel: r.parallel,
        }
    }
}

/// Relative margin of a split distance: above the error of its three roundings (`WIDEN`)
/// and of the addition that applies it.
/// What `descend` returns when the ray's way down ends in empty cells.
const EMPTY_LEAF: KdNode = KdNode::EMPTY;

pub(super) const SPLIT_MARGIN: f32 = 1.0 / 1_048_576.0;

/// The ray's interval in the box `b` within `(tnear, tfar)`, widened at both ends.
#[inline(always)]
fn enter(b: &Aabb, r: &RayPre, tnear: f32, tfar: f32) -> Option<(f32, f32)> {
    let (mut t0, mut t1) = (tnear, tfar);
    for k in 0..3 {
        if r.parallel & (1 << k) != 0 {
            if r.org[k] < b.min[k] || r.org[k] > b.max[k] {
                return None;
            }
            continue;
        }
        let a = (b.min[k] - r.org[k]) * r.inv_dir[k];
        let c = (b.max[k] - r.org[k]) * r.inv_dir[k];
        let (near, far) = (a.min(c), a.max(c));
        t0 = t0.max(near - near.abs() * SPLIT_MARGIN);
        t1 = t1.min(far + far.abs() * SPLIT_MARGIN);
    }
    (t0 <= t1).then_some((t0, t1))
}

/// Descends from `node` with the interval `[tmin, tmax]` to the nearest non-empty leaf the
/// ray reaches, pushing the far cells it passes; returns the leaf, or an empty one when the
/// ray's way down ends in empty cells. `PAR`: some axis of the ray is parallel (decided by
/// the origin's side instead of a distance).
#[inline(always)]
#[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(a > b)` is true for NaN, on purpose
fn descend<const PAR: bool>(
    t: &KdTree,
    r: &KdRay,
    mut node: usize,
    tmin: &mut f32,
    tmax: &mut f32,
    stack: &mut Stack,
) -> KdNode {
    loop {
        let n = t.node(node);
        if n.is_leaf() {
            return n;
        }
        let k = n.axis() & 3;
        let split = n.split();
        let below = n.below();
        let above = below + 1;
        if PAR && r.parallel & (1 << k) != 0 {
            // Parallel to the plane: the origin's side, or both when it lies in it.
            let o = r.org[k];
            node = if o < split {
                below
            } else if o > split {
                above
            } else {
                stack.push(above, *tmin, *tmax);
                below
            };
            continue;
        }
        let ts = (split - r.org[k]) * r.inv[k];
        let side = (r.negative >> k) as usize & 1;
        let (near, far) = (below + side, above - side);
        let empty = n.empty_children();
        let (near_empty, far_empty) = ((empty >> side) & 1 != 0, (empty >> (side ^ 1)) & 1 != 0);
        // An overflowed distance (NaN margins) visits both children with the interval as is.
        let e = ts.abs() * SPLIT_MARGIN;
        let (lo, hi) = (ts - e, ts + e);
        let needs_far = !(lo > *tmax);
        if !(*tmin > hi) && !near_empty {
            if needs_far && !far_empty {
                stack.push(far, if lo > *tmin { lo } else { *tmin }, *tmax);
            }
            node = near;
            if hi < *tmax {
                *tmax = hi;
            }
        } else {
            // Only the far child, or the near one is empty: on to the far one, if the ray
            // reaches it and it holds anything.
            if !needs_far || far_empty {
                return EMPTY_LEAF;
            }
            node = far;
            if lo > *tmin {
                *tmin = lo;
            }
        }
    }
}

#[inline(always)]
pub(super) fn closest_with<K: Kernel>(
    t: &KdTree,
    mesh: &TriangleMesh,
    r: &RayPre,
    tnear: f32,
    hit: &mut ObjHit,
    k: &mut K,
) -> bool {
    let Some((tmin, tmax)) = enter(&t.bounds, r, tnear, widen_t(hit.t)) else {
        return false;
    };
    let kr = KdRay::new(r);
    let at = Start { tnear, tmin, tmax };
    match (r.parallel != 0, !t.lazy.is_empty()) {
        (true, true) => closest_from::<K, true, true>(t, mesh, &kr, r, at, hit, k),
        (true, false) => closest_from::<K, true, false>(t, mesh, &kr, r, at, hit, k),
        (false, true) => closest_from::<K, false, true>(t, mesh, &kr, r, at, hit, k),
        (false, false) => closest_from::<K, false, false>(t, mesh, &kr, r, at, hit, k),
    }
}

/// Where a walk through a tree starts: the ray's `tnear`, and its interval in the tree's
/// root cell (the object's bounds, or a lazy cell's).
#[derive(Clone, Copy)]
struct Start {
    tnear: f32,
    tmin: f32,
    tmax: f32,
}

/// The closest hit from the root of `t` on. `LAZY`: the tree has lazy cells, whose subtrees
/// are walked the same way once built.
#[inline(always)]
fn closest_from<K: Kernel, const PAR: bool, const LAZY: bool>(
    t: &KdTree,
    mesh: &TriangleMesh,
    kr: &KdRay,
    r: &RayPre,
    at: Start,
    hit: &mut ObjHit,
    k: &mut K,
) -> bool {
    let Start {
        tnear,
        mut tmin,
        mut tmax,
    } = at;
    let mut stack = Stack::new();
    let mut node = 0;
    let mut found = false;
    loop {
        let leaf = descend::<PAR>(t, kr, node, &mut tmin, &mut tmax, &mut stack);
        if leaf.triangles() != 0 {
            if LAZY && leaf.is_lazy() {
                let cell = Start { tnear, tmin, tmax };
                found |= match t.cell_tree(leaf.cell(), mesh) {
                    Some(sub) => closest_from::<K, PAR, false>(sub, mesh, kr, r, cell, hit, k),
                    None => lazy::cell_closest(t, leaf.cell(), mesh, r, tnear, hit, k),
                };
            } else {
                let mut left = leaf.triangles();
                for b in t.leaf_blocks(leaf) {
                    found |= k.closest(b, left.min(LANES), r, tnear, hit);
                    left = left.saturating_sub(LANES);
                }
            }
        }
        // The next cell, unless the closest hit so far lies before it.
        let limit = widen_t(hit.t);
        loop {
            let Some(e) = stack.pop() else {
                return found;
            };
            if e.tmin <= limit {
                (node, tmin, tmax) = (e.node as usize, e.tmin, e.tmax.min(limit));
                break;
            }
        }
    }
}

#[inline(always)]
pub(super) fn any_with<K: Kernel>(
    t: &KdTree,
    mesh: &TriangleMesh,
    r: &RayPre,
    tnear: f32,
    tfar: f32,
    k: &mut K,
) -> bool {
    let Some((tmin, tmax)) = enter(&t.bounds, r, tnear, widen_t(tfar)) else {
        return false;
    };
    let kr = KdRay::new(r);
    let at = Start { tnear, tmin, tmax };
    match (r.parallel != 0, !t.lazy.is_empty()) {
        (true, true) => any_from::<K, true, true>(t, mesh, &kr, r, at, tfar, k),
        (true, false) => any_from::<K, true, false>(t, mesh, &kr, r, at, tfar, k),
        (false, true) => any_from::<K, false, true>(t, mesh, &kr, r, at, tfar, k),
        (false, false) => any_from::<K, false, false>(t, mesh, &kr, r, at, tfar, k),
    }
}

#[inline(always)]
fn any_from<K: Kernel, const PAR: bool, const LAZY: bool>(
    t: &KdTree,
    mesh: &TriangleMesh,
    kr: &KdRay,
    r: &RayPre,
    at: Start,
    tfar: f32,
    k: &mut K,
) -> bool {
    let Start {
        tnear,
        mut tmin,
        mut tmax,
    } = at;
    let mut stack = Stack::new();
    let mut node = 0;
    loop {
        let leaf = descend::<PAR>(t, kr, node, &mut tmin, &mut tmax, &mut stack);
        if LAZY && leaf.is_lazy() {
            let cell = Start { tnear, tmin, tmax };
            let hit = match t.cell_tree(leaf.cell(), mesh) {
                Some(sub) => any_from::<K, PAR, false>(sub, mesh, kr, r, cell, tfar, k),
                None => lazy::cell_any(t, leaf.cell(), mesh, r, tnear, tfar, k),
            };
            if hit {
                return true;
            }
        } else {
            let mut left = leaf.triangles();
            for b in t.leaf_blocks(leaf) {
                if k.any(b, left.min(LANES), r, tnear, tfar) {
                    return true;
                }
                left = left.saturating_sub(LANES);
            }
        }
        let Some(e) = stack.pop() else {
            return false;
        };
        (node, tmin, tmax) = (e.node as usize, e.tmin, e.tmax);
    }
}
