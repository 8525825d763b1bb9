//! The exact SAH build in O(N log N) (Wald and Havran 2006; reference 5.1.1-5.1.2): every
//! triangle's clipped bounds give the split candidates, sorted once at the root and kept
//! sorted through every split; each node sweeps its candidates on all three axes and takes
//! the cheapest split, or stays a leaf when no split beats it.

use super::clip::clipped_bounds;
use super::cost;
use super::events::{self, distribute, Event, END, PLANAR, START};
use super::sides::{classify, Side};
use super::tree::Tree;
use crate::error::{try_vec, Result};
use crate::geometry::TriangleMesh;
use crate::math::Aabb;

/// Nodes with more triangles build their two children in parallel.
const PARALLEL_MIN: usize = 2048;

/// Builds the tree over `tris` (indices into `mesh`) within `cell`, their bounds.
pub(super) fn build(mesh: &TriangleMesh, tris: &[u32], cell: Aabb) -> Result<Tree> {
    let axis_events = |k: usize| -> Result<Vec<Event>> {
        let mut ev = try_vec(2 * tris.len())?;
        for &t in tris {
            events::push(&mut ev, &mesh.triangle_bounds(t), k, t);
        }
        use rayon::slice::ParallelSliceMut;
        ev.par_sort_unstable_by_key(|e| e.key());
        Ok(ev)
    };
    let (x, (y, z)) = rayon::join(
        || axis_events(0),
        || rayon::join(|| axis_events(1), || axis_events(2)),
    );
    let b = Builder {
        mesh,
        max_depth: cost::max_depth(tris.len()),
    };
    b.node([x?, y?, z?], tris.len(), cell, 0)
}

struct Builder<'a> {
    mesh: &'a TriangleMesh,
    max_depth: usize,
}

/// The cheapest split of a node.
struct Split {
    axis: usize,
    pos: f32,
    /// Triangles lying in the plane go below it (else above).
    planar_below: bool,
    cost: f64,
}

/// Surface area of a box with extents `e`, in double precision (huge boxes overflow f32).
fn area(e: glam::DVec3) -> f64 {
    2.0 * (e.x * e.y + e.y * e.z + e.z * e.x)
}

