//! Single rays through the grid: the 3D-DDA of Amanatides and Woo (1987), front to back,
//! skipping empty macrocells in one step, testing a triangle that spans several cells once
//! per ray (a mailbox), and stopping in the cell where the closest hit lies (reference 7.3).

use super::macrocells::MACRO;
use super::resolution::{cell_coord, PAD};
use super::Grid;
use crate::accel::isa::Isa;
use crate::accel::kernels::one_ray::{Kernel, Scalar};
use crate::accel::kernels::{TriBlock, LANES};
use crate::accel::widen::{widen_exit, widen_t, WIDEN};
use crate::accel::ObjHit;
use crate::math::RayPre;

/// Closest hit with `tnear < t < hit.t`; updates `hit`.
pub(super) fn closest(g: &Grid, r: &RayPre, tnear: f32, hit: &mut ObjHit) -> bool {
    match g.isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2` is only chosen when the CPU supports AVX2.
        Isa::Avx2 => unsafe { x86::closest_avx2(g, r, tnear, hit) },
        _ => closest_with(g, r, tnear, hit, &mut Scalar),
    }
}

/// Whether a triangle lies in `(tnear, tfar)`.
pub(super) fn any(g: &Grid, r: &RayPre, tnear: f32, tfar: f32) -> bool {
    match g.isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Isa::Avx2 => unsafe { x86::any_avx2(g, r, tnear, tfar) },
        _ => any_with(g, r, tnear, tfar, &mut Scalar),
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::*;
    use crate::accel::kernels::one_ray::Avx2;

    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn closest_avx2(g: &Grid, r: &RayPre, tnear: f32, hit: &mut ObjHit) -> bool {
        closest_with(g, r, tnear, hit, &mut Avx2)
    }

    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn any_avx2(g: &Grid, r: &RayPre, tnear: f32, tfar: f32) -> bool {
        any_with(g, r, tnear, tfar, &mut Avx2)
    }
}

#[inline(always)]
pub(super) fn closest_with<K: Kernel>(
    g: &Grid,
    r: &RayPre,
    tnear: f32,
    hit: &mut ObjHit,
    k: &mut K,
) -> bool {
    match (g.options.macrocells, g.options.mailbox) {
        (true, true) => walk::<K, false, true, true>(g, r, tnear, hit, k),
        (true, false) => walk::<K, false, true, false>(g, r, tnear, hit, k),
        (false, true) => walk::<K, false, false, true>(g, r, tnear, hit, k),
        (false, false) => walk::<K, false, false, false>(g, r, tnear, hit, k),
    }
}

#[inline(always)]
pub(super) fn any_with<K: Kernel>(g: &Grid, r: &RayPre, tnear: f32, tfar: f32, k: &mut K) -> bool {
    let mut hit = ObjHit::miss(tfar);
    match (g.options.macrocells, g.options.mailbox) {
        (true, true) => walk::<K, true, true, true>(g, r, tnear, &mut hit, k),
        (true, false) => walk::<K, true, true, false>(g, r, tnear, &mut hit, k),
        (false, true) => walk::<K, true, false, true>(g, r, tnear, &mut hit, k),
        (false, false) => walk::<K, true, false, false>(g, r, tnear, &mut hit, k),
    }
}

/// Whether single precision resolves the ray's cells along every axis it moves on: its
/// boundary distances are far apart against their rounding, and its points within the
/// interval are placed to a fraction of the triangles' padding. Rays of absurd direction
/// against the grid (an instance scaled by 1e22, say) are not; they take `segment_box`.
#[inline(always)]
fn resolvable(g: &Grid, r: &RayPre, t0: f32, t1: f32) -> bool {
    let s = &g.shape;
    let t = t0.abs().max(t1.abs());
    (0..3).all(|a| {
        if r.parallel & (1 << a) != 0 {
            return true;
        }
        let delta = (s.cell[a] * r.inv_dir[a]).abs();
        let base = ((s.lo[a] - r.org[a]) * r.inv_dir[a]).abs();
        let reach = r.org[a].abs() + (r.dir[a] * t).abs();
        // Distances: a few ulps of the largest against a cell's crossing; points: an ulp
        // of the largest coordinate against the padding.
        delta >= t.max(base) * (1.0 / 16384.0) && reach * (1.0 / 4_194_304.0) <= s.cell[a] * PAD
    })
}

/// The closest hit (or, for `ANY`, any hit) among the triangles of every cell of the box
/// around the ray's segment `t0..t1`, widened by the rounding of its end points: the walk
/// for rays `resolvable` refuses, slow but conservative.
#[cold]
#[inline(never)]
fn segment_box<K: Kernel, const ANY: bool>(
    g: &Grid,
    r: &RayPre,
    tnear: f32,
    hit: &mut ObjHit,
    t0: f32,
    t1: f32,
    k: &mut K,
) -> bool {
    let s = &g.shape;
    let t = t0.abs().max(t1.abs());
    let mut range = ([0u32; 3], [0u32; 3]);
    for a in 0..3 {
        let (p0, p1) = (r.org[a] + r.dir[a] * t0, r.org[a] + r.dir[a] * t1);
        let err = (r.org[a].abs() + (r.dir[a] * t).abs()) * (1.0 / 1_048_576.0);
        let (lo, hi) = (p0.min(p1) - err, p0.max(p1) + err);
        let top = (s.dims[a] - 1) as f32;
        range.0[a] = cell_coord((lo - s.lo[a]) * s.inv_cell[a] - PAD, top);
        range.1[a] = cell_coord((hi - s.lo[a]) * s.inv_cell[a] + PAD, top);
    }
    let mut mail = Mailbox([u32::MAX; MAILBOX]);
    let mut block = TriBlock::EMPTY;
    let mut found = false;
    let mut test = |ids: &[u32], hit: &mut ObjHit| {
        K::gather(&mut block, &g.tris, ids);
        if ANY {
            k.any(&block, ids.len(), r, tnear, hit.t)
        } else {
            found |= k.closest(&block, ids.len(), r, tnear, hit);
            false
        }
    };
    for z in range.0[2]..=range.1[2] {
        for y in range.0[1]..=range.1[1] {
            for x in range.0[0]..=range.1[0] {
                let (mut ids, mut n) = ([0u32; LANES], 0);
                for &t in g.cell(s.index([x, y, z])) {
                    if mail.seen(t) {
                        continue;
                    }
                    ids[n] = t;
                    n += 1;
                    if n == LANES {
                        if test(&ids, hit) {
                            return true;
                        }
                        n = 0;
                    }
                }
                if n > 0 && test(&ids[..n], hit) {
                    return true;
                }
            }
        }
    }
    found
}

/// The ray's interval inside the grid's box, widened at both ends (three roundings per slab
/// distance, as the BVH's box tests allow for): rounding never loses the box. `None` when
/// the ray misses it.
#[inline(always)]
fn clip(g: &Grid, r: &RayPre, tnear: f32, tfar: f32) -> Option<(f32, f32)> {
    let b = g.shape.bounds();
    let (mut t0, mut t1) = (tnear, widen_t(tfar));
    for a in 0..3 {
        if r.parallel & (1 << a) != 0 {
            if !(r.org[a] >= b.min[a] && r.org[a] <= b.max[a]) {
                return None;
            }
        } else {
            let ta = (b.min[a] - r.org[a]) * r.inv_dir[a];
            let tb = (b.max[a] - r.org[a]) * r.inv_dir[a];
            let (enter, exit) = (ta.min(tb), ta.max(tb));
            t0 = t0.max((enter * WIDEN).min(enter * (2.0 - WIDEN)));
            t1 = t1.min(widen_exit(exit));
        }
    }
    (t0 <= t1).then_some((t0, t1))
}

/// Whether the walk can place the ray's cells (`resolvable` over its interval in the
/// grid's box; true for a ray that misses the box). Packets trace the others ray by ray.
pub(super) fn walkable(g: &Grid, r: &RayPre, tnear: f32, tfar: f32) -> bool {
    clip(g, r, tnear, tfar).is_none_or(|(t0, t1)| resolvable(g, r, t0, t1))
}

/// Triangles a ray remembers having tested, by the low bits of their index: a cache that
/// forgets under collisions, so a triangle is at worst tested again (Havran's hashed
/// mailbox; per ray, so concurrent rays share nothing).
struct Mailbox([u32; MAILBOX]);

const MAILBOX: usize = 32;

impl Mailbox {
    /// Whether `t` was tested already; records it.
    #[inline(always)]
    fn seen(&mut self, t: u32) -> bool {
        let slot = &mut self.0[t as usize % MAILBOX];
        let seen = *slot == t;
        *slot = t;
        seen
    }
}

/// The walk. `ANY`: stop at the first hit; `MACRO_SKIP`: walk macrocells first (a 3D-DDA
/// over blocks of `MACRO`^3 cells) and cells only inside the full ones; `MAIL`: mailbox.
#[inline(always)]
fn walk<K: Kernel, const ANY: bool, const MACRO_SKIP: bool, const MAIL: bool>(
    g: &Grid,
    r: &RayPre,
    tnear: f32,
    hit: &mut ObjHit,
    k: &mut K,
) -> bool {
    let s = &g.shape;
    let (org, dir, inv) = (r.org.to_array(), r.dir.to_array(), r.inv_dir.to_array());
    let lo = s.lo.to_array();
    let Some((t0, t1)) = clip(g, r, tnear, hit.t) else {
        return false;
    };
    if !resolvable(g, r, t0, t1) {
        return segment_box::<K, ANY>(g, r, tnear, hit, t0, t1, k);
    }
    let mut w = Walker {
        g,
        step: [0; 3],
        // Distance to boundary plane k on axis a: `base[a] + k delta[a]` (a plane's
        // position `lo + k cell` minus the origin, over the direction, in two roundings
        // fewer than computing it; the error stays far below the triangles' padding).
        base: [0.0; 3],
        delta: [0.0; 3],
        org,
        dir,
        lo,
        moving: [false; 3],
        ahead: [0; 3],
        mail: Mailbox([u32::MAX; MAILBOX]),
        block: TriBlock::EMPTY,
        found: false,
        tnear,
        t1,
    };
    for a in 0..3 {
        w.moving[a] = r.parallel & (1 << a) == 0;
        if w.moving[a] {
            w.step[a] = if dir[a] > 0.0 { 1 } else { -1 };
            w.ahead[a] = (dir[a] > 0.0) as u32;
            w.base[a] = (lo[a] - org[a]) * inv[a];
            w.delta[a] = s.cell[a] * inv[a];
        }
    }
    let all = ([0; 3], s.dims.map(|d| d - 1));
    if !MACRO_SKIP {
        let c = w.cell_at(t0, all);
        w.cells::<K, ANY, MAIL>(r, hit, c, all, k);
        return w.found;
    }
    let top = g.cells.macrocells.dims.map(|d| d - 1);
    let mut m = w.cell_at(t0, all).map(|x| x / MACRO);
    let macro_range = |m: [u32; 3]| {
        let lo = m.map(|x| x * MACRO);
        let hi = [0, 1, 2].map(|a| (lo[a] + MACRO - 1).min(s.dims[a] - 1));
        (lo, hi)
    };
    let mut next = [f32::INFINITY; 3];
    for a in 0..3 {
        if w.moving[a] {
            next[a] = w.macro_face(a, m[a]);
        }
    }
    let mut t_in = t0;
    loop {
        if g.cells.macrocells.is_full(m) {
            let range = macro_range(m);
            let c = w.cell_at(t_in, range);
            if w.cells::<K, ANY, MAIL>(r, hit, c, range, k) {
                return w.found;
            }
        }
        let e = argmin(next);
        t_in = next[e];
        if t_in >= t1 || (!ANY && t_in >= hit.t) {
            return w.found;
        }
        m[e] = m[e].wrapping_add_signed(w.step[e]);
        if m[e] > top[e] {
            return w.found;
        }
        next[e] = w.macro_face(e, m[e]);
    }
}

/// One ray's walk through the grid's cells.
struct Walker<'a> {
    g: &'a Grid,
    step: [i32; 3],
    base: [f32; 3],
    delta: [f32; 3],
    org: [f32; 3],
    dir: [f32; 3],
    lo: [f32; 3],
    moving: [bool; 3],
    /// 1 where the ray moves up the axis, else 0.
    ahead: [u32; 3],
    mail: Mailbox,
    block: TriBlock,
    found: bool,
    /// The ray's `tnear`, and the end of its interval inside the grid.
    tnear: f32,
    t1: f32,
}

/// Inclusive cell coordinates `(lo, hi)` of a box of cells.
type Range = ([u32; 3], [u32; 3]);

impl Walker<'_> {
    /// Distance to boundary plane `k` on axis `a`.
    #[inline(always)]
    fn plane(&self, a: usize, k: u32) -> f32 {
        self.base[a] + k as f32 * self.delta[a]
    }

    /// Distance to the face the ray leaves macrocell coordinate `m` by on axis `a`
    /// (branch-free: `ahead[a]` is 1 when the ray moves up the axis).
    #[inline(always)]
    fn macro_face(&self, a: usize, m: u32) -> f32 {
        let k = ((m + self.ahead[a]) * MACRO).min(self.g.shape.dims[a]);
        self.plane(a, k)
    }

    /// The cell inside `range` the ray is in at distance `t`.
    #[inline(always)]
    fn cell_at(&self, t: f32, range: Range) -> [u32; 3] {
        let s = &self.g.shape;
        [0, 1, 2].map(|a| {
            let p = if self.moving[a] {
                self.org[a] + self.dir[a] * t
            } else {
                self.org[a]
            };
            let c = cell_coord((p - self.lo[a]) * s.inv_cell[a], (s.dims[a] - 1) as f32);
            c.clamp(range.0[a], range.1[a])
        })
    }

    /// Walks the cells of `range` from cell `c` on, testing each cell's triangles; true
    /// when the walk is over (a hit for `ANY`, the closest hit found, or the interval's end
    /// reached), false when the ray left `range` still searching.
    #[inline(always)]
    fn cells<K: Kernel, const ANY: bool, const MAIL: bool>(
        &mut self,
        r: &RayPre,
        hit: &mut ObjHit,
        mut c: [u32; 3],
        range: Range,
        k: &mut K,
    ) -> bool {
        let s = &self.g.shape;
        let mut next = [f32::INFINITY; 3];
        for a in 0..3 {
            if self.moving[a] {
                next[a] = self.cell_face(a, c[a]);
            }
        }
        loop {
            // The cell's triangles not yet tested, eight at a time with the shared kernel.
            let mut ids = [0u32; LANES];
            let mut n = 0;
            for &t in self.g.cell(s.index(c)) {
                if MAIL && self.mail.seen(t) {
                    continue;
                }
                ids[n] = t;
                n += 1;
                if n == LANES {
                    if self.test::<K, ANY>(r, hit, &ids, k) {
                        return true;
                    }
                    n = 0;
                }
            }
            if n > 0 && self.test::<K, ANY>(r, hit, &ids[..n], k) {
                return true;
            }
            // A hit before this cell's exit is the closest: later cells lie beyond it (and
            // triangles reaching back into this cell, within the padding, are listed here).
            let t_exit = next[0].min(next[1]).min(next[2]);
            if t_exit >= self.t1 || (!ANY && hit.t <= t_exit) {
                return true;
            }
            let a = argmin(next);
            c[a] = c[a].wrapping_add_signed(self.step[a]);
            if c[a] < range.0[a] || c[a] > range.1[a] {
                return false;
            }
            next[a] = self.cell_face(a, c[a]);
        }
    }

    /// Distance to the face the ray leaves cell coordinate `c` by on axis `a`.
    #[inline(always)]
    fn cell_face(&self, a: usize, c: u32) -> f32 {
        self.plane(a, c + self.ahead[a])
    }

    /// Tests the triangles `ids`; true when an occlusion ray is done.
    #[inline(always)]
    fn test<K: Kernel, const ANY: bool>(
        &mut self,
        r: &RayPre,
        hit: &mut ObjHit,
        ids: &[u32],
        k: &mut K,
    ) -> bool {
        let (n, tnear) = (ids.len(), self.tnear);
        K::gather(&mut self.block, &self.g.tris, ids);
        if ANY {
            self.found = k.any(&self.block, n, r, tnear, hit.t);
            self.found
        } else {
            self.found |= k.closest(&self.block, n, r, tnear, hit);
            false
        }
    }
}

/// The axis of the nearest boundary, with selects rather than branches (which axis comes
/// next is what a DDA cannot predict).
#[inline(always)]
fn argmin(v: [f32; 3]) -> usize {
    let first = (v[1] < v[0]) as usize;
    let near = if first == 1 { v[1] } else { v[0] };
    if v[2] < near {
        2
    } else {
        first
    }
}
