//! The kd-tree's cost model for builds (Wald and Havran 2006; reference 5.1.1): the SAH with
//! the empty-space bonus, and leaves costed by the SIMD blocks their triangles fill.

/// Cost of one traversal step, relative to testing one block of eight triangles at once.
const TRAVERSAL: f64 = 0.5;
/// Cost per block of a leaf (the kernel tests eight triangles together).
const BLOCK: f64 = 1.0;
/// Cost per triangle on top of its block (lanes are not quite free: the hit's reduction).
const LANE: f64 = 0.05;
/// A split that cuts off empty space costs this much less (the empty-space bonus, which
/// wraps objects in tight cells so rays leave empty space after one step).
const EMPTY_BONUS: f64 = 0.2;

/// Cost of intersecting a leaf of `n` triangles.
#[inline]
pub(super) fn leaf(n: usize) -> f64 {
    n.div_ceil(8) as f64 * BLOCK + n as f64 * LANE
}

/// Cost of a split whose children have relative areas `pl`, `pr` (to the parent's) and hold
/// `nl`, `nr` triangles.
#[inline]
pub(super) fn split(pl: f64, pr: f64, nl: usize, nr: usize) -> f64 {
    let c = TRAVERSAL + pl * leaf(nl) + pr * leaf(nr);
    if nl == 0 || nr == 0 {
        c * (1.0 - EMPTY_BONUS)
    } else {
        c
    }
}

/// Deepest level a build of `n` triangles splits to (the usual `8 + 1.3 log2 n`): past it,
/// splits mostly duplicate triangles.
pub(super) fn max_depth(n: usize) -> usize {
    let d = 8.0 + 1.3 * (n.max(1) as f64).log2();
    (d as usize).min(super::MAX_DEPTH)
}
