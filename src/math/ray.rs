use glam::{Affine3A, Vec3, Vec3A};

/// A ray with its valid interval: hits are reported only for `tnear < t < tfar`, with `t` in
/// units of `dir` as given (directions need not be normalized).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)] // eight floats, loaded as one vector by `PacketQuery::load`
pub struct Ray {
    pub org: Vec3,
    pub dir: Vec3,
    pub tnear: f32,
    pub tfar: f32,
}

impl Ray {
    pub fn new(org: Vec3, dir: Vec3) -> Self {
        Self {
            org,
            dir,
            tnear: 0.0,
            tfar: f32::INFINITY,
        }
    }

    /// A ray that can hit anything: finite origin, finite non-zero direction, and a
    /// non-empty interval. Anything else misses without error.
    pub fn is_traceable(&self) -> bool {
        self.org.is_finite()
            && self.dir.is_finite()
            && self.dir != Vec3::ZERO
            && self.tnear < self.tfar
            && !self.tnear.is_nan()
    }

    /// For a direction whose largest component lies outside `[2^-32, 2^32]`: the power of
    /// two that brings it into `[1, 2)`. Scaling a direction by a power of two changes no
    /// rounding, only the range, and tracing with it avoids reciprocals and distances that
    /// overflow or underflow single precision (a direction of 1e-37 meets a triangle one unit
    /// away at t = 1e37, whose shear terms would overflow). `None` for ordinary directions.
    #[inline]
    pub fn range_scale(&self) -> Option<f64> {
        let m = self.dir.abs().max_element();
        if in_range(m) {
            return None;
        }
        // 2^-exponent of m, in double precision (f32 cannot hold 2^149); m is finite and
        // non-zero (a traceable ray), so normal as a double.
        let e = ((m as f64).to_bits() >> 52) as i64 - 1023;
        Some(f64::from_bits(((1023 - e) as u64) << 52))
    }

    /// The ray with its direction scaled by `s` (a power of two, from
    /// [`Ray::range_scale`]) and its interval by `1 / s`, so that `t * s` is the original
    /// ray's `t` at the same point. The interval is cut so that every `t'` inside it maps back
    /// to a single-precision `t' * s` strictly inside the original one (no overflow to
    /// infinity, no underflow onto `tnear`): closest-hit and occlusion rays then agree on
    /// which hits count.
    pub fn scaled(&self, s: f64) -> Ray {
        // Smallest and largest floats strictly inside (tnear, tfar), as distances of the
        // scaled ray, rounded inward.
        let lo = self.tnear.next_up() as f64 / s;
        let hi = self.tfar.next_down() as f64 / s;
        let (mut tnear, mut tfar) = (lo as f32, hi as f32);
        if tnear as f64 > lo {
            tnear = tnear.next_down();
        }
        if (tfar as f64) < hi {
            tfar = tfar.next_up();
        }
        Ray {
            org: self.org,
            dir: (self.dir.as_dvec3() * s).as_vec3(),
            tnear,
            tfar,
        }
    }

    /// The same ray in another space; `t` values are unchanged by an affine map, so hits found
    /// in object space are directly comparable with world-space ones.
    #[inline]
    pub fn transformed(&self, m: &Affine3A) -> Ray {
        Ray {
            org: m.transform_point3(self.org),
            dir: m.transform_vector3(self.dir),
            tnear: self.tnear,
            tfar: self.tfar,
        }
    }
}

/// Whether a direction whose largest component has magnitude `m` is traced as it is
/// (`Ray::range_scale`).
#[inline(always)]
pub(crate) fn in_range(m: f32) -> bool {
    (MIN_DIRECTION..=MAX_DIRECTION).contains(&m)
}

impl RayPre {
    /// Whether [`Ray::range_scale`] leaves this ray's direction as it is: its dominant
    /// component is the largest in magnitude, so this costs one comparison pair.
    #[inline(always)]
    pub fn direction_in_range(&self) -> bool {
        in_range(self.dir[self.k[2] as usize].abs())
    }
}

/// Largest direction components outside this range are rescaled (`Ray::range_scale`).
pub(crate) const MIN_DIRECTION: f32 = 2.328_306_4e-10; // 2^-32
pub(crate) const MAX_DIRECTION: f32 = 4_294_967_296.0; // 2^32

/// Per-ray values precomputed once per space the ray is traced in: the reciprocal direction for
/// slab tests and the shear of the watertight triangle test (Woop, Benthin, Wald 2013, sec. 3).
#[derive(Clone, Copy, Debug)]
pub struct RayPre {
    pub org: Vec3,
    pub dir: Vec3,
    pub inv_dir: Vec3,
    /// Axis permutation: `kz` is the dominant direction axis; `kx, ky` are swapped when
    /// `dir[kz] < 0` so that the winding of the sheared triangle is preserved.
    pub k: [u8; 3],
    /// Shear constants `Sx, Sy, Sz`.
    pub s: Vec3,
    /// Bit k set: the direction's component k is (nearly) zero, so `inv_dir[k]` is only a
    /// stand-in. Box tests then decide axis k by containment of the origin instead of slab
    /// distances, which would wrongly close the slab (`0 * huge = 0`) for a ray lying exactly
    /// in a box face.
    pub parallel: u8,
}

/// The axis permutations `[kx, ky, kz]` of `RayPre::k`, by `2 kz + (dir[kz] < 0)`.
pub(crate) const PERM: [[u8; 3]; 6] = [
    [1, 2, 0],
    [2, 1, 0],
    [2, 0, 1],
    [0, 2, 1],
    [0, 1, 2],
    [1, 0, 2],
];

