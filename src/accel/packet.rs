use std::cell::RefCell;
use std::ops::{Deref, DerefMut};

use crate::accel::hit::{ObjHit, NO_PRIM};
#[cfg(target_arch = "x86_64")]
use crate::accel::isa::Isa;
use crate::accel::packet_stats::PacketStats;
use crate::math::{Affine3A, Ray, RayPre, Vec3, MAX_DIRECTION, MIN_DIRECTION, PERM};
use crate::types::PacketRays;

/// Largest packet, as `RTA_PACKET_MAX` in the C API.
pub const PACKET_MAX: usize = 256;

/// Some rays of a packet: ray `i` is in when bit `i % 8` of `groups[i / 8]` is set; `first`
/// is the lowest such ray.
#[derive(Clone, Copy, Debug)]
pub struct RaySet {
    pub groups: [u8; PACKET_MAX / 8],
    pub first: usize,
}

impl RaySet {
    #[inline]
    pub fn contains(&self, i: usize) -> bool {
        self.groups[i / 8] >> (i % 8) & 1 != 0
    }

    /// Calls `f` with each ray in the set, in order.
    #[inline]
    pub fn for_each(&self, mut f: impl FnMut(usize)) {
        for (g, &m) in self.groups.iter().enumerate().skip(self.first / 8) {
            let mut m = m;
            while m != 0 {
                f(8 * g + m.trailing_zeros() as usize);
                m &= m - 1;
            }
        }
    }
}

/// A packet being traced through one space (world or one object's), structure of arrays so
/// that eight rays load as one vector. Per ray: the precomputed ray (`RayPre`'s fields, see
/// [`PacketQuery::ray`]), `tnear`, and the closest hit so far (`t` doubles as `tfar`;
/// `t = -inf` marks an inactive ray). Arrays are axis-major (`org[a][i]`) and 64-byte aligned.
#[repr(C, align(64))]
pub struct PacketQuery {
    pub org: [[f32; PACKET_MAX]; 3],
    pub dir: [[f32; PACKET_MAX]; 3],
    pub inv_dir: [[f32; PACKET_MAX]; 3],
    /// The shear constants `RayPre::s`.
    pub shear: [[f32; PACKET_MAX]; 3],
    pub tnear: [f32; PACKET_MAX],
    pub t: [f32; PACKET_MAX],
    pub u: [f32; PACKET_MAX],
    pub v: [f32; PACKET_MAX],
    pub prim: [u32; PACKET_MAX],
    /// The axis permutation `RayPre::k` as its index in [`PERM`].
    pub perm: [u8; PACKET_MAX],
    pub parallel: [u8; PACKET_MAX],
    pub len: usize,
    /// What the traversals decided, summed over the calls since the last `take` (plain
    /// counters of this query, so of one thread: see `packet_stats`).
    pub(crate) stats: PacketStats,
}

impl PacketQuery {
    /// A packet with `len = 0`. Lanes are zero: callers set every lane below the `len` they
    /// use. Allocated zeroed in place (a 20 KB value built on the stack would be copied).
    pub fn new() -> Box<Self> {
        // SAFETY: every field is a number or an array of numbers, for which all-zero bits
        // are a valid value.
        unsafe { Box::<Self>::new_zeroed().assume_init() }
    }

    #[inline]
    pub fn active(&self, i: usize) -> bool {
        self.t[i] > self.tnear[i]
    }

    #[inline]
    pub fn record(&mut self, i: usize, t: f32, u: f32, v: f32, prim: u32) {
        self.t[i] = t;
        self.u[i] = u;
        self.v[i] = v;
        self.prim[i] = prim;
    }

    /// Ray `i` traced alone for its closest hit by `trace` (a single-ray traversal:
    /// `trace(ray, tnear, hit)`), the hit recorded.
    #[inline]
    pub(crate) fn closest_alone(
        &mut self,
        i: usize,
        trace: impl FnOnce(&RayPre, f32, &mut ObjHit) -> bool,
    ) {
        let mut h = ObjHit::miss(self.t[i]);
        if trace(&self.ray(i), self.tnear[i], &mut h) {
            self.record(i, h.t, h.u, h.v, h.prim);
        }
    }

