//! Single rays through the grid: the 3D-DDA of Amanatides and Woo (1987), front to back,
//! skipping empty macrocells in one step, testing a triangle that spans several cells once
//! per ray (a mailbox), and stopping in the cell where the closest hit lies (reference 7.3).

use super::macrocells::MACRO;
use super::resolution::cell_coord;
use super::Grid;
use crate::accel::isa::Isa;
use crate::accel::kernels::one_ray::{Kernel, Scalar};
use crate::accel::kernels::{TriBlock, LANES};
use crate::accel::ObjHit;
use crate::math::RayPre;

/// Closest hit with `tnear < t < hit.t`; updates `hit`.
pub(super) fn closest(g: &Grid, r: &RayPre, tnear: f32, hit: &mut ObjHit) -> bool {
    match g.isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2` is only chosen when the CPU supports AVX2.
        Isa::Avx2 => unsafe { x86::closest_avx2(g, r, tnear, hit) },
        _ => closest_with::<Scalar>(g, r, tnear, hit),
    }
}

/// Whether a triangle lies in `(tnear, tfar)`.
pub(super) fn any(g: &Grid, r: &RayPre, tnear: f32, tfar: f32) -> bool {
    match g.isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Isa::Avx2 => unsafe { x86::any_avx2(g, r, tnear, tfar) },
        _ => any_with::<Scalar>(g, r, tnear, tfar),
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::*;
    use crate::accel::kernels::one_ray::Avx2;

    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn closest_avx2(g: &Grid, r: &RayPre, tnear: f32, hit: &mut ObjHit) -> bool {
        closest_with::<Avx2>(g, r, tnear, hit)
    }

    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn any_avx2(g: &Grid, r: &RayPre, tnear: f32, tfar: f32) -> bool {
        any_with::<Avx2>(g, r, tnear, tfar)
    }
}

#[inline(always)]
fn closest_with<K: Kernel>(g: &Grid, r: &RayPre, tnear: f32, hit: &mut ObjHit) -> bool {
    match (g.options.macrocells, g.options.mailbox) {
        (true, true) => walk::<K, false, true, true>(g, r, tnear, hit),
        (true, false) => walk::<K, false, true, false>(g, r, tnear, hit),
        (false, true) => walk::<K, false, false, true>(g, r, tnear, hit),
        (false, false) => walk::<K, false, false, false>(g, r, tnear, hit),
    }
}

#[inline(always)]
fn any_with<K: Kernel>(g: &Grid, r: &RayPre, tnear: f32, tfar: f32) -> bool {
    let mut hit = ObjHit::miss(tfar);
    match (g.options.macrocells, g.options.mailbox) {
        (true, true) => walk::<K, true, true, true>(g, r, tnear, &mut hit),
        (true, false) => walk::<K, true, true, false>(g, r, tnear, &mut hit),
        (false, true) => walk::<K, true, false, true>(g, r, tnear, &mut hit),
        (false, false) => walk::<K, true, false, false>(g, r, tnear, &mut hit),
    }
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
) -> bool {
    let s = &g.shape;
    let b = s.bounds();
    let (org, dir, inv) = (r.org.to_array(), r.dir.to_array(), r.inv_dir.to_array());
    let (lo, bmin, bmax) = (s.lo.to_array(), b.min.to_array(), b.max.to_array());
    // The ray's interval inside the grid's box.
    let (mut t0, mut t1) = (tnear, hit.t);
    for a in 0..3 {
        if r.parallel & (1 << a) != 0 {
            if !(org[a] >= bmin[a] && org[a] <= bmax[a]) {
                return false;
            }
        } else {
            let ta = (bmin[a] - org[a]) * inv[a];
            let tb = (bmax[a] - org[a]) * inv[a];
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
    }
    if t0 > t1 {
        return false;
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
        w.cells::<K, ANY, MAIL>(r, tnear, hit, c, all, t1);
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
            if w.cells::<K, ANY, MAIL>(r, tnear, hit, c, range, t1) {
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
        tnear: f32,
        hit: &mut ObjHit,
        mut c: [u32; 3],
        range: Range,
        t1: f32,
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
                    if self.test::<K, ANY>(r, tnear, hit, &ids) {
                        return true;
                    }
                    n = 0;
                }
            }
            if n > 0 && self.test::<K, ANY>(r, tnear, hit, &ids[..n]) {
                return true;
            }
            // A hit before this cell's exit is the closest: later cells lie beyond it (and
            // triangles reaching back into this cell, within the padding, are listed here).
            let t_exit = next[0].min(next[1]).min(next[2]);
            if t_exit >= t1 || (!ANY && hit.t <= t_exit) {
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
        tnear: f32,
        hit: &mut ObjHit,
        ids: &[u32],
    ) -> bool {
        let n = ids.len();
        K::gather(&mut self.block, &self.g.tris, ids);
        if ANY {
            self.found = K::any(&self.block, n, r, tnear, hit.t);
            self.found
        } else {
            self.found |= K::closest(&self.block, n, r, tnear, hit);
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
