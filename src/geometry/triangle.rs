//! Watertight ray-triangle intersection (Woop, Benthin, Wald, "Watertight Ray/Triangle
//! Intersection", JCGT 2013). The triangle is translated to the ray origin, sheared so the ray
//! becomes the +z axis, and tested with 2D edge functions. Edge functions of shared edges are
//! computed from the same values with opposite sign, so a ray cannot slip between two
//! triangles.
//!
//! The paper re-evaluates only exact zeros in double precision, from the single-precision
//! translated vertices. But the translation itself rounds: a triangle small against its
//! distance from the origin snaps to a coarse grid, and the ray may then pass through a
//! vertex (or on the wrong side of an edge) that it misses in exact arithmetic. So every edge
//! function is compared with a bound on its rounding error ([`edge_error_bound`], a filter in
//! the manner of Shewchuk's adaptive predicates): when one is within the bound, the whole test
//! is redone in double precision from the original vertices and ray ([`intersect_exact`]).
//! Outside the bound the single-precision sign is the exact one, so an edge's sign is the
//! same whichever path a triangle takes, and shared edges stay watertight.

use crate::math::{RayPre, Vec3};

/// Hit on one triangle: distance along the ray direction and barycentrics of `v1`, `v2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriHit {
    pub t: f32,
    pub u: f32,
    pub v: f32,
}

/// Intersects the ray with triangle `(v0, v1, v2)`; both faces count. Returns a hit only for
/// `tnear < t < tfar`. Degenerate (zero-area) triangles are never hit.
#[inline]
pub fn intersect_triangle(
    r: &RayPre,
    v0: Vec3,
    v1: Vec3,
    v2: Vec3,
    tnear: f32,
    tfar: f32,
) -> Option<TriHit> {
    let [kx, ky, kz] = [r.k[0] as usize, r.k[1] as usize, r.k[2] as usize];
    let a = v0 - r.org;
    let b = v1 - r.org;
    let c = v2 - r.org;
    let (sx, sy, sz) = (r.s.x, r.s.y, r.s.z);
    let ax = a[kx] - sx * a[kz];
    let ay = a[ky] - sy * a[kz];
    let bx = b[kx] - sx * b[kz];
    let by = b[ky] - sy * b[kz];
    let cx = c[kx] - sx * c[kz];
    let cy = c[ky] - sy * c[kz];

    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    let bound = edge_error_bound(
        ((ax.abs() + ay.abs()) + (bx.abs() + by.abs())) + (cx.abs() + cy.abs()),
        (a[kz].abs() + b[kz].abs()) + c[kz].abs(),
        ShearBound::of(r),
    );
    // `!(x > bound)` is also true for NaN.
    if !(u.abs() > bound && v.abs() > bound && w.abs() > bound) {
        return intersect_exact(r, v0, v1, v2, tnear, tfar);
    }
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    let num = u * a[kz] + v * b[kz] + w * c[kz];
    // Past single precision's range (the numerator is an area times a distance: triangles
    // about 1e13 across and larger), the exact test decides; `!(x < inf)` is true for NaN.
    if !(det.abs() < f32::INFINITY && num.abs() < f32::INFINITY) {
        return intersect_exact(r, v0, v1, v2, tnear, tfar);
    }
    let inv_det = 1.0 / det;
    // The shear's scale `sz` last: `u a_z sz` can overflow where `t` does not.
    let t = num * inv_det * sz;
    if !(t > tnear && t < tfar) {
        return None;
    }
    Some(TriHit {
        t,
        u: v * inv_det,
        v: w * inv_det,
    })
}

/// Unit roundoff of single precision.
const U32: f32 = f32::EPSILON / 2.0;