    /// Ray `i` tested alone for occlusion by `test(ray, tnear, tfar)`; occluded rays get
    /// `t = -inf`.
    #[inline]
    pub(crate) fn occluded_alone(
        &mut self,
        i: usize,
        test: impl FnOnce(&RayPre, f32, f32) -> bool,
    ) {
        if test(&self.ray(i), self.tnear[i], self.t[i]) {
            self.record(i, f32::NEG_INFINITY, 0.0, 0.0, 0);
        }
    }

    /// Rays `first..len` traced one by one with `trace` (`closest_alone`), for engines
    /// without a packet traversal on this CPU.
    pub(crate) fn closest_each(
        &mut self,
        first: usize,
        mut trace: impl FnMut(&RayPre, f32, &mut ObjHit) -> bool,
    ) {
        self.stats.fallback_packets += 1;
        for i in first..self.len {
            if self.active(i) {
                self.closest_alone(i, &mut trace);
            }
        }
    }

    /// Rays `first..len` tested one by one with `test` (`occluded_alone`).
    pub(crate) fn occluded_each(
        &mut self,
        first: usize,
        mut test: impl FnMut(&RayPre, f32, f32) -> bool,
    ) {
        self.stats.fallback_packets += 1;
        for i in first..self.len {
            if self.active(i) {
                self.occluded_alone(i, &mut test);
            }
        }
    }

    /// Ray `i`'s origin and direction.
    #[inline]
    pub fn org_dir(&self, i: usize) -> (Vec3, Vec3) {
        let (o, d) = (&self.org, &self.dir);
        (
            Vec3::new(o[0][i], o[1][i], o[2][i]),
            Vec3::new(d[0][i], d[1][i], d[2][i]),
        )
    }

    /// Ray `i` as the single-ray kernels take it.
    #[inline]
    pub fn ray(&self, i: usize) -> RayPre {
        let (org, dir) = self.org_dir(i);
        let (inv, s) = (&self.inv_dir, &self.shear);
        RayPre {
            org,
            dir,
            inv_dir: Vec3::new(inv[0][i], inv[1][i], inv[2][i]),
            k: PERM[self.perm[i] as usize],
            s: Vec3::new(s[0][i], s[1][i], s[2][i]),
            parallel: self.parallel[i],
        }
    }

    /// Sets ray `i`'s origin, direction and interval; [`PacketQuery::precompute`] then
    /// derives the rest. An untraceable ray (`Ray::is_traceable`) starts inactive.
    #[inline]
    pub fn set(&mut self, i: usize, r: &Ray) {
        for a in 0..3 {
            self.org[a][i] = r.org[a];
            self.dir[a][i] = r.dir[a];
        }
        if r.is_traceable() {
            self.tnear[i] = r.tnear;
            self.t[i] = r.tfar;
        } else {
            self.tnear[i] = 0.0;
            self.t[i] = f32::NEG_INFINITY;
        }
    }

    /// Loads `rays` (at most `PACKET_MAX`) as the packet's rays `0..rays.len()` and
    /// precomputes them: [`PacketQuery::set`] for each, then [`PacketQuery::precompute`];
    /// with AVX2 eight rays are transposed and checked at a time.
    pub fn load(&mut self, rays: &[Ray]) {
        self.len = rays.len();
        let mut done = 0;
        #[cfg(target_arch = "x86_64")]
        if Isa::detect() == Isa::Avx2 {
            // SAFETY: AVX2 was detected.
            done = unsafe { x86::load(self, rays) };
        }
        for (i, r) in rays.iter().enumerate().skip(done) {
            self.set(i, r);
        }
        self.precompute(0);
    }

    /// Loads the rays of `p` (`p.count` of them, at most `PACKET_MAX`) and precomputes them,
    /// as [`PacketQuery::load`] does for an array of rays.
    pub fn load_soa(&mut self, p: &PacketRays) {
        self.len = p.count;
        #[cfg(target_arch = "x86_64")]
        if Isa::detect() == Isa::Avx2 {
            // SAFETY: AVX2 was detected.
            unsafe { x86::load_soa(self, p) };
            self.precompute(0);
            return;
        }
        self.load_soa_scalar(p);
    }

