//! Single-ray traversal of the 8-wide BVH with the box test of all eight children in one go,
//! in the instruction set chosen at run time (AVX2, SSE2 (two halves), or scalar). Every path
//! performs the same IEEE operations in the same order (no fused multiply-add), so all give
//! bit-identical results. Children are visited nearest first (ordered by entry distance).

use std::mem::MaybeUninit;

use super::built::WIDE_STACK;
use super::wide::{is_leaf, leaf_range, WideBvh, WideNode, EMPTY, WIDTH};
use crate::accel::hit::ObjHit;
use crate::accel::isa::Isa;
use crate::accel::kernels::one_ray::{self, Accept, Filtered, Kernel};
use crate::accel::kernels::TriBlock;
use crate::accel::widen::{widen_exit, widen_t};
use crate::math::RayPre;

/// Per-ray values for the box test, splatted once.
pub(crate) struct BoxRay {
    org: [f32; 3],
    inv: [f32; 3],
    /// Axes decided by containment (`RayPre::parallel`).
    parallel: u8,
    /// Byte offsets in a `WideNode` of each axis' near and far planes: `min` for a positive
    /// direction, `max` for a negative one. Since `min <= max`, `(near - o) * inv` is exactly
    /// `min(a, b)` of the two slab distances, so the AVX2 test skips the min/max per axis
    /// and still matches the other paths bit for bit (empty slots, at +infinity on both
    /// sides, also come out the same).
    near: [usize; 3],
    far: [usize; 3],
}

/// Entry distances of the eight children into `t` and a bit mask of those hit within
/// `(tnear, tfar)`. Both must be finite (callers clamp them to `+-f32::MAX`): empty slots sit
/// at +infinity and must compare as missed whatever the ray's direction.
pub(crate) trait BoxTest {
    /// `PAR`: some axis of the ray may be parallel (`BoxRay::parallel`); without it, the
    /// test skips the per-axis check (most rays, and one branch per axis and node).
    fn hits<const PAR: bool>(
        n: &WideNode,
        r: &BoxRay,
        tnear: f32,
        tfar: f32,
        t: &mut [f32; WIDTH],
    ) -> u32;
}