/// A bound on the rounding error of the single-precision edge functions of one triangle, from
/// the sum `s` of the absolute sheared coordinates `|x| + |y|` of its three vertices, the sum
/// `z` of their absolute translated `z` (unscaled) and the ray's largest shear constant
/// `sigma = max(|Sx|, |Sy|)` (at most 1). To first order in the unit roundoff `u`, a sheared
/// coordinate `X` is off by at most `2u |X| + 4u sigma |z|` (translation, shear constant,
/// product and difference round once each), so the edge function `Cx By - Cy Bx` is off by at
/// most `6u (|Cx By| + |Cy Bx|) + 4u sigma (|zc| Sb + |zb| Sc) <= u s (1.5 s + 4 sigma z)`.
/// This takes `4u (s + 4 sigma z)(s + 2^-20 sigma z)`: at least 2.6 times that, a
/// second-order term, and a floor `EDGE_FLOOR` = 2^-80 below which the triangle takes the
/// exact test, distance included. The floor is for the distance: its numerator
/// `u a_z + v b_z + w c_z` is an edge function times a translated `z`, and each product that
/// underflows into subnormals loses up to 2^-150. Divided by the determinant (above three
/// floors on this path) that is at most 2^-70 along the dominant axis, while the triangle's
/// farthest coordinate from the origin is at least `sqrt(2^-80 / 8) = 2^-41.5` (an edge
/// function is at most 8 times its square), whose ulp is 2^-65: the loss stays below a tenth
/// of an ulp. (With a floor of 2^-100, distances to triangles 1e-15 across were several
/// percent off.) Every SIMD triangle kernel computes the bound with these operations in this
/// order (the ray's two constants precomputed as in [`ShearBound`]), so each path takes the
/// same lanes to the exact test.
#[inline(always)]
pub fn edge_error_bound(s: f32, z: f32, k: ShearBound) -> f32 {
    ((s + z * k.first) * (s + z * k.second)) * EDGE_SCALE + EDGE_FLOOR
}

/// A ray's constants in [`edge_error_bound`]: `4 sigma` and `2^-20 sigma`.
#[derive(Clone, Copy, Debug)]
pub struct ShearBound {
    pub first: f32,
    pub second: f32,
}

impl ShearBound {
    #[inline(always)]
    pub fn of(r: &RayPre) -> Self {
        Self::from_shear(r.s.x, r.s.y)
    }

    /// From the shear constants `Sx, Sy`; the SIMD kernels do the same lane by lane.
    #[inline(always)]
    pub fn from_shear(sx: f32, sy: f32) -> Self {
        let sigma = sx.abs().max(sy.abs());
        Self {
            first: sigma * 4.0,
            second: sigma * EDGE_SECOND_ORDER,
        }
    }
}

/// [`edge_error_bound`]'s scale `4u = 2^-22` and second-order factor `2^-20`, and its floor
/// 2^-80.
pub(crate) const EDGE_SCALE: f32 = 4.0 * U32;
pub(crate) const EDGE_SECOND_ORDER: f32 = 16.0 * U32;
pub(crate) const EDGE_FLOOR: f32 = 8.271_806e-25;