    fn load_soa_scalar(&mut self, p: &PacketRays) {
        self.len = p.count;
        for i in 0..p.count {
            let o = Vec3::new(p.org[0][i], p.org[1][i], p.org[2][i]);
            let d = Vec3::new(p.dir[0][i], p.dir[1][i], p.dir[2][i]);
            let mut r = Ray::new(o, d);
            (r.tnear, r.tfar) = (p.tnear[i], p.tfar[i]);
            self.set(i, &r);
        }
        self.precompute(0);
    }

    /// Whether an active ray of `0..len` has a direction that `Ray::range_scale` would
    /// rescale (tiny or huge); such rays are traced one by one.
    pub fn has_extreme_directions(&self) -> bool {
        #[cfg(target_arch = "x86_64")]
        if Isa::detect() == Isa::Avx2 {
            // SAFETY: AVX2 was detected.
            return unsafe { x86::has_extreme_directions(self) };
        }
        (0..self.len).any(|i| self.active(i) && self.extreme_direction(i))
    }

    /// Whether ray `i`'s direction is tiny or huge (`Ray::range_scale`).
    #[inline]
    pub fn extreme_direction(&self, i: usize) -> bool {
        let m = self.org_dir(i).1.abs().max_element();
        !(MIN_DIRECTION..=MAX_DIRECTION).contains(&m)
    }

    /// Computes `RayPre::new`'s values for the active rays of `first..len` from their origins
    /// and directions, bit for bit: eight rays at a time with AVX2, else ray by ray.
    pub fn precompute(&mut self, first: usize) {
        self.precompute_groups(first, None);
    }

    /// [`PacketQuery::precompute`] for the groups of eight that hold a ray of `set` only.
    pub fn precompute_set(&mut self, set: &RaySet) {
        self.precompute_groups(set.first, Some(&set.groups));
    }

    fn precompute_groups(&mut self, first: usize, groups: Option<&[u8; PACKET_MAX / 8]>) {
        #[cfg(target_arch = "x86_64")]
        if Isa::detect() == Isa::Avx2 {
            // SAFETY: AVX2 was detected.
            unsafe { x86::precompute(self, first, groups) };
            return;
        }
        self.precompute_scalar(first);
    }

    /// Loads the rays of `world` that are active, from `first` on and in `rays` (all of them
    /// when `None`), moved by `m` (`None`: as they are), into this packet's lanes, with the
    /// world rays' intervals and no hit; every other lane of `first..world.len` is inactive,
    /// and so is a ray whose moved origin or direction is not finite or whose direction is
    /// zero (as `Ray::is_traceable` refuses it). Returns the lanes loaded. The moved rays are
    /// bit for bit those of `Ray::transformed`.
    pub fn load_moved(
        &mut self,
        world: &PacketQuery,
        first: usize,
        rays: Option<&RaySet>,
        m: Option<&Affine3A>,
    ) -> RaySet {
        self.len = world.len;
        let mut loaded = RaySet {
            groups: [0; PACKET_MAX / 8],
            first: PACKET_MAX,
        };
        #[cfg(target_arch = "x86_64")]
        if Isa::detect() == Isa::Avx2 {
            // SAFETY: AVX2 was detected.
            unsafe { x86::load_moved(self, world, first, rays, m, &mut loaded) };
            return loaded;
        }
        for i in first..world.len {
            let (mut o, mut d) = world.org_dir(i);
            let mut take = world.active(i) && rays.is_none_or(|s| s.contains(i));
            if take {
                if let Some(m) = m {
                    (o, d) = (m.transform_point3(o), m.transform_vector3(d));
                }
                take = o.is_finite() && d.is_finite() && d != Vec3::ZERO;
            }
            for a in 0..3 {
                self.org[a][i] = o[a];
                self.dir[a][i] = d[a];
            }
            self.tnear[i] = world.tnear[i];
            self.t[i] = if take { world.t[i] } else { f32::NEG_INFINITY };
            self.prim[i] = NO_PRIM;
            if take {
                loaded.groups[i / 8] |= 1 << (i % 8);
                loaded.first = loaded.first.min(i);
            }
        }
        loaded
    }

