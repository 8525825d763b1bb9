//! The binned SAH build (Popov, Günther, Seidel, Slusallek 2006; reference 5.1.4): each large
//! node counts where its triangles' clipped bounds start and end in bins on all three axes
//! and splits at the cheapest bin boundary; nodes of few triangles are swept exactly. The
//! two children build in parallel, and the binning of large nodes is itself parallel (the
//! upper levels, as in Shevtsov et al. 2007, 5.1.6).

use rayon::prelude::*;

use super::clip::part_in;
use super::cost;
use super::events::{self, Event};
use super::sweep::{best_split, Split};
use super::tree::{Plan, Ref, Tree};
use crate::error::{try_vec, Result};
use crate::geometry::TriangleMesh;
use crate::math::Aabb;

/// Most bins per axis; a node uses about one per four triangles, at least eight: candidates
/// cost time, and a small node gains little from many.
const BINS: usize = 32;
/// Nodes with at most this many triangles are swept exactly.
const EXACT_MAX: usize = 8;
/// Nodes with more triangles build their two children in parallel.
const PARALLEL_MIN: usize = 2048;
/// Nodes with more triangles bin in parallel.
const PARALLEL_BINNING_MIN: usize = 32 * 1024;

/// Builds the tree over `refs` (triangles of `mesh` with their bounds in `cell`) within
/// `cell`, as `plan` says.
pub(super) fn build(mesh: &TriangleMesh, refs: Vec<Ref>, cell: Aabb, plan: Plan) -> Result<Tree> {
    let b = Builder {
        mesh,
        max_depth: cost::max_depth(refs.len()),
        plan,
    };
    b.node(refs, cell, 0)
}

struct Builder<'a> {
    mesh: &'a TriangleMesh,
    max_depth: usize,
    plan: Plan,
}

/// Per axis and bin, how many bounds start and end there.
#[derive(Clone, Copy)]
struct Bins {
    starts: [[u32; BINS]; 3],
    ends: [[u32; BINS]; 3],
}

impl Bins {
    const ZERO: Bins = Bins {
        starts: [[0; BINS]; 3],
        ends: [[0; BINS]; 3],
    };

    /// Counts `b` in bins `0..=last` of each axis.
    #[inline(always)]
    fn add(&mut self, b: &Aabb, lo: [f32; 3], scale: [f32; 3], last: f32) {
        for k in 0..3 {
            let bin = |x: f32| {
                let f = ((x - lo[k]) * scale[k]).clamp(0.0, last);
                // SAFETY: clamped to `0..=last` (bounds and cells are finite, so no NaN).
                unsafe { f.to_int_unchecked::<u32>() as usize }
            };
            self.starts[k][bin(b.min[k])] += 1;
            self.ends[k][bin(b.max[k])] += 1;
        }
    }

    fn sum(mut self, o: &Bins) -> Bins {
        for k in 0..3 {
            for i in 0..BINS {
                self.starts[k][i] += o.starts[k][i];
                self.ends[k][i] += o.ends[k][i];
            }
        }
        self
    }
}

