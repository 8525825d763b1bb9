//! Whether a triangle overlaps a cell: the separating-axis test of Akenine-Möller (2001) on
//! the cell's three axes, the triangle's normal and the nine edge-axis cross products, made
//! conservative: the cell is widened by the traversal's padding and each comparison by a
//! bound on its rounding, so a triangle touching a cell is never left out of it.

use super::resolution::PAD;
use crate::math::Vec3;

/// Whether `tri` may overlap the box `center ± half`; false only when it surely does not.
pub(super) fn may_overlap(tri: &[Vec3; 3], center: Vec3, half: Vec3) -> bool {
    // Translating rounds each coordinate by half an ulp of the larger of the two; the
    // dot products below add a few ulps of their operands.
    let reach = tri
        .iter()
        .fold(center.abs(), |m, p| m.max(p.abs()))
        .max_element();
    // Everything scaled by a power of two (exact) to magnitudes about 1: the products of
    // three coordinates below would overflow for triangles 1e13 across, and underflow for
    // tiny ones. A scale out of range keeps the triangle (conservative).
    let m = reach.max(half.max_element());
    if !(m.is_normal() && m < f32::MAX / 4.0) {
        return true;
    }
    let scale = f32::from_bits((254 - (m.to_bits() >> 23)) << 23);
    let v = tri.map(|p| (p - center) * scale);
    let (reach, half) = (reach * scale, half * scale);
    let h = half * (1.0 + 4.0 * PAD) + Vec3::splat(reach * 4.0 * f32::EPSILON);
    let tol = |axis: Vec3| reach * 16.0 * f32::EPSILON * axis.abs().element_sum();
    let separated = |axis: Vec3| {
        let p = v.map(|q| q.dot(axis));
        let r = h.dot(axis.abs()) + tol(axis);
        p[0].min(p[1]).min(p[2]) > r || p[0].max(p[1]).max(p[2]) < -r
    };
    let e = [v[1] - v[0], v[2] - v[1], v[0] - v[2]];
    for edge in e {
        for axis in [
            Vec3::new(0.0, -edge.z, edge.y),
            Vec3::new(edge.z, 0.0, -edge.x),
            Vec3::new(-edge.y, edge.x, 0.0),
        ] {
            if separated(axis) {
                return false;
            }
        }
    }
    let n = e[0].cross(e[1]);
    // The normal's own rounding: its components are differences of products of edges.
    let d = n.dot(v[0]);
    d.abs() <= h.dot(n.abs()) + tol(n) * 4.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::testing::Rng;

    /// Points of the triangle (barycentric samples) inside the box mean overlap: the test
    /// must never deny it.
    #[test]
    fn never_denies_a_sampled_overlap() {
        let mut rng = Rng(7);
        let mut overlaps = 0;
        for _ in 0..20_000 {
            let tri = [rng.vec() * 4.0, rng.vec() * 4.0, rng.vec() * 4.0];
            let center = rng.vec() * 4.0;
            let half = rng.vec() * 0.5 + Vec3::splat(0.01);
            let inside = (0..64).any(|_| {
                let (a, b) = (rng.next_f32(), rng.next_f32());
                let (a, b) = if a + b > 1.0 {
                    (1.0 - a, 1.0 - b)
                } else {
                    (a, b)
                };
                let p = tri[0] + (tri[1] - tri[0]) * a + (tri[2] - tri[0]) * b;
                ((p - center).abs() - half).max_element() <= 0.0
            });
            if inside {
                overlaps += 1;
                assert!(may_overlap(&tri, center, half), "{tri:?} {center} {half}");
            }
        }
        assert!(overlaps > 300, "{overlaps}");
    }

    /// Huge and tiny triangles (whose cross products would overflow or underflow single
    /// precision unscaled: the fuzz target's finding) overlap as the same triangle at unit
    /// scale does.
    #[test]
    fn the_test_holds_at_every_scale() {
        let tri = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        for s in [1e-30f32, 1e-12, 1.0, 1e12, 1e18, 1e30] {
            let t = tri.map(|p| p * s);
            assert!(
                may_overlap(&t, Vec3::new(0.2, 0.2, 0.0) * s, Vec3::splat(0.1 * s)),
                "{s}"
            );
            assert!(
                !may_overlap(&t, Vec3::new(0.2, 0.2, 0.5) * s, Vec3::splat(0.1 * s)),
                "{s}"
            );
            assert!(
                !may_overlap(&t, Vec3::new(0.8, 0.8, 0.0) * s, Vec3::splat(0.1 * s)),
                "{s}"
            );
        }
    }

    /// And it does separate: a triangle far from the box along its normal, or beside it.
    #[test]
    fn separates_what_is_apart() {
        let tri = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        assert!(may_overlap(
            &tri,
            Vec3::new(0.2, 0.2, 0.0),
            Vec3::splat(0.1)
        ));
        assert!(!may_overlap(
            &tri,
            Vec3::new(0.2, 0.2, 0.5),
            Vec3::splat(0.1)
        ));
        // Beyond the hypotenuse, inside the triangle's bounding box.
        assert!(!may_overlap(
            &tri,
            Vec3::new(0.8, 0.8, 0.0),
            Vec3::splat(0.1)
        ));
    }
}