    fn precompute_scalar(&mut self, first: usize) {
        for i in first..self.len {
            if self.active(i) {
                let (o, d) = self.org_dir(i);
                let r = RayPre::new(o, d);
                for a in 0..3 {
                    self.inv_dir[a][i] = r.inv_dir[a];
                    self.shear[a][i] = r.s[a];
                }
                self.perm[i] = PERM.iter().position(|&k| k == r.k).unwrap_or(0) as u8;
                self.parallel[i] = r.parallel;
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::{PacketQuery, RaySet, PACKET_MAX};
    use crate::accel::kernels::simd::bits;
    use crate::math::{Affine3A, Ray, TINY};
    use crate::types::PacketRays;

    /// The groups of eight of `rays` into `q` as [`PacketQuery::set`] would write them;
    /// returns how many rays were loaded (the rest, fewer than eight, are the caller's).
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn load(q: &mut PacketQuery, rays: &[Ray]) -> usize {
        const _: () = assert!(std::mem::size_of::<Ray>() == 32);
        let full = rays.len() / 8 * 8;
        for g in 0..full / 8 {
            // Eight rays of eight floats (org, dir, tnear, tfar), transposed 8x8.
            let p = rays.as_ptr().add(8 * g) as *const f32;
            let r = [0, 1, 2, 3, 4, 5, 6, 7].map(|j| _mm256_loadu_ps(p.add(8 * j)));
            let lo = |a: __m256, b: __m256| _mm256_unpacklo_ps(a, b);
            let hi = |a: __m256, b: __m256| _mm256_unpackhi_ps(a, b);
            let t = [
                lo(r[0], r[1]),
                hi(r[0], r[1]),
                lo(r[2], r[3]),
                hi(r[2], r[3]),
                lo(r[4], r[5]),
                hi(r[4], r[5]),
                lo(r[6], r[7]),
                hi(r[6], r[7]),
            ];
            let sh = |a: __m256, b: __m256, even: bool| {
                if even {
                    _mm256_shuffle_ps::<0x44>(a, b)
                } else {
                    _mm256_shuffle_ps::<0xEE>(a, b)
                }
            };
            let u = [
                sh(t[0], t[2], true),
                sh(t[0], t[2], false),
                sh(t[1], t[3], true),
                sh(t[1], t[3], false),
                sh(t[4], t[6], true),
                sh(t[4], t[6], false),
                sh(t[5], t[7], true),
                sh(t[5], t[7], false),
            ];
            // Field f of the eight rays: the low halves of u[f % 4] and u[f % 4 + 4] for
            // f < 4, their high halves for f >= 4.
            let field = |f: usize| {
                let (a, b) = (u[f % 4], u[f % 4 + 4]);
                if f < 4 {
                    _mm256_permute2f128_ps::<0x20>(a, b)
                } else {
                    _mm256_permute2f128_ps::<0x31>(a, b)
                }
            };
            let v = [0, 1, 2, 3, 4, 5, 6, 7].map(field);
            store(q, 8 * g, [v[0], v[1], v[2]], [v[3], v[4], v[5]], v[6], v[7]);
        }
        full
    }

    /// [`PacketQuery::set`] for every ray of `p`, eight at a time (whole groups: lanes past
    /// `count` get numbers no one reads).
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn load_soa(q: &mut PacketQuery, p: &PacketRays) {
        for g in 0..p.count.div_ceil(8) {
            let at = 8 * g;
            let ld = |x: &[f32; crate::PACKET_MAX]| _mm256_load_ps(x.as_ptr().add(at));
            let o = [0, 1, 2].map(|a| ld(&p.org[a]));
            let d = [0, 1, 2].map(|a| ld(&p.dir[a]));
            store(q, at, o, d, ld(&p.tnear), ld(&p.tfar));
        }
    }

    /// Stores eight rays into lanes `at..at + 8`, inactive where `Ray::is_traceable` fails.
    #[inline(always)]
    unsafe fn store(
        q: &mut PacketQuery,
        at: usize,
        o: [__m256; 3],
        d: [__m256; 3],
        tnear: __m256,
        tfar: __m256,
    ) {
        let (inf, sign) = (_mm256_set1_ps(f32::INFINITY), _mm256_set1_ps(-0.0));
        let finite = |x: __m256| _mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_andnot_ps(sign, x), inf);
        let mut ok = _mm256_cmp_ps::<_CMP_LT_OQ>(tnear, tfar);
        let mut nonzero = _mm256_setzero_ps();
        for a in 0..3 {
            _mm256_store_ps(q.org[a].as_mut_ptr().add(at), o[a]);
            _mm256_store_ps(q.dir[a].as_mut_ptr().add(at), d[a]);
            ok = _mm256_and_ps(ok, _mm256_and_ps(finite(o[a]), finite(d[a])));
            nonzero = _mm256_or_ps(
                nonzero,
                _mm256_cmp_ps::<_CMP_NEQ_OQ>(d[a], _mm256_setzero_ps()),
            );
        }
        ok = _mm256_and_ps(ok, nonzero);
        _mm256_store_ps(q.tnear.as_mut_ptr().add(at), _mm256_and_ps(ok, tnear));
        _mm256_store_ps(
            q.t.as_mut_ptr().add(at),
            _mm256_blendv_ps(_mm256_set1_ps(f32::NEG_INFINITY), tfar, ok),
        );
    }

    /// [`PacketQuery::has_extreme_directions`], eight rays at a time.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn has_extreme_directions(q: &PacketQuery) -> bool {
        let sign = _mm256_set1_ps(-0.0);
        let (lo, hi) = (
            _mm256_set1_ps(crate::math::MIN_DIRECTION),
            _mm256_set1_ps(crate::math::MAX_DIRECTION),
        );
        let mut extreme = 0;
        for g in 0..q.len.div_ceil(8) {
            let at = 8 * g;
            let d = [0, 1, 2]
                .map(|a| _mm256_andnot_ps(sign, _mm256_load_ps(q.dir[a].as_ptr().add(at))));
            let m = _mm256_max_ps(_mm256_max_ps(d[0], d[1]), d[2]);
            let in_range = _mm256_and_ps(
                _mm256_cmp_ps::<_CMP_GE_OQ>(m, lo),
                _mm256_cmp_ps::<_CMP_LE_OQ>(m, hi),
            );
            let active = _mm256_cmp_ps::<_CMP_GT_OQ>(
                _mm256_load_ps(q.t.as_ptr().add(at)),
                _mm256_load_ps(q.tnear.as_ptr().add(at)),
            );
            extreme |= _mm256_movemask_ps(_mm256_andnot_ps(in_range, active)) as u32
                & (0xff >> (at + 8).saturating_sub(q.len));
        }
        extreme != 0
    }

    /// `RayPre::new` for groups of eight rays: the same comparisons choose the dominant axis
    /// and the same IEEE divisions give the reciprocals and shears. Inactive lanes get values
    /// too (from whatever their origin and direction hold); no one reads them.
    /// [`PacketQuery::load_moved`], eight lanes at a time: the same products and sums in the
    /// same order as glam's `transform_point3` and `transform_vector3` (no FMA).
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn load_moved(
        q: &mut PacketQuery,
        world: &PacketQuery,
        first: usize,
        rays: Option<&RaySet>,
        m: Option<&Affine3A>,
        loaded: &mut RaySet,
    ) {
        let cols = m.map(|m| {
            let c = [
                m.matrix3.x_axis,
                m.matrix3.y_axis,
                m.matrix3.z_axis,
                m.translation,
            ];
            c.map(|v| [v.x, v.y, v.z].map(|x| _mm256_set1_ps(x)))
        });
        let zero = _mm256_setzero_ps();
        for g in first / 8..world.len.div_ceil(8) {
            let at = 8 * g;
            let t = _mm256_load_ps(world.t.as_ptr().add(at));
            let tn = _mm256_load_ps(world.tnear.as_ptr().add(at));
            let mut take = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(t, tn)) as u32;
            if g == first / 8 {
                take &= !0u32 << (first % 8);
            }
            if at + 8 > world.len {
                take &= !(!0u32 << (world.len - at));
            }
            if let Some(s) = rays {
                take &= s.groups[g] as u32;
            }
            loaded.groups[g] = 0;
            if take == 0 {
                // Only `t` is read of an inactive lane.
                _mm256_store_ps(q.t.as_mut_ptr().add(at), _mm256_set1_ps(f32::NEG_INFINITY));
                continue;
            }
            let o = [0, 1, 2].map(|a| _mm256_load_ps(world.org[a].as_ptr().add(at)));
            let d = [0, 1, 2].map(|a| _mm256_load_ps(world.dir[a].as_ptr().add(at)));
            let (o, d) = match &cols {
                None => (o, d),
                Some(c) => {
                    let mul = |v: &[__m256; 3], a: usize| {
                        let s = _mm256_add_ps(
                            _mm256_mul_ps(c[0][a], v[0]),
                            _mm256_mul_ps(c[1][a], v[1]),
                        );
                        _mm256_add_ps(s, _mm256_mul_ps(c[2][a], v[2]))
                    };
                    (
                        [0, 1, 2].map(|a| _mm256_add_ps(mul(&o, a), c[3][a])),
                        [0, 1, 2].map(|a| mul(&d, a)),
                    )
                }
            };
            // Finite: x - x is 0 (NaN for infinities and NaNs); a direction not all zero.
            let mut ok = _mm256_cmp_ps::<_CMP_NEQ_UQ>(d[0], zero);
            ok = _mm256_or_ps(ok, _mm256_cmp_ps::<_CMP_NEQ_UQ>(d[1], zero));
            ok = _mm256_or_ps(ok, _mm256_cmp_ps::<_CMP_NEQ_UQ>(d[2], zero));
            for v in o.iter().chain(&d) {
                ok = _mm256_and_ps(ok, _mm256_cmp_ps::<_CMP_EQ_OQ>(_mm256_sub_ps(*v, *v), zero));
            }
            take &= _mm256_movemask_ps(ok) as u32;
            for a in 0..3 {
                _mm256_store_ps(q.org[a].as_mut_ptr().add(at), o[a]);
                _mm256_store_ps(q.dir[a].as_mut_ptr().add(at), d[a]);
            }
            _mm256_store_ps(q.tnear.as_mut_ptr().add(at), tn);
            let on = bits(take);
            let t = _mm256_blendv_ps(_mm256_set1_ps(f32::NEG_INFINITY), t, on);
            _mm256_store_ps(q.t.as_mut_ptr().add(at), t);
            _mm256_store_si256(
                q.prim.as_mut_ptr().add(at) as *mut __m256i,
                _mm256_set1_epi32(-1),
            );
            loaded.groups[g] = take as u8;
            if take != 0 && loaded.first == PACKET_MAX {
                loaded.first = at + take.trailing_zeros() as usize;
            }
        }
    }

    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn precompute(
        q: &mut PacketQuery,
        first: usize,
        groups: Option<&[u8; PACKET_MAX / 8]>,
    ) {
        let (sign, tiny, one) = (
            _mm256_set1_ps(-0.0),
            _mm256_set1_ps(TINY),
            _mm256_set1_ps(1.0),
        );
        for g in first / 8..q.len.div_ceil(8) {
            if groups.is_some_and(|m| m[g] == 0) {
                continue;
            }
            let at = 8 * g;
            let d = [0, 1, 2].map(|a| _mm256_load_ps(q.dir[a].as_ptr().add(at)));
            let abs = d.map(|x| _mm256_andnot_ps(sign, x));
            // kz = 0 if |x| >= |y| and |x| >= |z|, else 1 if |y| >= |z|, else 2.
            let z0 = _mm256_and_ps(
                _mm256_cmp_ps::<_CMP_GE_OQ>(abs[0], abs[1]),
                _mm256_cmp_ps::<_CMP_GE_OQ>(abs[0], abs[2]),
            );
            let z1 = _mm256_andnot_ps(z0, _mm256_cmp_ps::<_CMP_GE_OQ>(abs[1], abs[2]));
            let z2 = _mm256_andnot_ps(
                _mm256_or_ps(z0, z1),
                _mm256_castsi256_ps(_mm256_set1_epi32(-1)),
            );
            let pick = |x: __m256, y: __m256, z: __m256| {
                _mm256_or_ps(
                    _mm256_or_ps(_mm256_and_ps(z0, x), _mm256_and_ps(z1, y)),
                    _mm256_and_ps(z2, z),
                )
            };
            let dz = pick(d[0], d[1], d[2]);
            let neg = _mm256_cmp_ps::<_CMP_LT_OQ>(dz, _mm256_setzero_ps());
            // PERM: kz = 0: [1, 2, 0] or [2, 1, 0]; 1: [2, 0, 1] or [0, 2, 1]; 2: [0, 1, 2]
            // or [1, 0, 2], the second when dir[kz] < 0.
            let dx = _mm256_blendv_ps(pick(d[1], d[2], d[0]), pick(d[2], d[0], d[1]), neg);
            let dy = _mm256_blendv_ps(pick(d[2], d[0], d[1]), pick(d[1], d[2], d[0]), neg);
            for (a, v) in [
                _mm256_div_ps(dx, dz),
                _mm256_div_ps(dy, dz),
                _mm256_div_ps(one, dz),
            ]
            .into_iter()
            .enumerate()
            {
                _mm256_store_ps(q.shear[a].as_mut_ptr().add(at), v);
            }
            let mut par = _mm256_setzero_si256();
            for a in 0..3 {
                let t = _mm256_cmp_ps::<_CMP_LT_OQ>(abs[a], tiny);
                let safe = _mm256_blendv_ps(d[a], _mm256_or_ps(tiny, _mm256_and_ps(sign, d[a])), t);
                _mm256_store_ps(q.inv_dir[a].as_mut_ptr().add(at), _mm256_div_ps(one, safe));
                par = _mm256_or_si256(
                    par,
                    _mm256_and_si256(_mm256_castps_si256(t), _mm256_set1_epi32(1 << a)),
                );
            }
            // perm = 2 kz + neg.
            let code = _mm256_sub_epi32(
                _mm256_add_epi32(
                    _mm256_and_si256(_mm256_castps_si256(z1), _mm256_set1_epi32(2)),
                    _mm256_and_si256(_mm256_castps_si256(z2), _mm256_set1_epi32(4)),
                ),
                _mm256_castps_si256(neg),
            );
            let (mut c, mut p) = ([0i32; 8], [0i32; 8]);
            _mm256_storeu_si256(c.as_mut_ptr() as *mut __m256i, code);
            _mm256_storeu_si256(p.as_mut_ptr() as *mut __m256i, par);
            for l in 0..8 {
                q.perm[at + l] = c[l] as u8;
                q.parallel[at + l] = p[l] as u8;
            }
        }
    }
}

