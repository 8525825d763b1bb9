//! Binned SAH build (reference section 6.4.2, after Wald 2007 and Shevtsov et al. 2007):
//! primitives are represented by their centroids, the centroid bounds are split into `BINS`
//! equal bins along their longest axis, each bin records its primitive count and the real
//! bounds of its primitives, and the SAH is evaluated at the `BINS - 1` bin boundaries. The
//! chosen split partitions the primitive references in place, quicksort-style, so a build is
//! O(N log N). Large nodes bin in parallel and the two subtrees of a split are built in
//! parallel (rayon, on the context's pool).

use rayon::prelude::*;

use super::node::Node;
use super::topdown::{build_tree, partition, Splitter, Step};
use crate::accel::SAH;
use crate::error::{try_vec, Result};
use crate::math::{Aabb, Vec3};

/// Number of bins; the reference reports 8-16 bins give near full-SAH quality.
const BINS: usize = 16;
/// Leaves hold at most this many primitives: larger sets are always split (by index when their
/// centroids coincide).
pub(crate) const MAX_LEAF: usize = 8;
/// Above this size a node bins its primitives in parallel.
const PAR_BINNING: usize = 64 * 1024;
/// Past this depth only median splits are made, bounding the depth (and so the traversal
/// stack) by `MAX_SAH_DEPTH + 32` whatever the geometry.
const MAX_SAH_DEPTH: usize = 64;
pub(crate) const MAX_DEPTH: usize = MAX_SAH_DEPTH + 33;

/// A primitive reference: its bounds and index in the input.
#[derive(Clone, Copy, Debug)]
pub struct PrimRef {
    pub bounds: Aabb,
    pub prim: u32,
}

impl PrimRef {
    #[inline]
    fn centroid(&self) -> Vec3 {
        self.bounds.center()
    }
}

/// Bounds of a set of primitives and of their centroids.
#[derive(Clone, Copy, Debug)]
struct SetBounds {
    geom: Aabb,
    cent: Aabb,
}

impl SetBounds {
    const EMPTY: SetBounds = SetBounds {
        geom: Aabb::EMPTY,
        cent: Aabb::EMPTY,
    };

    fn of(refs: &[PrimRef]) -> Self {
        let grow = |s: SetBounds, r: &PrimRef| SetBounds {
            geom: s.geom.union(r.bounds),
            cent: s.cent.grow(r.centroid()),
        };
        if refs.len() >= PAR_BINNING {
            refs.par_chunks(8192)
                .map(|c| c.iter().fold(Self::EMPTY, grow))
                .reduce(|| Self::EMPTY, Self::union)
        } else {
            refs.iter().fold(Self::EMPTY, grow)
        }
    }

    fn union(self, o: Self) -> Self {
        Self {
            geom: self.geom.union(o.geom),
            cent: self.cent.union(o.cent),
        }
    }
}

#[derive(Clone, Copy)]
struct Bins {
    count: [u32; BINS],
    bounds: [SetBounds; BINS],
}

impl Bins {
    const EMPTY: Bins = Bins {
        count: [0; BINS],
        bounds: [SetBounds::EMPTY; BINS],
    };

    /// Bins `refs` into `self`, in place: a fold passing `Bins` (about 1 KB) by value copied
    /// it for every primitive.
    #[inline]
    fn add_all(&mut self, refs: &[PrimRef], map: &BinMap) {
        for r in refs {
            let i = map.bin(r);
            self.count[i] += 1;
            let b = &mut self.bounds[i];
            b.geom = b.geom.union(r.bounds);
            b.cent = b.cent.grow(r.centroid());
        }
    }

    fn merge(mut self, o: Bins) -> Bins {
        for i in 0..BINS {
            self.count[i] += o.count[i];
            self.bounds[i] = self.bounds[i].union(o.bounds[i]);
        }
        self
    }
}

/// Maps a centroid coordinate to its bin.
#[derive(Clone, Copy)]
struct BinMap {
    axis: usize,
    lo: f32,
    scale: f32,
}

impl BinMap {
    #[inline]
    fn bin(&self, r: &PrimRef) -> usize {
        let c = r.centroid()[self.axis];
        (((c - self.lo) * self.scale) as usize).min(BINS - 1)
    }
}

/// Output of a build: nodes (root at 0, children after their parent) and the primitive
/// indices in leaf order.
pub struct Built {
    pub nodes: Vec<Node>,
    pub prims: Vec<u32>,
}

impl Built {
    /// The tree of no primitives: one empty leaf.
    pub fn empty() -> Self {
        Built {
            nodes: vec![Node::leaf(Aabb::EMPTY, 0, 0)],
            prims: Vec::new(),
        }
    }
}