impl Builder<'_> {
    fn node(&self, refs: Vec<Ref>, cell: Aabb, depth: usize) -> Result<Tree> {
        let n = refs.len();
        if n <= self.plan.lazy_max && n > 0 {
            return Ok(Tree::Lazy(refs));
        }
        let best = if depth >= self.max_depth {
            None
        } else if n <= EXACT_MAX {
            exact_split(&refs, &cell)?
        } else {
            binned_split(&refs, &cell, self.plan.parallel)
        };
        let Some(s) = best.filter(|s| s.cost < cost::leaf(n)) else {
            return Ok(Tree::Leaf(refs.iter().map(|r| r.tri).collect()));
        };
        let (mut below_cell, mut above_cell) = (cell, cell);
        below_cell.max[s.axis] = s.pos;
        above_cell.min[s.axis] = s.pos;
        let (below, above) = self.partition(refs, &s, &below_cell, &above_cell)?;
        let recurse = |refs, c| self.node(refs, c, depth + 1);
        let (below, above) = if self.plan.parallel && n >= PARALLEL_MIN {
            rayon::join(|| recurse(below, below_cell), || recurse(above, above_cell))
        } else {
            (recurse(below, below_cell), recurse(above, above_cell))
        };
        Ok(Tree::Inner {
            axis: s.axis,
            split: s.pos,
            below: Box::new(below?),
            above: Box::new(above?),
        })
    }

    /// The children's triangles: those on one side keep their bounds, those straddling the
    /// plane are clipped to each child (perfect splits). Planar ones lying in the plane go
    /// where the split says.
    fn partition(
        &self,
        refs: Vec<Ref>,
        s: &Split,
        below_cell: &Aabb,
        above_cell: &Aabb,
    ) -> Result<(Vec<Ref>, Vec<Ref>)> {
        let (k, p) = (s.axis, s.pos);
        let (mut below, mut above) = (try_vec(refs.len())?, try_vec(refs.len())?);
        for r in refs {
            let (lo, hi) = (r.bounds.min[k], r.bounds.max[k]);
            if lo == p && hi == p {
                if s.planar_below {
                    below.push(r);
                } else {
                    above.push(r);
                }
            } else if hi <= p {
                below.push(r);
            } else if lo >= p {
                above.push(r);
            } else {
                for (out, cell) in [(&mut below, below_cell), (&mut above, above_cell)] {
                    if !self.plan.clip {
                        // The bounds cut at the plane: conservative, and cheap.
                        let b = Aabb::new(r.bounds.min.max(cell.min), r.bounds.max.min(cell.max));
                        out.push(Ref {
                            tri: r.tri,
                            bounds: b,
                        });
                    } else if let Some(b) = part_in(self.mesh, r.tri, cell) {
                        out.push(Ref {
                            tri: r.tri,
                            bounds: Aabb::new(b.min.max(r.bounds.min), b.max.min(r.bounds.max)),
                        });
                    }
                }
            }
        }
        Ok((below, above))
    }
}

/// The exact SAH split of a small node: its events sorted per axis and swept.
fn exact_split(refs: &[Ref], cell: &Aabb) -> Result<Option<Split>> {
    let mut ev: [Vec<Event>; 3] = Default::default();
    for (k, evk) in ev.iter_mut().enumerate() {
        *evk = try_vec(2 * refs.len())?;
        for r in refs {
            events::push(evk, &r.bounds, k, r.tri);
        }
        evk.sort_unstable_by_key(|e| e.key());
    }
    Ok(best_split(&ev, refs.len(), cell))
}

/// The cheapest split at a bin boundary, from the counts of bounds starting and ending in
/// each bin: a boundary has below it the bounds starting in lower bins, above it those
/// ending in higher ones.
fn binned_split(refs: &[Ref], cell: &Aabb, parallel: bool) -> Option<Split> {
    let ext = cell.max - cell.min;
    let lo = cell.min.to_array();
    let bins_used = (refs.len() / 4).clamp(8, BINS);
    let last = (bins_used - 1) as f32;
    let scale = [0, 1, 2].map(|k| {
        if ext[k] > 0.0 {
            bins_used as f32 / ext[k]
        } else {
            0.0
        }
    });
    let bins = if parallel && refs.len() >= PARALLEL_BINNING_MIN {
        refs.par_chunks(4096)
            .fold(
                || Bins::ZERO,
                |mut b, chunk| {
                    chunk.iter().for_each(|r| b.add(&r.bounds, lo, scale, last));
                    b
                },
            )
            .reduce(|| Bins::ZERO, |a, b| a.sum(&b))
    } else {
        let mut b = Bins::ZERO;
        refs.iter().for_each(|r| b.add(&r.bounds, lo, scale, last));
        b
    };
    let e = ext.as_dvec3();
    let total = cell.area_f64();
    if !(total > 0.0 && total.is_finite()) {
        return None;
    }
    let mut best: Option<Split> = None;
    for k in 0..3 {
        if scale[k] == 0.0 {
            continue;
        }
        let (a, b) = (e[(k + 1) % 3], e[(k + 2) % 3]);
        let rel_area = |d: f64| 2.0 * (a * b + d * (a + b)) / total;
        let (mut below, mut above) = (0usize, refs.len());
        for j in 1..bins_used {
            below += bins.starts[k][j - 1] as usize;
            above -= bins.ends[k][j - 1] as usize;
            let pos = cell.min[k] + ext[k] * (j as f32 / bins_used as f32);
            if !(pos > cell.min[k] && pos < cell.max[k]) {
                continue;
            }
            let d = (pos - cell.min[k]) as f64;
            let c = cost::split(rel_area(d), rel_area(e[k] - d), below, above);
            if best.as_ref().is_none_or(|s| c < s.cost) {
                best = Some(Split {
                    axis: k,
                    pos,
                    // A flat bound at a boundary is binned above it.
                    planar_below: false,
                    cost: c,
                });
            }
        }
    }
    best
}
