use glam::{Affine3A, Vec3};

/// Axis-aligned bounding box. The empty box has `min = +inf`, `max = -inf`, so that
/// growing it by any point yields that point's box without a special case.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}

impl Default for Aabb {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    pub fn new(min: Vec3, max: Vec3) -> Self {
        Self { min, max }
    }

    pub fn from_points(points: &[Vec3]) -> Self {
        points.iter().fold(Self::EMPTY, |b, &p| b.grow(p))
    }

    pub fn is_empty(&self) -> bool {
        !(self.min.x <= self.max.x && self.min.y <= self.max.y && self.min.z <= self.max.z)
    }

    #[inline]
    pub fn grow(self, p: Vec3) -> Self {
        Self {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    #[inline]
    pub fn union(self, o: Aabb) -> Self {
        Self {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    #[inline]
    pub fn extent(&self) -> Vec3 {
        self.max - self.min
    }

    #[inline]
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// Surface area; 0 for an empty box (the SAH treats it as never entered).
    #[inline]
    pub fn area(&self) -> f32 {
        if self.is_empty() {
            return 0.0;
        }
        let e = self.extent();
        2.0 * (e.x * e.y + e.y * e.z + e.z * e.x)
    }

    /// `area` in double precision, for cost ratios: the area of a huge box overflows f32.
    #[inline]
    pub fn area_f64(&self) -> f64 {
        if self.is_empty() {
            return 0.0;
        }
        let e = self.extent().as_dvec3();
        2.0 * (e.x * e.y + e.y * e.z + e.z * e.x)
    }

    /// Index of the axis of largest extent (0, 1 or 2).
    pub fn largest_axis(&self) -> usize {
        let e = self.extent();
        if e.x >= e.y && e.x >= e.z {
            0
        } else if e.y >= e.z {
            1
        } else {
            2
        }
    }

    pub fn contains(&self, o: &Aabb) -> bool {
        o.is_empty() || (self.min.cmple(o.min).all() && self.max.cmpge(o.max).all())
    }

    /// Box of the transformed box (transforms the 8 corners' extent in closed form).
    pub fn transformed(&self, m: &Affine3A) -> Aabb {
        if self.is_empty() {
            return Self::EMPTY;
        }
        // Arvo's method: each output axis is the translation plus, per input axis, the
        // smaller/larger of the two products of the matrix entry with min and max.
        let mut lo = Vec3::from(m.translation);
        let mut hi = lo;
        let cols = [
            Vec3::from(m.matrix3.x_axis),
            Vec3::from(m.matrix3.y_axis),
            Vec3::from(m.matrix3.z_axis),
        ];
        for (i, c) in cols.iter().enumerate() {
            let a = *c * self.min[i];
            let b = *c * self.max[i];
            lo += a.min(b);
            hi += a.max(b);
        }
        Aabb { min: lo, max: hi }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_box_behaves() {
        assert!(Aabb::EMPTY.is_empty());
        assert_eq!(Aabb::EMPTY.area(), 0.0);
        let b = Aabb::EMPTY.grow(Vec3::new(1.0, 2.0, 3.0));
        assert!(!b.is_empty());
        assert_eq!(b.min, b.max);
        assert_eq!(Aabb::EMPTY.union(b), b);
    }

    #[test]
    fn area_and_axis() {
        let b = Aabb::new(Vec3::ZERO, Vec3::new(1.0, 2.0, 3.0));
        assert_eq!(b.area(), 2.0 * (2.0 + 6.0 + 3.0));
        assert_eq!(b.largest_axis(), 2);
        assert_eq!(b.center(), Vec3::new(0.5, 1.0, 1.5));
        assert!(b.contains(&Aabb::new(Vec3::splat(0.5), Vec3::splat(1.0))));
        assert!(!b.contains(&Aabb::new(Vec3::splat(-0.5), Vec3::splat(1.0))));
    }

    #[test]
    fn transformed_box_contains_transformed_corners() {
        let b = Aabb::new(Vec3::new(-1.0, 0.0, 2.0), Vec3::new(3.0, 1.0, 5.0));
        let m = Affine3A::from_scale_rotation_translation(
            Vec3::new(2.0, -1.0, 0.5),
            glam::Quat::from_axis_angle(Vec3::new(1.0, 2.0, 3.0).normalize(), 0.7),
            Vec3::new(10.0, -3.0, 4.0),
        );
        let t = b.transformed(&m);
        let mut exact = Aabb::EMPTY;
        for i in 0..8 {
            let c = Vec3::new(
                if i & 1 == 0 { b.min.x } else { b.max.x },
                if i & 2 == 0 { b.min.y } else { b.max.y },
                if i & 4 == 0 { b.min.z } else { b.max.z },
            );
            exact = exact.grow(m.transform_point3(c));
        }
        assert!((t.min - exact.min).abs().max_element() < 1e-5);
        assert!((t.max - exact.max).abs().max_element() < 1e-5);
    }
}
