//! The exact SAH build in O(N log N) (Wald and Havran 2006; reference 5.1.1-5.1.2): every
//! triangle's clipped bounds give the split candidates, sorted once at the root and kept
//! sorted through every split; each node sweeps its candidates on all three axes and takes
//! the cheapest split, or stays a leaf when no split beats it.

use super::clip::part_in;
use super::cost;
use super::events::{self, distribute, Event, END, PLANAR, START};
use super::sides::{classify, Side};
use super::sweep::{best_split, Split};
use super::tree::{Ref, Tree};
use crate::error::{try_vec, Result};
use crate::geometry::TriangleMesh;
use crate::math::Aabb;

/// Nodes with more triangles build their two children in parallel.
const PARALLEL_MIN: usize = 2048;

/// Builds the tree over `refs` (triangles of `mesh` with their bounds in `cell`) within
/// `cell`; in parallel when `parallel`.
pub(super) fn build(mesh: &TriangleMesh, refs: &[Ref], cell: Aabb, parallel: bool) -> Result<Tree> {
    let axis_events = |k: usize| -> Result<Vec<Event>> {
        let mut ev = try_vec(2 * refs.len())?;
        for r in refs {
            events::push(&mut ev, &r.bounds, k, r.tri);
        }
        if parallel {
            use rayon::slice::ParallelSliceMut;
            ev.par_sort_unstable_by_key(|e| e.key());
        } else {
            ev.sort_unstable_by_key(|e| e.key());
        }
        Ok(ev)
    };
    let (x, (y, z)) = if parallel {
        rayon::join(
            || axis_events(0),
            || rayon::join(|| axis_events(1), || axis_events(2)),
        )
    } else {
        (axis_events(0), (axis_events(1), axis_events(2)))
    };
    let b = Builder {
        mesh,
        max_depth: cost::max_depth(refs.len()),
        parallel,
    };
    b.node([x?, y?, z?], refs.len(), cell, 0)
}

struct Builder<'a> {
    mesh: &'a TriangleMesh,
    max_depth: usize,
    parallel: bool,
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
        let (below, above) = if self.parallel && n >= PARALLEL_MIN {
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
                    if let Some(b) = part_in(mesh, t, cell) {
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
