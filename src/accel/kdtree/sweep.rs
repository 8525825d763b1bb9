//! The exact SAH sweep (Wald and Havran 2006; reference 5.1.2): over each axis' sorted split
//! candidates with the running counts of triangles below, in and above the plane, the
//! cheapest split of a node. Every builder evaluates small nodes with it.

use super::cost;
use super::events::{Event, END, PLANAR, START};
use crate::math::Aabb;

/// The cheapest split of a node.
pub(super) struct Split {
    pub(super) axis: usize,
    pub(super) pos: f32,
    /// Triangles lying in the plane go below it (else above).
    pub(super) planar_below: bool,
    pub(super) cost: f64,
}

/// The cheapest split of a node's events, by a sweep over each axis' sorted candidates
/// with the running counts of triangles below, in and above the plane.
pub(super) fn best_split(ev: &[Vec<Event>; 3], n: usize, cell: &Aabb) -> Option<Split> {
    let ext = cell.extent().as_dvec3();
    let total = cell.area_f64();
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
