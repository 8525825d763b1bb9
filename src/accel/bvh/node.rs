use crate::accel::widen::{widen_exit, widen_t};
use crate::math::{Aabb, RayPre, Vec3};

/// A 32-byte BVH node. Inner nodes store the index of their first child (the second follows
/// it) and the split axis, used to order traversal by ray direction; leaves store a range of
/// the primitive index array.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct Node {
    pub min: Vec3,
    /// Inner: index of the left child (right is `offset + 1`). Leaf: first primitive slot.
    pub offset: u32,
    pub max: Vec3,
    /// Bit 31: leaf. Leaf: primitive count in the low bits. Inner: split axis.
    pub meta: u32,
}

const LEAF_BIT: u32 = 1 << 31;

impl Node {
    pub fn leaf(b: Aabb, first: u32, count: u32) -> Self {
        Self {
            min: b.min,
            offset: first,
            max: b.max,
            meta: LEAF_BIT | count,
        }
    }

    pub fn inner(b: Aabb, left: u32, axis: usize) -> Self {
        Self {
            min: b.min,
            offset: left,
            max: b.max,
            meta: axis as u32,
        }
    }

    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.meta & LEAF_BIT != 0
    }

    #[inline]
    pub fn count(&self) -> u32 {
        self.meta & !LEAF_BIT
    }

    #[inline]
    pub fn axis(&self) -> usize {
        (self.meta & 3) as usize
    }

    #[inline]
    pub fn bounds(&self) -> Aabb {
        Aabb::new(self.min, self.max)
    }

    #[inline]
    pub fn set_bounds(&mut self, b: Aabb) {
        self.min = b.min;
        self.max = b.max;
    }

    /// Slab test (the box must not be empty: empty trees are never traversed); returns the entry distance when the ray's interval `(tnear, tfar)` overlaps
    /// the box. The exit distance is widened by `1 + 2 gamma(3)` (Ize, "Robust BVH Ray
    /// Traversal", 2013) so rounding never culls a box the ray touches, which would break
    /// watertightness at the edges of flat or axis-aligned geometry.
    #[inline]
    pub fn hit(&self, r: &RayPre, tnear: f32, tfar: f32) -> Option<f32> {
        // Finite bounds for the comparisons (empty slots and infinite intervals).
        let (tnear, tfar) = (tnear.max(-f32::MAX), tfar.min(f32::MAX));
        // The far limit widened as every box test does (`widen::WIDEN_T`).
        let far = widen_t(tfar).min(f32::MAX);
        if r.parallel == 0 {
            let t0 = (self.min - r.org) * r.inv_dir;
            let t1 = (self.max - r.org) * r.inv_dir;
            let tmin = t0.min(t1).max_element().max(tnear);
            let exit = t0.max(t1).min_element();
            let tmax = widen_exit(exit).min(far);
            return (tmin <= tmax).then_some(tmin);
        }
        // Axis-parallel ray: parallel axes by containment (see `RayPre::parallel`).
        let (mut lo, mut exit) = (tnear, f32::INFINITY);
        for k in 0..3 {
            if r.parallel & (1 << k) != 0 {
                if r.org[k] < self.min[k] || r.org[k] > self.max[k] {
                    return None;
                }
                continue;
            }
            let a = (self.min[k] - r.org[k]) * r.inv_dir[k];
            let b = (self.max[k] - r.org[k]) * r.inv_dir[k];
            lo = lo.max(a.min(b));
            exit = exit.min(a.max(b));
        }
        let hi = widen_exit(exit).min(far);
        (lo <= hi).then_some(lo)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encoding() {
        let b = Aabb::new(Vec3::ZERO, Vec3::ONE);
        let l = Node::leaf(b, 7, 3);
        assert!(l.is_leaf() && l.count() == 3 && l.offset == 7);
        let i = Node::inner(b, 5, 2);
        assert!(!i.is_leaf() && i.axis() == 2 && i.offset == 5);
        assert_eq!(std::mem::size_of::<Node>(), 32);
    }

    #[test]
    fn slab_test_handles_axis_parallel_rays_on_faces() {
        let n = Node::leaf(Aabb::new(Vec3::ZERO, Vec3::ONE), 0, 1);
        // Rays in the planes x = 0 and x = 1 (faces of the box), parallel to them.
        let r = RayPre::new(Vec3::new(0.0, 0.5, -1.0), Vec3::new(0.0, 0.0, 1.0));
        assert!(n.hit(&r, 0.0, f32::INFINITY).is_some());
        let r = RayPre::new(Vec3::new(1.0, 1.0, -1.0), Vec3::new(0.0, 0.0, 1.0));
        assert_eq!(n.hit(&r, 0.0, f32::INFINITY), Some(1.0));
        let r = RayPre::new(Vec3::new(1.0 + 1e-6, 0.5, -1.0), Vec3::new(0.0, 0.0, 1.0));
        assert!(n.hit(&r, 0.0, f32::INFINITY).is_none());
        // Flat box (zero thickness in z), ray through it.
        let flat = Node::leaf(Aabb::new(Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0)), 0, 1);
        let r = RayPre::new(Vec3::new(0.3, 0.3, 1.0), Vec3::new(0.0, 0.0, -1.0));
        assert_eq!(flat.hit(&r, 0.0, f32::INFINITY), Some(1.0));
        // Miss, and interval cut.
        let r = RayPre::new(Vec3::new(2.0, 0.5, -1.0), Vec3::new(0.0, 0.0, 1.0));
        assert!(n.hit(&r, 0.0, f32::INFINITY).is_none());
        let r = RayPre::new(Vec3::new(0.5, 0.5, -1.0), Vec3::new(0.0, 0.0, 1.0));
        assert!(n.hit(&r, 0.0, 0.5).is_none());
    }
}