/// The watertight test in double precision from the original vertices and ray: the
/// translation is exact there (a difference of two floats), and the shear and edge functions
/// round about 2^29 times less than in single precision, far below [`edge_error_bound`]. Taken
/// only when a single-precision edge function is within that bound of zero (rays that pass
/// within a few ulps of an edge or a vertex). Barycentrics and `t` come from the same values.
#[cold]
#[inline(never)]
pub fn intersect_exact(
    r: &RayPre,
    v0: Vec3,
    v1: Vec3,
    v2: Vec3,
    tnear: f32,
    tfar: f32,
) -> Option<TriHit> {
    let [kx, ky, kz] = [r.k[0] as usize, r.k[1] as usize, r.k[2] as usize];
    let o = r.org.as_dvec3();
    let d = r.dir.as_dvec3();
    let (sx, sy, sz) = (d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]);
    let shear = |p: Vec3| {
        let q = p.as_dvec3() - o;
        (q[kx] - sx * q[kz], q[ky] - sy * q[kz], q[kz])
    };
    let (ax, ay, az) = shear(v0);
    let (bx, by, bz) = shear(v1);
    let (cx, cy, cz) = shear(v2);
    // Double precision has its limit too: a translation across more than 29 binary orders
    // of magnitude rounds (an origin 1e9 away from a triangle 1e-6 across). Each edge
    // function gets its error bound (Shewchuk's for a 2x2 determinant, `8u` times its
    // permanent, plus what the translation and shear errors of its two vertices contribute).
    // A triangle whose determinant (twice its projected area) is within the sum of the three
    // is smeared beyond recognition from this origin: no hit. Otherwise an edge function
    // within its bound counts as zero, on the edge: that never opens a hole (a zero edge
    // admits the ray on both of its sides), and the bounds are symmetric in the edge's
    // vertices, so both triangles of an edge decide alike.
    let sigma = sx.abs().max(sy.abs());
    let edge = |px: f64, py: f64, pz: f64, qx: f64, qy: f64, qz: f64| {
        let permanent = (qx * py).abs() + (qy * px).abs();
        let shear = sigma * (qz.abs() * (px.abs() + py.abs()) + pz.abs() * (qx.abs() + qy.abs()));
        let bound = 8.0 * (f64::EPSILON / 2.0) * (permanent + shear) + f64::MIN_POSITIVE;
        (qx * py - qy * px, bound)
    };
    let (u, bu) = edge(bx, by, bz, cx, cy, cz);
    let (v, bv) = edge(cx, cy, cz, ax, ay, az);
    let (w, bw) = edge(ax, ay, az, bx, by, bz);
    // (Also for a NaN determinant.)
    let resolved = (u + v + w).abs() > bu + bv + bw;
    if !resolved {
        return None;
    }
    let sure = |e: f64, bound: f64| if e.abs() > bound { e } else { 0.0 };
    let (u, v, w) = (sure(u, bu), sure(v, bv), sure(w, bw));
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let t = ((u * az + v * bz + w * cz) / det * sz) as f32;
    if !(t > tnear && t < tfar) {
        return None;
    }
    Some(TriHit {
        t,
        u: (v / det) as f32,
        v: (w / det) as f32,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pre(o: Vec3, d: Vec3) -> RayPre {
        RayPre::new(o, d)
    }

    #[test]
    fn hit_distance_and_barycentrics() {
        let (v0, v1, v2) = (
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        );
        // Unnormalized direction: t is in units of the direction as given.
        let r = pre(Vec3::new(0.25, 0.5, 2.0), Vec3::new(0.0, 0.0, -4.0));
        let h = intersect_triangle(&r, v0, v1, v2, 0.0, f32::INFINITY).unwrap();
        assert!((h.t - 0.5).abs() < 1e-6);
        assert!((h.u - 0.25).abs() < 1e-6 && (h.v - 0.5).abs() < 1e-6);
        // Back face counts too.
        let r = pre(Vec3::new(0.25, 0.5, -2.0), Vec3::new(0.0, 0.0, 1.0));
        assert!(intersect_triangle(&r, v0, v1, v2, 0.0, f32::INFINITY).is_some());
        // Interval is open and respected.
        let r = pre(Vec3::new(0.25, 0.5, 2.0), Vec3::new(0.0, 0.0, -1.0));
        assert!(intersect_triangle(&r, v0, v1, v2, 0.0, 2.0).is_none());
        assert!(intersect_triangle(&r, v0, v1, v2, 2.0, 3.0).is_none());
        assert!(intersect_triangle(&r, v0, v1, v2, 1.9, 2.1).is_some());
        // Outside.
        let r = pre(Vec3::new(0.8, 0.8, 2.0), Vec3::new(0.0, 0.0, -1.0));
        assert!(intersect_triangle(&r, v0, v1, v2, 0.0, f32::INFINITY).is_none());
    }

    #[test]
    fn degenerate_triangles_never_hit() {
        let r = pre(Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.0, 0.0, -1.0));
        let p = Vec3::ZERO;
        assert!(intersect_triangle(&r, p, p, p, 0.0, f32::INFINITY).is_none());
        let (a, b) = (Vec3::new(-1.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0));
        assert!(intersect_triangle(&r, a, b, a, 0.0, f32::INFINITY).is_none());
        assert!(intersect_triangle(&r, a, Vec3::ZERO, b, 0.0, f32::INFINITY).is_none());
    }

    /// Two triangles sharing an edge: every ray through points on the edge hits at least one.
    #[test]
    fn shared_edge_is_watertight() {
        let a = Vec3::new(-1.0, -1.0, 0.3);
        let b = Vec3::new(1.0, 1.0, -0.2);
        let c = Vec3::new(1.0, -1.0, 0.1);
        let d = Vec3::new(-1.0, 1.0, 0.05);
        let origin = Vec3::new(0.13, -0.07, 5.0);
        // Interior points only: a ray aimed at an end of the edge (a vertex on the boundary of
        // this two-triangle patch) may pass just outside both, as the exact test decides.
        for i in 1..1000 {
            let p = a.lerp(b, i as f32 / 1000.0);
            let r = pre(origin, p - origin);
            let h1 = intersect_triangle(&r, a, b, c, 0.0, f32::INFINITY);
            let h2 = intersect_triangle(&r, b, a, d, 0.0, f32::INFINITY);
            assert!(
                h1.is_some() || h2.is_some(),
                "ray through edge point {i} slipped through"
            );
        }
    }
}
