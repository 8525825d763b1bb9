//! Single rays through the grid: the 3D-DDA of Amanatides and Woo (1987), front to back,
//! skipping empty macrocells in one step, testing a triangle that spans several cells once
//! per ray (a mailbox), and stopping in the cell where the closest hit lies (reference 7.3).

use super::macrocells::MACRO;
use super::Grid;
use crate::accel::ObjHit;
use crate::geometry::intersect_triangle;
use crate::math::RayPre;

/// Closest hit with `tnear < t < hit.t`; updates `hit`.
pub(super) fn closest(g: &Grid, r: &RayPre, tnear: f32, hit: &mut ObjHit) -> bool {
    match (g.options.macrocells, g.options.mailbox) {
        (true, true) => walk::<false, true, true>(g, r, tnear, hit),
        (true, false) => walk::<false, true, false>(g, r, tnear, hit),
        (false, true) => walk::<false, false, true>(g, r, tnear, hit),
        (false, false) => walk::<false, false, false>(g, r, tnear, hit),
    }
}

/// Whether a triangle lies in `(tnear, tfar)`.
pub(super) fn any(g: &Grid, r: &RayPre, tnear: f32, tfar: f32) -> bool {
    let mut hit = ObjHit::miss(tfar);
    match (g.options.macrocells, g.options.mailbox) {
        (true, true) => walk::<true, true, true>(g, r, tnear, &mut hit),
        (true, false) => walk::<true, true, false>(g, r, tnear, &mut hit),
        (false, true) => walk::<true, false, true>(g, r, tnear, &mut hit),
        (false, false) => walk::<true, false, false>(g, r, tnear, &mut hit),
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

/// The walk. `ANY`: stop at the first hit; `MACRO`: skip empty macrocells; `MAIL`: mailbox.
#[inline(always)]
fn walk<const ANY: bool, const MACRO_SKIP: bool, const MAIL: bool>(
    g: &Grid,
    r: &RayPre,
    tnear: f32,
    hit: &mut ObjHit,
) -> bool {
    let s = &g.shape;
    let b = s.bounds();
    let (org, dir, inv) = (r.org, r.dir, r.inv_dir);
    // The ray's interval inside the grid's box.
    let (mut t0, mut t1) = (tnear, hit.t);
    for a in 0..3 {
        if r.parallel & (1 << a) != 0 {
            if !(org[a] >= b.min[a] && org[a] <= b.max[a]) {
                return false;
            }
        } else {
            let ta = (b.min[a] - org[a]) * inv[a];
            let tb = (b.max[a] - org[a]) * inv[a];
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
    }
    if t0 > t1 {
        return false;
    }
    // The entry cell, and per axis the direction of steps and the distance to the next
    // boundary (infinite along an axis the ray does not move on).
    let mut c = [0u32; 3];
    let mut step = [0i32; 3];
    let mut next = [f32::INFINITY; 3];
    let t_entry = t0;
    for a in 0..3 {
        let moving = r.parallel & (1 << a) == 0;
        let p = if moving {
            org[a] + dir[a] * t_entry
        } else {
            org[a]
        };
        let f = ((p - s.lo[a]) * s.inv_cell[a]).floor();
        c[a] = f.clamp(0.0, (s.dims[a] - 1) as f32) as u32;
        if moving {
            step[a] = if dir[a] > 0.0 { 1 } else { -1 };
        }
    }
    // Distance to the face of cell coordinate `ci` that the ray leaves through on axis `a`.
    let face = |a: usize, ci: u32| -> f32 {
        let k = ci + (step[a] > 0) as u32;
        (s.lo[a] + k as f32 * s.cell[a] - org[a]) * inv[a]
    };
    for a in 0..3 {
        if step[a] != 0 {
            next[a] = face(a, c[a]);
        }
    }
    let mut mail = Mailbox([u32::MAX; MAILBOX]);
    let mut found = false;
    loop {
        let t_exit = next[0].min(next[1]).min(next[2]);
        let m = c.map(|x| x / MACRO);
        if MACRO_SKIP && !g.cells.macrocells.is_full(m) {
            // Leave the empty block: its far face on each axis, the nearest of them, and
            // on the other axes the cells the ray reaches by then.
            let mut out = [f32::INFINITY; 3];
            let mut edge = [0u32; 3];
            for a in 0..3 {
                if step[a] > 0 {
                    edge[a] = ((m[a] + 1) * MACRO).min(s.dims[a]) - 1;
                    out[a] = face(a, edge[a]);
                } else if step[a] < 0 {
                    edge[a] = m[a] * MACRO;
                    out[a] = face(a, edge[a]);
                }
            }
            let e = argmin(out);
            let t_out = out[e];
            if t_out >= t1 || (!ANY && t_out >= hit.t) {
                return found;
            }
            for a in (0..3).filter(|&a| a != e && step[a] != 0) {
                while next[a] < t_out && c[a] != edge[a] {
                    c[a] = c[a].wrapping_add_signed(step[a]);
                    next[a] = face(a, c[a]);
                }
            }
            c[e] = edge[e].wrapping_add_signed(step[e]);
            if c[e] >= s.dims[e] {
                return found;
            }
            next[e] = face(e, c[e]);
            continue;
        }
        for &t in g.cell(s.index(c)) {
            if MAIL && mail.seen(t) {
                continue;
            }
            let [v0, v1, v2] = *g.triangle(t);
            if let Some(h) = intersect_triangle(r, v0, v1, v2, tnear, hit.t) {
                if ANY {
                    return true;
                }
                *hit = ObjHit {
                    t: h.t,
                    u: h.u,
                    v: h.v,
                    prim: t,
                };
                found = true;
            }
        }
        // A hit before this cell's exit is the closest: later cells lie beyond it (and
        // triangles reaching back into this cell, within the padding, are listed here).
        if t_exit >= t1 || (!ANY && hit.t <= t_exit) {
            return found;
        }
        let a = argmin(next);
        c[a] = c[a].wrapping_add_signed(step[a]);
        if c[a] >= s.dims[a] {
            return found;
        }
        next[a] = face(a, c[a]);
    }
}

#[inline(always)]
fn argmin(v: [f32; 3]) -> usize {
    if v[0] <= v[1] && v[0] <= v[2] {
        0
    } else if v[1] <= v[2] {
        1
    } else {
        2
    }
}