impl Builder<'_> {
    /// The subtree over a node's events `ev` (of `n` triangles) in `cell` at `depth`.
    fn node(&self, ev: [Vec<Event>; 3], n: usize, cell: Aabb, depth: usize) -> Result<Tree> {
        let best = (depth < self.max_depth)
            .then(|| best_split(&ev, n, &cell))
            .flatten();
        let Some(s) = best.filter(|s| s.cost < cost::leaf(n)) else {
            let tris = ev[0].iter().filter(|e| e.kind() != END).map(|e| e.tri());
            return Ok(Tree::Leaf(tris.collect()));
        };
        let (mut below_cell, mut above_cell) = (cell, cell);
        below_cell.max[s.axis] = s.pos;
        above_cell.min[s.axis] = s.pos;
        let ([below, above], [nb, na]) = self.split(ev, &s, &below_cell, &above_cell)?;
        let recurse = |ev, n, c| self.node(ev, n, c, depth + 1);
        let (below, above) = if n >= PARALLEL_MIN {
            rayon::join(
                || recurse(below, nb, below_cell),
                || recurse(above, na, above_cell),
            )
        } else {
            (
                recurse(below, nb, below_cell),
                recurse(above, na, above_cell),
            )
        };
        Ok(Tree::Inner {
            axis: s.axis,
            split: s.pos,
            below: Box::new(below?),
            above: Box::new(above?),
        })
    }

    /// The events of both children, still sorted, and their triangle counts: triangles on
    /// one side keep their events; those straddling the plane are clipped to each child and
    /// their new events, sorted, are merged in.
    #[allow(clippy::type_complexity)]
    fn split(
        &self,
        ev: [Vec<Event>; 3],
        s: &Split,
        below_cell: &Aabb,
        above_cell: &Aabb,
    ) -> Result<([[Vec<Event>; 3]; 2], [usize; 2])> {
        let mesh = self.mesh;
        classify(mesh.len(), |sides| -> Result<_> {
            // Each triangle on one side is classified once: at its end (below), its start
            // (above), or where it lies (planar).
            let mut counts = [0usize; 2];
            for e in &ev[s.axis] {
                let side = match e.kind() {
                    END if e.pos <= s.pos => Side::Below,
                    START if e.pos >= s.pos => Side::Above,
                    PLANAR if e.pos < s.pos || (e.pos == s.pos && s.planar_below) => Side::Below,
                    PLANAR => Side::Above,
                    _ => continue,
                };
                counts[(side == Side::Above) as usize] += 1;
                sides.set(e.tri(), side);
            }
            let mut straddling = Vec::new();
            for e in &ev[s.axis] {
                if e.kind() == START && sides.get(e.tri()) == Side::Both {
                    straddling.push(e.tri());
                }
            }
            let mut fresh: [[Vec<Event>; 3]; 2] = Default::default();
            let one_side = counts;
            for (side, cell) in [below_cell, above_cell].into_iter().enumerate() {
                for f in &mut fresh[side] {
                    *f = try_vec(2 * straddling.len())?;
                }
                for &t in &straddling {
                    let tri = mesh.triangle(t);
                    // Double precision found nothing inside: keep the triangle's bounds in
                    // the cell if they overlap it, so rounding never drops a touching one.
                    let b = clipped_bounds(&tri, cell).or_else(|| {
                        let b = mesh.triangle_bounds(t);
                        let b = Aabb::new(b.min.max(cell.min), b.max.min(cell.max));
                        (b.min.cmple(b.max).all()).then_some(b)
                    });
                    if let Some(b) = b {
                        counts[side] += 1;
                        for (k, f) in fresh[side].iter_mut().enumerate() {
                            events::push(f, &b, k, t);
                        }
                    }
                }
                for f in &mut fresh[side] {
                    f.sort_unstable_by_key(|e| e.key());
                }
            }
            let mut out: [[Vec<Event>; 3]; 2] = Default::default();
            for k in 0..3 {
                let [below, above] = distribute(
                    &ev[k],
                    |e| sides.get(e.tri()),
                    one_side.map(|n| 2 * n),
                    [&fresh[0][k], &fresh[1][k]],
                )?;
                (out[0][k], out[1][k]) = (below, above);
            }
            Ok((out, counts))
        })?
    }
}

/// The cheapest split of a node's events, by a sweep over each axis' sorted candidates
/// with the running counts of triangles below, in and above the plane.
fn best_split(ev: &[Vec<Event>; 3], n: usize, cell: &Aabb) -> Option<Split> {
    let ext = (cell.max - cell.min).as_dvec3();
    let total = area(ext);
    if !(total > 0.0 && total.is_finite()) {
        return None;
    }
    let mut best: Option<Split> = None;
    for (k, evk) in ev.iter().enumerate() {
        let (cap, rim) = {
            let (a, b) = (ext[(k + 1) % 3], ext[(k + 2) % 3]);
            (a * b, a + b)
        };
        let rel_area = |d: f64| 2.0 * (cap + d * rim) / total;
        let (lo, hi) = (cell.min[k], cell.max[k]);
        let (mut below, mut above) = (0usize, n);
        let mut i = 0;
        while i < evk.len() {
            let p = evk[i].pos;
            // The events at `p`, ends, planars and starts (their sort order), in one count.
            let mut count = [0usize; 4];
            while i < evk.len() && evk[i].pos == p {
                count[evk[i].kind() as usize] += 1;
                i += 1;
            }
            let planar = count[PLANAR as usize];
            above -= planar + count[END as usize];
            if p > lo && p < hi {
                let pl = rel_area(p as f64 - lo as f64);
                let pr = rel_area(hi as f64 - p as f64);
                let with_below = cost::split(pl, pr, below + planar, above);
                let (c, planar_below) = if planar == 0 {
                    (with_below, true)
                } else {
                    let with_above = cost::split(pl, pr, below, above + planar);
                    if with_below <= with_above {
                        (with_below, true)
                    } else {
                        (with_above, false)
                    }
                };
                if best.as_ref().is_none_or(|b| c < b.cost) {
                    best = Some(Split {
                        axis: k,
                        pos: p,
                        planar_below,
                        cost: c,
                    });
                }
            }
            below += planar + count[START as usize];
        }
    }
    best
}
