//! Watertight ray-triangle intersection (Woop, Benthin, Wald, "Watertight Ray/Triangle
//! Intersection", JCGT 2013). The triangle is translated to the ray origin, sheared so the ray
//! becomes the +z axis, and tested with 2D edge functions. Edge functions of shared edges are
//! computed from the same values with opposite sign, so a ray cannot slip between two
//! triangles; exact zeros are re-evaluated in double precision as the paper prescribes.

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

    let mut u = cx * by - cy * bx;
    let mut v = ax * cy - ay * cx;
    let mut w = bx * ay - by * ax;
    if u == 0.0 || v == 0.0 || w == 0.0 {
        // On an edge in single precision: decide with the exact sign from double precision so
        // that both triangles sharing the edge agree.
        u = (cx as f64 * by as f64 - cy as f64 * bx as f64) as f32;
        v = (ax as f64 * cy as f64 - ay as f64 * cx as f64) as f32;
        w = (bx as f64 * ay as f64 - by as f64 * ax as f64) as f32;
    }
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let az = sz * a[kz];
    let bz = sz * b[kz];
    let cz = sz * c[kz];
    let inv_det = 1.0 / det;
    let t = (u * az + v * bz + w * cz) * inv_det;
    if !(t > tnear && t < tfar) {
        return None;
    }
    Some(TriHit {
        t,
        u: v * inv_det,
        v: w * inv_det,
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
        for i in 0..=1000 {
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