struct Scalar;
impl BoxTest for Scalar {
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // lane i of several SoA arrays
    fn hits<const PAR: bool>(
        n: &WideNode,
        r: &BoxRay,
        tnear: f32,
        tfar: f32,
        t: &mut [f32; WIDTH],
    ) -> u32 {
        let mut mask = 0;
        for i in 0..WIDTH {
            let mut lo = tnear;
            let mut hi = tfar;
            let mut exit = f32::INFINITY;
            let mut outside = false;
            for k in 0..3 {
                if PAR && r.parallel & (1 << k) != 0 {
                    outside |= r.org[k] < n.min[k][i] || r.org[k] > n.max[k][i];
                    continue;
                }
                let a = (n.min[k][i] - r.org[k]) * r.inv[k];
                let b = (n.max[k][i] - r.org[k]) * r.inv[k];
                lo = lo.max(a.min(b));
                exit = exit.min(a.max(b));
            }
            hi = hi.min(widen_exit(exit));
            t[i] = lo;
            mask |= ((lo <= hi && !outside) as u32) << i;
        }
        mask
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use x86::{any_avx2, any_from_avx2, closest_avx2, closest_from_avx2, Avx2};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::*;
    use crate::accel::widen::WIDEN;
    use std::arch::x86_64::*;

    /// Note on operand order: `min_ps(a, b)` returns `b` when either is NaN; no NaN can occur
    /// here (finite origins, finite reciprocals, boxes finite or at +infinity), so these match
    /// `f32::min`/`max` exactly.
    pub struct Sse2;
    impl BoxTest for Sse2 {
        #[inline(always)]
        fn hits<const PAR: bool>(
            n: &WideNode,
            r: &BoxRay,
            tnear: f32,
            tfar: f32,
            t: &mut [f32; WIDTH],
        ) -> u32 {
            // SAFETY: SSE2 is part of x86_64; loads stay inside the node's arrays.
            unsafe {
                let mut mask = 0;
                for half in 0..2 {
                    let o = half * 4;
                    let mut lo = _mm_set1_ps(tnear);
                    let mut exit = _mm_set1_ps(f32::INFINITY);
                    let mut outside = _mm_setzero_ps();
                    for k in 0..3 {
                        let ok = _mm_set1_ps(r.org[k]);
                        let (mn, mx) = (
                            _mm_loadu_ps(n.min[k].as_ptr().add(o)),
                            _mm_loadu_ps(n.max[k].as_ptr().add(o)),
                        );
                        if PAR && r.parallel & (1 << k) != 0 {
                            outside = _mm_or_ps(
                                outside,
                                _mm_or_ps(_mm_cmplt_ps(ok, mn), _mm_cmpgt_ps(ok, mx)),
                            );
                            continue;
                        }
                        let ik = _mm_set1_ps(r.inv[k]);
                        let a = _mm_mul_ps(_mm_sub_ps(mn, ok), ik);
                        let b = _mm_mul_ps(_mm_sub_ps(mx, ok), ik);
                        lo = _mm_max_ps(lo, _mm_min_ps(a, b));
                        exit = _mm_min_ps(exit, _mm_max_ps(a, b));
                    }
                    let wide = _mm_max_ps(
                        _mm_mul_ps(exit, _mm_set1_ps(WIDEN)),
                        _mm_mul_ps(exit, _mm_set1_ps(2.0 - WIDEN)),
                    );
                    let hi = _mm_min_ps(_mm_set1_ps(tfar), wide);
                    _mm_storeu_ps(t.as_mut_ptr().add(o), lo);
                    mask |=
                        (_mm_movemask_ps(_mm_andnot_ps(outside, _mm_cmple_ps(lo, hi))) as u32) << o;
                }
                mask
            }
        }
    }

    pub struct Avx2;
    impl BoxTest for Avx2 {
        #[inline(always)]
        fn hits<const PAR: bool>(
            n: &WideNode,
            r: &BoxRay,
            tnear: f32,
            tfar: f32,
            t: &mut [f32; WIDTH],
        ) -> u32 {
            // SAFETY: only reached through `*_avx2` entry points, which require AVX2; the node
            // is 32-byte aligned and each array holds exactly eight floats.
            unsafe {
                let mut lo = _mm256_set1_ps(tnear);
                let mut exit = _mm256_set1_ps(f32::INFINITY);
                let mut outside = _mm256_setzero_ps();
                let base = n as *const WideNode as *const u8;
                for k in 0..3 {
                    let ok = _mm256_set1_ps(r.org[k]);
                    if PAR && r.parallel & (1 << k) != 0 {
                        let (mn, mx) = (
                            _mm256_load_ps(n.min[k].as_ptr()),
                            _mm256_load_ps(n.max[k].as_ptr()),
                        );
                        outside = _mm256_or_ps(
                            outside,
                            _mm256_or_ps(
                                _mm256_cmp_ps::<_CMP_LT_OQ>(ok, mn),
                                _mm256_cmp_ps::<_CMP_GT_OQ>(ok, mx),
                            ),
                        );
                        continue;
                    }
                    // Near and far planes by the direction's sign (see `BoxRay::near`).
                    let near = _mm256_load_ps(base.add(r.near[k]) as *const f32);
                    let far = _mm256_load_ps(base.add(r.far[k]) as *const f32);
                    let ik = _mm256_set1_ps(r.inv[k]);
                    lo = _mm256_max_ps(lo, _mm256_mul_ps(_mm256_sub_ps(near, ok), ik));
                    exit = _mm256_min_ps(exit, _mm256_mul_ps(_mm256_sub_ps(far, ok), ik));
                }
                let hi = _mm256_min_ps(
                    _mm256_set1_ps(tfar),
                    _mm256_max_ps(
                        _mm256_mul_ps(exit, _mm256_set1_ps(WIDEN)),
                        _mm256_mul_ps(exit, _mm256_set1_ps(2.0 - WIDEN)),
                    ),
                );
                _mm256_storeu_ps(t.as_mut_ptr(), lo);
                _mm256_movemask_ps(_mm256_andnot_ps(
                    outside,
                    _mm256_cmp_ps::<_CMP_LE_OQ>(lo, hi),
                )) as u32
            }
        }
    }

    #[target_feature(enable = "avx2")]
    pub unsafe fn closest_avx2(w: &WideBvh, r: &RayPre, tnear: f32, hit: &mut ObjHit) -> bool {
        closest_from_avx2(w, w.root, r, tnear, hit)
    }

    #[target_feature(enable = "avx2")]
    pub unsafe fn any_avx2(w: &WideBvh, r: &RayPre, tnear: f32, tfar: f32) -> bool {
        any_from_avx2(w, w.root, r, tnear, tfar)
    }

    /// [`closest_avx2`] in the subtree of `root` only (a node of `w`, or `EMPTY`).
    #[target_feature(enable = "avx2")]
    pub unsafe fn closest_from_avx2(
        w: &WideBvh,
        root: u32,
        r: &RayPre,
        tnear: f32,
        hit: &mut ObjHit,
    ) -> bool {
        if r.parallel != 0 {
            closest_with::<Avx2, _, true>(w, root, r, tnear, hit, &mut one_ray::Avx2)
        } else {
            closest_with::<Avx2, _, false>(w, root, r, tnear, hit, &mut one_ray::Avx2)
        }
    }

    /// [`any_avx2`] in the subtree of `root` only (a node of `w`, or `EMPTY`).
    #[target_feature(enable = "avx2")]
    pub unsafe fn any_from_avx2(w: &WideBvh, root: u32, r: &RayPre, tnear: f32, tfar: f32) -> bool {
        if r.parallel != 0 {
            any_with::<Avx2, _, true>(w, root, r, tnear, tfar, &mut one_ray::Avx2)
        } else {
            any_with::<Avx2, _, false>(w, root, r, tnear, tfar, &mut one_ray::Avx2)
        }
    }

    /// `walk_closest` with the AVX2 box test; the leaf handler (the top level's instance
    /// visit, object traversal included) is compiled for AVX2 with it.
    ///
    /// # Safety
    /// As `closest_leaves`, on a CPU with AVX2.
    #[target_feature(enable = "avx2")]
    pub unsafe fn closest_leaves_avx2(
        nodes: &[WideNode],
        root: u32,
        r: &RayPre,
        tnear: f32,
        tfar: &mut f32,
        leaf: impl FnMut(u32, &mut f32),
    ) {
        // SAFETY: the caller's contract.
        unsafe {
            if r.parallel != 0 {
                walk_closest::<Avx2, true>(nodes, root, r, tnear, tfar, leaf)
            } else {
                walk_closest::<Avx2, false>(nodes, root, r, tnear, tfar, leaf)
            }
        }
    }

    /// `walk_any` with the AVX2 box test.
    ///
    /// # Safety
    /// As `closest_leaves`, on a CPU with AVX2.
    #[target_feature(enable = "avx2")]
    pub unsafe fn any_leaves_avx2(
        nodes: &[WideNode],
        root: u32,
        r: &RayPre,
        tnear: f32,
        tfar: f32,
        leaf: impl FnMut(u32) -> bool,
    ) -> bool {
        // SAFETY: the caller's contract.
        unsafe {
            if r.parallel != 0 {
                walk_any::<Avx2, true>(nodes, root, r, tnear, tfar, leaf)
            } else {
                walk_any::<Avx2, false>(nodes, root, r, tnear, tfar, leaf)
            }
        }
    }
}

impl WideBvh {
    /// Block `i`, unchecked: traversal follows references the collapse wrote, always in
    /// range (the fields are crate-private, so no one else writes them). Checked in debug
    /// builds.
    #[inline(always)]
    fn block(&self, i: usize) -> &TriBlock {
        debug_assert!(i < self.blocks.len());
        // SAFETY: as above.
        unsafe { self.blocks.get_unchecked(i) }
    }
}

/// Closest hit with `tnear < t < hit.t`; updates `hit` and returns whether one was found.
pub fn closest(isa: Isa, w: &WideBvh, r: &RayPre, tnear: f32, hit: &mut ObjHit) -> bool {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2` is only chosen when the CPU supports AVX2.
        Isa::Avx2 => unsafe { x86::closest_avx2(w, r, tnear, hit) },
        #[cfg(target_arch = "x86_64")]
        Isa::Sse2 => {
            closest_with::<x86::Sse2, _, true>(w, w.root, r, tnear, hit, &mut one_ray::Scalar)
        }
        _ => closest_with::<Scalar, _, true>(w, w.root, r, tnear, hit, &mut one_ray::Scalar),
    }
}

/// Whether anything lies in `(tnear, tfar)`; stops at the first hit.
pub fn any(isa: Isa, w: &WideBvh, r: &RayPre, tnear: f32, tfar: f32) -> bool {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Isa::Avx2 => unsafe { x86::any_avx2(w, r, tnear, tfar) },
        #[cfg(target_arch = "x86_64")]
        Isa::Sse2 => {
            any_with::<x86::Sse2, _, true>(w, w.root, r, tnear, tfar, &mut one_ray::Scalar)
        }
        _ => any_with::<Scalar, _, true>(w, w.root, r, tnear, tfar, &mut one_ray::Scalar),
    }
}

/// `closest` for an object with a hit filter: every candidate goes to `accept`
/// (`one_ray::Filtered`). The box test is SSE2 (or scalar): the filter's call dominates.
pub fn closest_filtered(
    w: &WideBvh,
    r: &RayPre,
    tnear: f32,
    hit: &mut ObjHit,
    accept: &mut Accept,
) -> bool {
    let mut k = Filtered { accept };
    #[cfg(target_arch = "x86_64")]
    return closest_with::<x86::Sse2, _, true>(w, w.root, r, tnear, hit, &mut k);
    #[cfg(not(target_arch = "x86_64"))]
    return closest_with::<Scalar, _, true>(w, w.root, r, tnear, hit, &mut k);
}

/// `any` for an object with a hit filter: true once `accept` takes a candidate.
pub fn any_filtered(w: &WideBvh, r: &RayPre, tnear: f32, tfar: f32, accept: &mut Accept) -> bool {
    let mut k = Filtered { accept };
    #[cfg(target_arch = "x86_64")]
    return any_with::<x86::Sse2, _, true>(w, w.root, r, tnear, tfar, &mut k);
    #[cfg(not(target_arch = "x86_64"))]
    return any_with::<Scalar, _, true>(w, w.root, r, tnear, tfar, &mut k);
}

#[inline(always)]
pub(crate) fn box_ray(r: &RayPre) -> BoxRay {
    box_ray_of(r.org.to_array(), r.inv_dir.to_array(), r.parallel)
}

/// `box_ray` from a ray's origin, reciprocal direction and parallel axes.
#[inline(always)]
pub(crate) fn box_ray_of(org: [f32; 3], inv: [f32; 3], parallel: u8) -> BoxRay {
    const MAX: usize = std::mem::offset_of!(WideNode, max);
    let plane = |k: usize, far: bool| k * 4 * WIDTH + if (inv[k] < 0.0) != far { MAX } else { 0 };
    BoxRay {
        org,
        inv,
        parallel,
        near: [0, 1, 2].map(|k| plane(k, false)),
        far: [0, 1, 2].map(|k| plane(k, true)),
    }
}

/// Orders the hit children of `n` by entry distance: returns the nearest and pushes the others
/// farthest first, so that they are visited in order (`FAR`: the reverse, farthest first).
/// One hit, the common case deep in the tree, touches no stack. Ties keep the higher lane
/// first, identically on every instruction set.
#[inline(always)]
fn descend<const FAR: bool>(
    n: &WideNode,
    mask: u32,
    t: &[f32; WIDTH],
    stack: &mut [MaybeUninit<(u32, f32)>],
    sp: &mut usize,
) -> u32 {
    let before = |a: f32, b: f32| if FAR { a > b } else { a < b };
    let i = mask.trailing_zeros() as usize;
    let rest = mask & (mask - 1);
    if rest == 0 {
        return n.child[i];
    }
    let j = rest.trailing_zeros() as usize;
    if rest & (rest - 1) == 0 {
        let (near, far) = if before(t[i], t[j]) { (i, j) } else { (j, i) };
        stack[*sp].write((n.child[far], t[far]));
        *sp += 1;
        return n.child[near];
    }
    // Three or more: insertion sort, farthest first.
    let mut order = [(0u32, 0f32); WIDTH];
    let mut k = 0;
    let mut m = mask;
    while m != 0 {
        let i = m.trailing_zeros() as usize;
        m &= m - 1;
        let e = (n.child[i], t[i]);
        let mut j = k;
        while j > 0 && before(order[j - 1].1, e.1) {
            order[j] = order[j - 1];
            j -= 1;
        }
        order[j] = e;
        k += 1;
    }
    for (slot, e) in stack[*sp..*sp + k - 1].iter_mut().zip(&order[..k - 1]) {
        slot.write(*e);
    }
    *sp += k - 1;
    order[k - 1].0
}

/// Closest-hit walk of the wide nodes from `root`: `leaf(reference, tfar)` handles a leaf and
/// lowers `tfar` when it finds a closer hit, which then culls the boxes beyond it.
///
/// # Safety
/// `nodes` and `root` come from one `collapse_nodes`: every reference is in range.
#[inline(always)]
unsafe fn walk_closest<B: BoxTest, const PAR: bool>(
    nodes: &[WideNode],
    root: u32,
    r: &RayPre,
    tnear: f32,
    tfar: &mut f32,
    mut leaf: impl FnMut(u32, &mut f32),
) {
    let br = box_ray(r);
    // Not zero-filled: a few kilobytes per ray would cost more than the traversal of a small
    // mesh. Only entries below `sp` are ever read.
    let mut stack = [MaybeUninit::<(u32, f32)>::uninit(); WIDE_STACK];
    let mut sp = 0;
    let mut t = [0f32; WIDTH];
    let mut node = root;
    // The box tests' limits: `tnear` is fixed, and the far one changes only at leaves.
    let near = tnear.max(-f32::MAX);
    let mut far = widen_t(*tfar).min(f32::MAX);
    loop {
        if is_leaf(node) {
            leaf(node, tfar);
            far = widen_t(*tfar).min(f32::MAX);
        } else {
            debug_assert!((node as usize) < nodes.len());
            // SAFETY: the caller's contract.
            let n = unsafe { nodes.get_unchecked(node as usize) };
            let mask = B::hits::<PAR>(n, &br, near, far, &mut t);
            if mask != 0 {
                node = descend::<false>(n, mask, &t, &mut stack, &mut sp);
                continue;
            }
        }
        // The next entry still nearer than the closest hit so far.
        loop {
            if sp == 0 {
                return;
            }
            sp -= 1;
            // SAFETY: entries below `sp` were written by `descend`.
            let (next, entry) = unsafe { stack[sp].assume_init() };
            if entry <= far {
                node = next;
                break;
            }
        }
    }
}

/// Any-hit walk of the wide nodes from `root`: true as soon as `leaf(reference)` is.
///
/// # Safety
/// As `walk_closest`.
#[inline(always)]
unsafe fn walk_any<B: BoxTest, const PAR: bool>(
    nodes: &[WideNode],
    root: u32,
    r: &RayPre,
    tnear: f32,
    tfar: f32,
    mut leaf: impl FnMut(u32) -> bool,
) -> bool {
    let br = box_ray(r);
    let (near, far) = (tnear.max(-f32::MAX), widen_t(tfar).min(f32::MAX));
    let mut stack = [MaybeUninit::<(u32, f32)>::uninit(); WIDE_STACK];
    let mut sp = 0;
    let mut t = [0f32; WIDTH];
    let mut node = root;
    loop {
        if is_leaf(node) {
            if leaf(node) {
                return true;
            }
        } else {
            debug_assert!((node as usize) < nodes.len());
            // SAFETY: the caller's contract.
            let n = unsafe { nodes.get_unchecked(node as usize) };
            // Shadow rays start on a surface and run to a light: the boxes around the
            // origin are always entered but rarely hold the occluder (the origin's own
            // triangle lies before `tnear`), so the farthest child goes first. Callgrind,
            // instructions per shadow ray of a 512x512 view, lane order / nearest first /
            // farthest first: bunny 1,722 / 2,066 / 1,679, armadillo 1,796 / - / 1,656.
            let m = B::hits::<PAR>(n, &br, near, far, &mut t);
            if m != 0 {
                node = descend::<true>(n, m, &t, &mut stack, &mut sp);
                continue;
            }
        }
        if sp == 0 {
            return false;
        }
        sp -= 1;
        // SAFETY: entries below `sp` were written by `descend`.
        node = unsafe { stack[sp].assume_init() }.0;
    }
}

#[inline(always)]
fn closest_with<B: BoxTest, K: Kernel, const PAR: bool>(
    w: &WideBvh,
    root: u32,
    r: &RayPre,
    tnear: f32,
    hit: &mut ObjHit,
    k: &mut K,
) -> bool {
    if root == EMPTY {
        return false;
    }
    let mut found = false;
    let mut tfar = hit.t;
    let leaf = |node: u32, tfar: &mut f32| {
        let (block, count) = leaf_range(node);
        if k.closest(w.block(block), count, r, tnear, hit) {
            found = true;
            *tfar = hit.t;
        }
    };
    // SAFETY: a `WideBvh`'s nodes and root come from its collapse.
    unsafe { walk_closest::<B, PAR>(&w.nodes, root, r, tnear, &mut tfar, leaf) };
    found
}

#[inline(always)]
fn any_with<B: BoxTest, K: Kernel, const PAR: bool>(
    w: &WideBvh,
    root: u32,
    r: &RayPre,
    tnear: f32,
    tfar: f32,
    k: &mut K,
) -> bool {
    if root == EMPTY {
        return false;
    }
    let leaf = |node: u32| {
        let (block, count) = leaf_range(node);
        k.any(w.block(block), count, r, tnear, tfar)
    };
    // SAFETY: as in `closest_with`.
    unsafe { walk_any::<B, PAR>(&w.nodes, root, r, tnear, tfar, leaf) }
}

/// Closest-hit walk of a wide tree whose leaves are not triangle blocks (the top level's):
/// `leaf(first, count, tfar)` handles leaf `(first, count)` (`wide::leaf_range`) and lowers
/// `tfar` when it finds a closer hit. The box test in the widest instruction set of `isa`.
///
/// # Safety
/// `nodes` and `root` come from one `collapse_nodes` (`root` not `EMPTY`).
#[inline]
pub(crate) unsafe fn closest_leaves(
    isa: Isa,
    nodes: &[WideNode],
    root: u32,
    r: &RayPre,
    tnear: f32,
    tfar: &mut f32,
    mut leaf: impl FnMut(usize, usize, &mut f32),
) {
    let leaf = |node: u32, tfar: &mut f32| {
        let (first, count) = leaf_range(node);
        leaf(first, count, tfar)
    };
    // SAFETY (all arms): the caller's contract; `Isa::Avx2` only where the CPU has AVX2.
    match isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { x86::closest_leaves_avx2(nodes, root, r, tnear, tfar, leaf) },
        #[cfg(target_arch = "x86_64")]
        Isa::Sse2 => unsafe { walk_closest::<x86::Sse2, true>(nodes, root, r, tnear, tfar, leaf) },
        _ => unsafe { walk_closest::<Scalar, true>(nodes, root, r, tnear, tfar, leaf) },
    }
}

/// Any-hit walk of a wide tree whose leaves are not triangle blocks: true as soon as
/// `leaf(first, count)` is.
///
/// # Safety
/// As `closest_leaves`.
#[inline]
pub(crate) unsafe fn any_leaves(
    isa: Isa,
    nodes: &[WideNode],
    root: u32,
    r: &RayPre,
    tnear: f32,
    tfar: f32,
    mut leaf: impl FnMut(usize, usize) -> bool,
) -> bool {
    let leaf = |node: u32| {
        let (first, count) = leaf_range(node);
        leaf(first, count)
    };
    // SAFETY (all arms): as in `closest_leaves`.
    match isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { x86::any_leaves_avx2(nodes, root, r, tnear, tfar, leaf) },
        #[cfg(target_arch = "x86_64")]
        Isa::Sse2 => unsafe { walk_any::<x86::Sse2, true>(nodes, root, r, tnear, tfar, leaf) },
        _ => unsafe { walk_any::<Scalar, true>(nodes, root, r, tnear, tfar, leaf) },
    }
}