/// Builds a BVH over primitives with the given bounds; fails only with `OutOfMemory`. Runs on
/// the current rayon pool (the caller installs the context's pool).
pub fn build(prim_bounds: &[Aabb]) -> Result<Built> {
    // Checked before any parallel iterator: outside a pool, rayon would start its global one.
    if prim_bounds.is_empty() {
        return Ok(Built::empty());
    }
    // `collect_into_vec` fills the reserved room without allocating again.
    let mut refs: Vec<PrimRef> = try_vec(prim_bounds.len())?;
    prim_bounds
        .par_iter()
        .enumerate()
        .map(|(i, &b)| PrimRef {
            bounds: b,
            prim: i as u32,
        })
        .collect_into_vec(&mut refs);
    let set = SetBounds::of(&refs);
    let nodes = build_tree(&Binned, &mut refs, set)?;
    let mut prims = try_vec(refs.len())?;
    prims.extend(refs.iter().map(|r| r.prim));
    Ok(Built { nodes, prims })
}

/// Chooses how to treat a node: leaf, SAH split between bins, or median split by index when the
/// centroids cannot be separated (or the depth limit is reached). Partitions `refs` for splits.
fn decide(refs: &mut [PrimRef], set: SetBounds, depth: usize) -> Step<SetBounds> {
    let n = refs.len();
    if n <= 1 {
        return Step::Leaf;
    }
    let axis = set.cent.largest_axis();
    let extent = set.cent.extent()[axis];
    if extent <= 0.0 || depth >= MAX_SAH_DEPTH {
        if n <= MAX_LEAF {
            return Step::Leaf;
        }
        return median_split(refs, axis);
    }
    let map = BinMap {
        axis,
        lo: set.cent.min[axis],
        scale: BINS as f32 * (1.0 - 1e-6) / extent,
    };
    let bin = |c: &[PrimRef]| {
        let mut b = Bins::EMPTY;
        b.add_all(c, &map);
        b
    };
    let bins = if n >= PAR_BINNING {
        refs.par_chunks(8192)
            .map(bin)
            .reduce(|| Bins::EMPTY, Bins::merge)
    } else {
        bin(refs)
    };

    // Sweep from the right to get the right-hand side of every boundary, then from the left.
    let mut right_acc = [SetBounds::EMPTY; BINS];
    let mut right_cnt = [0u32; BINS];
    let (mut acc, mut cnt) = (SetBounds::EMPTY, 0u32);
    for i in (1..BINS).rev() {
        acc = acc.union(bins.bounds[i]);
        cnt += bins.count[i];
        right_acc[i] = acc;
        right_cnt[i] = cnt;
    }
    let parent_area = set.geom.area().max(f32::MIN_POSITIVE);
    let (mut best, mut best_cost) = (0usize, f32::INFINITY);
    let (mut acc, mut cnt) = (SetBounds::EMPTY, 0u32);
    for i in 1..BINS {
        acc = acc.union(bins.bounds[i - 1]);
        cnt += bins.count[i - 1];
        if cnt == 0 || right_cnt[i] == 0 {
            continue;
        }
        let cost = SAH.inner(1.0)
            + SAH.leaf(acc.geom.area() / parent_area, cnt as usize)
            + SAH.leaf(
                right_acc[i].geom.area() / parent_area,
                right_cnt[i] as usize,
            );
        if cost < best_cost {
            best_cost = cost;
            best = i;
        }
    }
    if best == 0 {
        // All centroids fell into one bin (extremely clustered): split by index.
        return if n <= MAX_LEAF {
            Step::Leaf
        } else {
            median_split(refs, axis)
        };
    }
    if n <= MAX_LEAF && SAH.leaf(1.0, n) <= best_cost {
        return Step::Leaf;
    }
    let left = bins.bounds[..best]
        .iter()
        .fold(SetBounds::EMPTY, |a, &b| a.union(b));
    let mid = partition(refs, |r| map.bin(r) < best);
    debug_assert!(mid > 0 && mid < n);
    Step::Split {
        axis,
        mid,
        left,
        right: right_acc[best],
    }
}

/// Object-median split along `axis` (O(n) selection), used when the SAH cannot separate.
fn median_split(refs: &mut [PrimRef], axis: usize) -> Step<SetBounds> {
    let mid = refs.len() / 2;
    refs.select_nth_unstable_by(mid, |a, b| {
        a.centroid()[axis].total_cmp(&b.centroid()[axis])
    });
    let (l, r) = refs.split_at(mid);
    Step::Split {
        axis,
        mid,
        left: SetBounds::of(l),
        right: SetBounds::of(r),
    }
}

/// The binned SAH splitter; a node's state is the bounds of its primitives and centroids.
struct Binned;

impl Splitter<PrimRef> for Binned {
    type State = SetBounds;

    fn bounds(&self, s: &SetBounds) -> Aabb {
        s.geom
    }

    fn step(&self, refs: &mut [PrimRef], s: SetBounds, depth: usize) -> Step<SetBounds> {
        decide(refs, s, depth)
    }
}
