//! "Perfect splits" (reference 5.1.1): the bounds of the part of a triangle inside a cell,
//! by Sutherland-Hodgman clipping against the cell's six planes. Computed in double precision
//! and rounded outward, so a triangle is never left out of a cell it touches.

use crate::geometry::TriangleMesh;
use crate::math::{Aabb, Vec3};
use glam::DVec3;

/// A triangle clipped by six planes has at most nine corners.
const MAX_CORNERS: usize = 9;

/// Bounds of the part of `tri` inside the closed box `cell`, within `cell`; `None` when that
/// part is empty.
pub(super) fn clipped_bounds(tri: &[Vec3; 3], cell: &Aabb) -> Option<Aabb> {
    let tb = Aabb::new(
        tri[0].min(tri[1]).min(tri[2]),
        tri[0].max(tri[1]).max(tri[2]),
    );
    if (0..3).all(|k| tb.min[k] >= cell.min[k] && tb.max[k] <= cell.max[k]) {
        return Some(tb);
    }
    let mut poly = [DVec3::ZERO; MAX_CORNERS];
    let mut tmp = [DVec3::ZERO; MAX_CORNERS];
    let mut n = 3;
    for (i, v) in tri.iter().enumerate() {
        poly[i] = v.as_dvec3();
    }
    // Only the planes that cut the triangle's bounds can cut it.
    for k in 0..3 {
        if tb.min[k] < cell.min[k] {
            n = clip(&poly[..n], &mut tmp, k, cell.min[k] as f64, false);
            poly[..n].copy_from_slice(&tmp[..n]);
        }
        if tb.max[k] > cell.max[k] {
            n = clip(&poly[..n], &mut tmp, k, cell.max[k] as f64, true);
            poly[..n].copy_from_slice(&tmp[..n]);
        }
        if n == 0 {
            return None;
        }
    }
    let (lo, hi) = poly[1..n]
        .iter()
        .fold((poly[0], poly[0]), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
    let lo = Vec3::new(down(lo.x), down(lo.y), down(lo.z)).max(cell.min);
    let hi = Vec3::new(up(hi.x), up(hi.y), up(hi.z)).min(cell.max);
    Some(Aabb::new(lo.max(tb.min), hi.min(tb.max)))
}

/// Bounds of the part of `mesh`'s triangle `t` inside `cell` (`clipped_bounds`); when double
/// precision finds nothing inside, the triangle's bounds within the cell if they overlap it,
/// so that rounding never drops a triangle that touches the cell.
pub(super) fn part_in(mesh: &TriangleMesh, t: u32, cell: &Aabb) -> Option<Aabb> {
    clipped_bounds(&mesh.triangle(t), cell).or_else(|| {
        let b = mesh.triangle_bounds(t);
        let b = Aabb::new(b.min.max(cell.min), b.max.min(cell.max));
        b.min.cmple(b.max).all().then_some(b)
    })
}

/// Clips the polygon `p` by the plane `x[k] = at`, keeping the side below it (`below`) or
/// above it, into `out`; returns the corner count.
fn clip(p: &[DVec3], out: &mut [DVec3; MAX_CORNERS], k: usize, at: f64, below: bool) -> usize {
    let inside = |v: &DVec3| if below { v[k] <= at } else { v[k] >= at };
    let mut n = 0;
    for (i, a) in p.iter().enumerate() {
        let b = &p[(i + 1) % p.len()];
        if inside(a) {
            out[n] = *a;
            n += 1;
        }
        if inside(a) != inside(b) {
            let mut q = *a + (*b - *a) * ((at - a[k]) / (b[k] - a[k]));
            q[k] = at;
            out[n] = q;
            n += 1;
        }
    }
    n
}

/// The largest single-precision value at most `x`.
fn down(x: f64) -> f32 {
    let f = x as f32;
    if f as f64 > x {
        f.next_down()
    } else {
        f
    }
}

/// The smallest single-precision value at least `x`.
fn up(x: f64) -> f32 {
    let f = x as f32;
    if (f as f64) < x {
        f.next_up()
    } else {
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_keeps_the_part_inside_and_rounds_outward() {
        let tri = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(4.0, 0.0, 0.0),
            Vec3::new(0.0, 4.0, 1.0),
        ];
        // The cell x >= 2 holds the corner near (4, 0, 0): y and z up to 2 and 0.5 there.
        let cell = Aabb::new(Vec3::new(2.0, -1.0, -1.0), Vec3::new(5.0, 5.0, 5.0));
        let b = clipped_bounds(&tri, &cell).unwrap();
        assert_eq!(b.min, Vec3::new(2.0, 0.0, 0.0));
        assert_eq!(b.max, Vec3::new(4.0, 2.0, 0.5));
        // A cell the triangle misses.
        let away = Aabb::new(Vec3::new(3.0, 3.0, -1.0), Vec3::new(5.0, 5.0, 5.0));
        assert!(clipped_bounds(&tri, &away).is_none());
        // Inexact corners are rounded outward: the cut at x = 1/3 of an edge.
        let cell = Aabb::new(Vec3::new(-1.0, -1.0, -1.0), Vec3::new(5.0, 5.0, 0.3));
        let b = clipped_bounds(&tri, &cell).unwrap();
        assert!(b.max.y as f64 >= 4.0 * 0.3f32 as f64, "{b:?}");
        assert_eq!(b.max.z, 0.3);
    }
}