thread_local! {
    /// Packets reused by this thread's calls: a frame's packet call needs two (world and
    /// object space), and allocating and clearing 20 KB each per call would cost more than
    /// tracing a small object.
    static POOL: RefCell<Vec<Box<PacketQuery>>> = const { RefCell::new(Vec::new()) };
}

/// A packet borrowed from the thread's pool, returned on drop. Its lanes hold whatever the
/// previous user left: set every lane below the `len` you use.
pub struct PooledPacket(Option<Box<PacketQuery>>);

impl PooledPacket {
    pub fn take() -> Self {
        let q = POOL.with(|p| p.borrow_mut().pop());
        Self(Some(q.unwrap_or_else(PacketQuery::new)))
    }
}

impl Drop for PooledPacket {
    fn drop(&mut self) {
        if let Some(q) = self.0.take() {
            // `try_with`: during thread teardown the pool may be gone; then just free.
            let _ = POOL.try_with(|p| {
                let mut p = p.borrow_mut();
                if p.len() < 4 {
                    p.push(q);
                }
            });
        }
    }
}

impl Deref for PooledPacket {
    type Target = PacketQuery;
    fn deref(&self) -> &PacketQuery {
        self.0.as_deref().expect("present until drop")
    }
}

impl DerefMut for PooledPacket {
    fn deref_mut(&mut self) -> &mut PacketQuery {
        self.0.as_deref_mut().expect("present until drop")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both ways of precomputing against `RayPre::new`, bit for bit, on directions with zero,
    /// negative zero, subnormal, tiny, huge and tied components.
    #[test]
    fn precomputation_matches_ray_pre() {
        let vals = crate::math::COMPONENTS;
        let mut rays = Vec::new();
        for &x in &vals {
            for &y in &vals {
                for &z in &vals {
                    let r = Ray::new(Vec3::new(1.0, -2.0, 3.0), Vec3::new(x, y, z));
                    if r.is_traceable() {
                        rays.push(r);
                    }
                }
            }
        }
        assert!(rays.len() > 3000);
        let bits = |v: Vec3| v.to_array().map(f32::to_bits);
        // And `load` against `set`, on rays that are not traceable too.
        let mut odd: Vec<Ray> = rays.iter().take(300).copied().collect();
        for (i, r) in odd.iter_mut().enumerate() {
            match i % 9 {
                0 => r.org.y = f32::NAN,
                1 => r.dir.z = f32::INFINITY,
                2 => r.dir = Vec3::ZERO,
                3 => (r.tnear, r.tfar) = (2.0, 1.0),
                4 => r.tnear = f32::NAN,
                5 => (r.tnear, r.tfar) = (-3.0, 0.5),
                6 => r.org.x = f32::NEG_INFINITY,
                _ => {}
            }
        }
        for chunk in odd.chunks(PACKET_MAX - 3).chain([&odd[..13]]) {
            let (mut a, mut b) = (PacketQuery::new(), PacketQuery::new());
            a.load(chunk);
            b.len = chunk.len();
            for (i, r) in chunk.iter().enumerate() {
                b.set(i, r);
            }
            let mut p = PacketRays::new();
            p.count = chunk.len();
            for (i, r) in chunk.iter().enumerate() {
                p.set(i, r);
            }
            let (mut c, mut d) = (PacketQuery::new(), PacketQuery::new());
            c.load_soa(&p);
            d.load_soa_scalar(&p);
            for (i, r) in chunk.iter().enumerate() {
                let f = |q: &PacketQuery| {
                    let (o, d) = q.org_dir(i);
                    (bits(o), bits(d), q.tnear[i].to_bits(), q.t[i].to_bits())
                };
                assert_eq!(f(&a), f(&b), "load, ray {i}: {r:?}");
                assert_eq!(f(&c), f(&b), "load_soa, ray {i}: {r:?}");
                assert_eq!(f(&d), f(&b), "load_soa_scalar, ray {i}: {r:?}");
            }
        }
        for simd in [true, false] {
            let mut q = PacketQuery::new();
            for chunk in rays.chunks(PACKET_MAX) {
                q.len = chunk.len();
                for (i, r) in chunk.iter().enumerate() {
                    q.set(i, r);
                }
                if simd {
                    q.precompute(0);
                } else {
                    q.precompute_scalar(0);
                }
                for (i, r) in chunk.iter().enumerate() {
                    let (want, got) = (RayPre::new(r.org, r.dir), q.ray(i));
                    let d = r.dir;
                    assert_eq!(bits(got.org), bits(want.org));
                    assert_eq!(bits(got.dir), bits(want.dir));
                    assert_eq!(bits(got.inv_dir), bits(want.inv_dir), "{d} simd {simd}");
                    assert_eq!(bits(got.s), bits(want.s), "{d} simd {simd}");
                    assert_eq!(got.k, want.k, "{d} simd {simd}");
                    assert_eq!(got.parallel, want.parallel, "{d} simd {simd}");
                }
            }
        }
    }
}
