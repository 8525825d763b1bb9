//! Conservative widening of ray intervals in box tests, shared by every box and frustum test
//! so that rounding never culls a box a ray touches (watertightness at flat and axis-aligned
//! geometry).

/// A box's exit distance is widened by `1 + 2 gamma(3)` away from zero (Ize, "Robust BVH Ray
/// Traversal", 2013): the slab distances carry at most three roundings.
pub(crate) const WIDEN: f32 =
    1.0 + 2.0 * (3.0 * f32::EPSILON * 0.5) / (1.0 - 3.0 * f32::EPSILON * 0.5);

/// The ray's far limit `t` as box tests use it, widened by 2^-19 away from zero
/// (`widen_t`). A box's entry and a triangle's distance are computed with different
/// roundings, so a triangle lying on a flat box's face can be at `tt < t` while the box's
/// entry rounds above `t`: culling by the exact `t` lost the nearer of two nearly coincident
/// triangles whenever the farther was found first. Triangle tests keep the exact `t`.
pub(crate) const WIDEN_T: f32 = 1.0 + 1.0 / 524_288.0;

/// `t` widened away from zero by `WIDEN_T` (infinities stay).
#[inline(always)]
pub(crate) fn widen_t(t: f32) -> f32 {
    (t * WIDEN_T).max(t * (2.0 - WIDEN_T))
}

/// A box's exit distance widened away from zero by `WIDEN`: a negative exit (a box behind
/// the origin, `tnear < 0`) must grow too, or flat boxes behind the origin are culled.
#[inline(always)]
pub(crate) fn widen_exit(exit: f32) -> f32 {
    (exit * WIDEN).max(exit * (2.0 - WIDEN))
}