/// Direction components below this (zero or subnormal, whose reciprocal would overflow) are
/// treated as zero by the box tests.
pub(crate) const TINY: f32 = f32::MIN_POSITIVE;

/// Reciprocal used for slab tests. A zero component becomes a huge finite value of the same
/// sign, so no NaN arises; box tests decide such axes by containment (`RayPre::parallel`).
/// `RayPre::new` computes it three lanes at a time; this is the definition it is tested
/// against.
#[cfg(test)]
fn safe_rcp(d: f32) -> f32 {
    if d.abs() < TINY {
        1.0 / TINY.copysign(d)
    } else {
        1.0 / d
    }
}

impl RayPre {
    /// Precomputes a ray; the caller has checked [`Ray::is_traceable`]. Each quantity is one
    /// IEEE operation per component (as `safe_rcp` and the shear's divisions), computed
    /// three lanes at a time: every ray of every path is precomputed here, so this is worth
    /// a few instructions per ray.
    #[inline]
    pub fn new(org: Vec3, dir: Vec3) -> Self {
        let d = Vec3A::from(dir);
        let a = d.abs();
        let kz = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        let k = PERM[2 * kz + (dir[kz] < 0.0) as usize];
        let tiny = a.cmplt(Vec3A::splat(TINY));
        let safe = Vec3A::select(tiny, Vec3A::splat(TINY).copysign(d), d);
        let dz = dir[kz];
        Self {
            org,
            dir,
            inv_dir: (Vec3A::ONE / safe).into(),
            parallel: tiny.bitmask() as u8,
            k,
            s: (Vec3A::new(dir[k[0] as usize], dir[k[1] as usize], 1.0) / dz).into(),
        }
    }
}

/// Direction components that test precomputations: zero, negative zero, subnormal, tiny,
/// huge and tied values.
#[cfg(test)]
pub(crate) const COMPONENTS: [f32; 15] = [
    0.0,
    -0.0,
    1e-40,
    -1e-40,
    f32::MIN_POSITIVE,
    -f32::MIN_POSITIVE,
    1e-20,
    0.5,
    -0.5,
    1.0,
    -1.0,
    3.0,
    -7.25,
    1e30,
    -1e30,
];

#[cfg(test)]
mod tests {
    use super::*;

    /// `RayPre::new` against its scalar definition, bit for bit, on directions with zero,
    /// negative zero, subnormal, tiny, huge and tied components.
    #[test]
    fn precomputation_matches_the_scalar_definition() {
        let vals = COMPONENTS;
        let mut n = 0;
        for &x in &vals {
            for &y in &vals {
                for &z in &vals {
                    let dir = Vec3::new(x, y, z);
                    if !Ray::new(Vec3::ZERO, dir).is_traceable() {
                        continue;
                    }
                    let p = RayPre::new(Vec3::new(1.0, 2.0, 3.0), dir);
                    let a = dir.abs();
                    let kz = if a.x >= a.y && a.x >= a.z {
                        0
                    } else if a.y >= a.z {
                        1
                    } else {
                        2
                    };
                    let mut kx = (kz + 1) % 3;
                    let mut ky = (kx + 1) % 3;
                    if dir[kz] < 0.0 {
                        std::mem::swap(&mut kx, &mut ky);
                    }
                    assert_eq!(p.k, [kx as u8, ky as u8, kz as u8], "{dir}");
                    let bits = |v: Vec3| v.to_array().map(f32::to_bits);
                    let inv = Vec3::new(safe_rcp(dir.x), safe_rcp(dir.y), safe_rcp(dir.z));
                    assert_eq!(bits(p.inv_dir), bits(inv), "{dir}");
                    let par = (0..3)
                        .filter(|&k| dir[k].abs() < TINY)
                        .fold(0, |m, k| m | (1 << k));
                    assert_eq!(p.parallel, par, "{dir}");
                    let dz = dir[kz];
                    let sh = Vec3::new(dir[kx] / dz, dir[ky] / dz, 1.0 / dz);
                    assert_eq!(bits(p.s), bits(sh), "{dir}");
                    n += 1;
                }
            }
        }
        assert!(n > 3000);
    }

    #[test]
    fn traceable() {
        assert!(Ray::new(Vec3::ZERO, Vec3::X).is_traceable());
        assert!(!Ray::new(Vec3::ZERO, Vec3::ZERO).is_traceable());
        assert!(!Ray::new(Vec3::ZERO, Vec3::new(f32::NAN, 0.0, 1.0)).is_traceable());
        assert!(!Ray::new(Vec3::splat(f32::INFINITY), Vec3::X).is_traceable());
        let mut r = Ray::new(Vec3::ZERO, Vec3::X);
        r.tnear = 2.0;
        r.tfar = 1.0;
        assert!(!r.is_traceable());
        r.tfar = f32::NAN;
        assert!(!r.is_traceable());
    }

    #[test]
    fn precompute_picks_dominant_axis() {
        let p = RayPre::new(Vec3::ZERO, Vec3::new(0.1, -3.0, 0.5));
        assert_eq!(p.k[2], 1);
        assert_eq!(p.inv_dir.y, 1.0 / -3.0);
        let q = RayPre::new(Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0));
        assert!(q.inv_dir.x.is_finite() && q.inv_dir.x > 0.0);
        assert_eq!(q.k, [0, 1, 2]);
        assert_eq!(q.parallel, 0b011);
    }
}
