//! Binned SAH build (reference section 6.4.2, after Wald 2007 and Shevtsov et al. 2007):
//! primitives are represented by their centroids, the centroid bounds are split into equal
//! bins along each of the three axes, each bin records its primitive count and the real
//! bounds of its primitives, and the SAH is evaluated at every bin boundary of every axis. The
//! chosen split partitions the primitive references in place, quicksort-style, so a build is
//! O(N log N). Large nodes use more bins (32) where a split matters most; nodes of a few
//! primitives are split by a full sweep over the sorted centroids (section 6.1), as cheap as
//! binning at that size and exact. Large nodes bin in parallel and the two subtrees of a split
//! are built in parallel (rayon, on the context's pool).
//!
//! Boxes are kept as pairs of `Vec4` (one SSE register each on x86-64, baseline there): a
//! union is two instructions, where `Vec3`'s NaN-aware scalar min/max cost several per lane.

use glam::Vec4;
use rayon::prelude::*;

use super::built::{Built, MAX_LEAF, MAX_SPLIT_DEPTH};
use super::topdown::{build_tree, Splitter, Step};
use crate::accel::SahCosts;
use crate::error::{try_vec, Result};
use crate::math::{Aabb, Vec3};

/// Bins of nodes below `WIDE_BINNING` primitives; the reference reports 8-16 bins give near
/// full-SAH quality.
const BINS: usize = 16;
/// Bins of larger nodes: the per-node cost of more bins is nothing there, and the top splits
/// weigh most in the SAH.
const MAX_BINS: usize = 32;
const WIDE_BINNING: usize = 1024;
/// Nodes of at most this many primitives are split by a full sweep instead of binning.
const SWEEP_MAX: usize = 16;
/// Above this size a node bins its primitives in parallel.
const PAR_BINNING: usize = 32 * 1024;
const PAR_CHUNK: usize = 8192;

/// A box as two `Vec4`; the `w` lanes are not part of the box.
#[derive(Clone, Copy, Debug)]
struct Box4 {
    lo: Vec4,
    hi: Vec4,
}

impl Box4 {
    const EMPTY: Box4 = Box4 {
        lo: Vec4::splat(f32::INFINITY),
        hi: Vec4::splat(f32::NEG_INFINITY),
    };

    /// Grows to contain `[lo, hi]`. The new values come first: SSE's min/max return their
    /// second operand when either is NaN, so a NaN coordinate is ignored, as `Vec3::min`
    /// would.
    #[inline(always)]
    fn extend(&mut self, lo: Vec4, hi: Vec4) {
        self.lo = lo.min(self.lo);
        self.hi = hi.max(self.hi);
    }

    #[inline(always)]
    fn grow(&mut self, p: Vec4) {
        self.extend(p, p);
    }

    #[inline(always)]
    fn union(mut self, o: Box4) -> Box4 {
        self.extend(o.lo, o.hi);
        self
    }

    /// Surface area (as `Aabb::area`, but only ever asked of non-empty boxes).
    #[inline(always)]
    fn area(&self) -> f32 {
        let e = self.hi - self.lo;
        2.0 * (e.x * e.y + e.y * e.z + e.z * e.x)
    }

    fn aabb(&self) -> Aabb {
        Aabb::new(self.lo.truncate(), self.hi.truncate())
    }
}

/// A primitive reference: its bounds, with the primitive index in the bits of `lo.w`.
#[derive(Clone, Copy, Debug)]
pub struct PrimRef {
    lo: Vec4,
    /// `w` is 0.
    hi: Vec4,
}

impl PrimRef {
    fn new(b: &Aabb, prim: u32) -> Self {
        PrimRef {
            lo: b.min.extend(f32::from_bits(prim)),
            hi: b.max.extend(0.0),
        }
    }

    #[inline(always)]
    fn prim(&self) -> u32 {
        self.lo.w.to_bits()
    }

    /// The lower corner with `w` = 0: the index bits are often a denormal, which would slow
    /// down arithmetic on that lane.
    #[inline(always)]
    fn lo(&self) -> Vec4 {
        Vec4::select(
            glam::BVec4A::new(true, true, true, false),
            self.lo,
            Vec4::ZERO,
        )
    }

    /// Twice the centroid (`w` = 0): binning only compares centroids, so the halving is left
    /// out.
    #[inline(always)]
    fn c2(&self) -> Vec4 {
        self.lo() + self.hi
    }
}

/// Bounds of a set of primitives and of their (doubled) centroids.
#[derive(Clone, Copy, Debug)]
struct SetBounds {
    geom: Box4,
    cent: Box4,
}

impl SetBounds {
    const EMPTY: SetBounds = SetBounds {
        geom: Box4::EMPTY,
        cent: Box4::EMPTY,
    };

    #[inline(always)]
    fn add(&mut self, r: &PrimRef) {
        let lo = r.lo();
        self.geom.extend(lo, r.hi);
        self.cent.grow(lo + r.hi);
    }

    fn of(refs: &[PrimRef]) -> Self {
        let fold = |c: &[PrimRef]| {
            let mut s = Self::EMPTY;
            c.iter().for_each(|r| s.add(r));
            s
        };
        if refs.len() >= PAR_BINNING {
            refs.par_chunks(PAR_CHUNK)
                .map(fold)
                .reduce(|| Self::EMPTY, Self::union)
        } else {
            fold(refs)
        }
    }

    fn union(self, o: Self) -> Self {
        Self {
            geom: self.geom.union(o.geom),
            cent: self.cent.union(o.cent),
        }
    }
}

/// Maps doubled centroids to bins, on all three axes at once.
#[derive(Clone, Copy)]
struct BinMap {
    lo: Vec4,
    /// 0 on axes that cannot be split (no extent), putting everything in bin 0.
    scale: Vec4,
    last: Vec4,
}

impl BinMap {
    fn new(cent: &Box4, bins: usize) -> Self {
        let (ext, clo) = ((cent.hi - cent.lo).to_array(), cent.lo.to_array());
        let (mut lo, mut scale) = ([0.0; 4], [0.0; 4]);
        for k in 0..3 {
            if ext[k] > 0.0 && ext[k].is_finite() {
                lo[k] = clo[k];
                scale[k] = bins as f32 * (1.0 - 1e-6) / ext[k];
            }
        }
        BinMap {
            lo: Vec4::from_array(lo),
            scale: Vec4::from_array(scale),
            last: Vec4::splat((bins - 1) as f32),
        }
    }

    /// Bin of `c2` on each axis; binning and partitioning both use this, so they agree.
    #[inline(always)]
    fn bins(&self, c2: Vec4) -> [usize; 3] {
        // `max` first: a NaN (0 times infinity for huge scales) lands in bin 0.
        let f = ((c2 - self.lo) * self.scale).max(Vec4::ZERO).min(self.last);
        to_indices(f)
    }
}

/// Truncates the first three lanes (in `0..MAX_BINS`) to indices.
#[inline(always)]
fn to_indices(f: Vec4) -> [usize; 3] {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_cvtsi128_si32, _mm_cvttps_epi32, _mm_shuffle_epi32};
        // One conversion for the three lanes.
        // SAFETY: SSE2 is part of the x86-64 baseline, always available.
        unsafe {
            let i = _mm_cvttps_epi32(f.into());
            [
                _mm_cvtsi128_si32(i) as usize,
                _mm_cvtsi128_si32(_mm_shuffle_epi32::<0x55>(i)) as usize,
                _mm_cvtsi128_si32(_mm_shuffle_epi32::<0xAA>(i)) as usize,
            ]
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        [f.x as usize, f.y as usize, f.z as usize]
    }
}

/// Per axis, per bin: primitive count and bounds. The bin count is a parameter so that
/// smaller nodes do not clear and sweep bins they do not use.
#[derive(Clone, Copy)]
struct Bins<const N: usize> {
    count: [[u32; N]; 3],
    bounds: [[Box4; N]; 3],
}

impl<const N: usize> Bins<N> {
    const POWER_OF_TWO: () = assert!(N.is_power_of_two());
    const EMPTY: Self = Bins {
        count: [[0; N]; 3],
        bounds: [[Box4::EMPTY; N]; 3],
    };

    /// Bins `refs` into `self`, in place (a fold passing `Bins` by value copies it for every
    /// primitive).
    #[inline]
    fn add_all(&mut self, refs: &[PrimRef], map: &BinMap) {
        let () = Self::POWER_OF_TWO;
        for r in refs {
            let (lo, hi) = (r.lo(), r.hi);
            let b = map.bins(lo + hi);
            for (k, &i) in b.iter().enumerate() {
                // `i < N` already; the mask (N is a power of two) spares the bounds checks.
                let i = i & (N - 1);
                self.count[k][i] += 1;
                self.bounds[k][i].extend(lo, hi);
            }
        }
    }

    fn merge(mut self, o: &Self) -> Self {
        for k in 0..3 {
            for i in 0..N {
                self.count[k][i] += o.count[k][i];
                self.bounds[k][i] = self.bounds[k][i].union(o.bounds[k][i]);
            }
        }
        self
    }
}

/// Builds a BVH over primitives with the given bounds under the cost model `costs`; fails only
/// with `OutOfMemory`. Runs on the current rayon pool (the caller installs the context's pool).
pub fn build(prim_bounds: &[Aabb], costs: &SahCosts) -> Result<Built> {
    // Checked before any parallel iterator: outside a pool, rayon would start its global one.
    if prim_bounds.is_empty() {
        return Ok(Built::empty());
    }
    // `collect_into_vec` fills the reserved room without allocating again.
    let mut refs: Vec<PrimRef> = try_vec(prim_bounds.len())?;
    prim_bounds
        .par_iter()
        .enumerate()
        .map(|(i, b)| PrimRef::new(b, i as u32))
        .collect_into_vec(&mut refs);
    let set = SetBounds::of(&refs);
    let nodes = build_tree(&Binned { costs: *costs }, &mut refs, set.into())?;
    let mut prims = try_vec(refs.len())?;
    prims.extend(refs.iter().map(PrimRef::prim));
    Ok(Built { nodes, prims })
}

/// Leaf or split for a node that has a best split of cost `cost`.
fn leaf_or(
    c: &SahCosts,
    n: usize,
    cost: f32,
    split: impl FnOnce() -> Step<NodeState>,
) -> Step<NodeState> {
    if n <= MAX_LEAF && c.leaf(1.0, n) <= cost {
        Step::Leaf
    } else {
        split()
    }
}

/// SAH cost of a split; `inv_area` is the inverse of the parent's area (a multiplication is
/// much cheaper than a division in these loops).
#[inline(always)]
fn split_cost(c: &SahCosts, inv_area: f32, la: f32, ln: usize, ra: f32, rn: usize) -> f32 {
    c.inner(1.0) + c.leaf(la * inv_area, ln) + c.leaf(ra * inv_area, rn)
}

/// Inverse of a node's area, finite for flat and point-like nodes.
fn inv_area(b: &Box4) -> f32 {
    1.0 / b.area().max(f32::MIN_POSITIVE)
}

/// Chooses how to treat a node: leaf, SAH split (swept for small nodes, binned otherwise), or
/// median split by index when the centroids cannot be separated (or the depth limit is
/// reached). Partitions `refs` for splits.
fn decide(c: &SahCosts, refs: &mut [PrimRef], s: NodeState, depth: usize) -> Step<NodeState> {
    let n = refs.len();
    let set = s.set;
    if n <= 1 {
        return Step::Leaf;
    }
    let fallback = |refs: &mut [PrimRef]| {
        if n <= MAX_LEAF {
            Step::Leaf
        } else {
            median_split(refs, set.cent.aabb().largest_axis())
        }
    };
    if depth >= MAX_SPLIT_DEPTH {
        return fallback(refs);
    }
    if n <= SWEEP_MAX {
        return sweep_small(c, refs, &s);
    }
    if n >= WIDE_BINNING {
        binned::<MAX_BINS>(c, refs, set, fallback)
    } else {
        binned::<BINS>(c, refs, set, fallback)
    }
}

/// The binned SAH split of a node with `N` bins per axis (or `fallback` when no bin boundary
/// separates the primitives).
fn binned<const N: usize>(
    c: &SahCosts,
    refs: &mut [PrimRef],
    set: SetBounds,
    fallback: impl FnOnce(&mut [PrimRef]) -> Step<NodeState>,
) -> Step<NodeState> {
    let n = refs.len();
    let map = BinMap::new(&set.cent, N);
    if map.scale.truncate() == Vec3::ZERO {
        // Coincident centroids.
        return fallback(refs);
    }
    let bin = |c: &[PrimRef]| {
        let mut b = Bins::<N>::EMPTY;
        b.add_all(c, &map);
        b
    };
    let bins = if n >= PAR_BINNING {
        refs.par_chunks(PAR_CHUNK)
            .map(bin)
            .reduce(|| Bins::EMPTY, |a, b| a.merge(&b))
    } else {
        bin(refs)
    };

    let inv = inv_area(&set.geom);
    let (mut best_cost, mut best_axis, mut best) = (f32::INFINITY, 0, 0);
    for (k, &scale) in map.scale.to_array()[..3].iter().enumerate() {
        if scale == 0.0 {
            continue;
        }
        let (count, bounds) = (&bins.count[k], &bins.bounds[k]);
        // Sweep from the right for the right-hand side of every boundary, then from the left.
        let mut right_area = [0f32; N];
        let mut right_cnt = [0u32; N];
        let (mut acc, mut cnt) = (Box4::EMPTY, 0u32);
        for i in (1..N).rev() {
            acc = acc.union(bounds[i]);
            cnt += count[i];
            right_area[i] = acc.area();
            right_cnt[i] = cnt;
        }
        let (mut acc, mut cnt) = (Box4::EMPTY, 0u32);
        for i in 1..N {
            acc = acc.union(bounds[i - 1]);
            cnt += count[i - 1];
            if cnt == 0 || right_cnt[i] == 0 {
                continue;
            }
            let cost = split_cost(
                c,
                inv,
                acc.area(),
                cnt as usize,
                right_area[i],
                right_cnt[i] as usize,
            );
            if cost < best_cost {
                (best_cost, best_axis, best) = (cost, k, i);
            }
        }
    }
    if best == 0 {
        // All centroids fell into one bin on every axis (extremely clustered).
        return fallback(refs);
    }
    leaf_or(c, n, best_cost, || {
        let side = |r: std::ops::Range<usize>| {
            r.fold(Box4::EMPTY, |a, i| a.union(bins.bounds[best_axis][i]))
        };
        let (lgeom, rgeom) = (side(0..best), side(best..N));
        let (mid, lcent, rcent) = partition(refs, |c2| map.bins(c2)[best_axis] < best);
        debug_assert!(mid > 0 && mid < n);
        Step::Split {
            axis: best_axis,
            mid,
            left: SetBounds {
                geom: lgeom,
                cent: lcent,
            }
            .into(),
            right: SetBounds {
                geom: rgeom,
                cent: rcent,
            }
            .into(),
        }
    })
}

/// In-place partition by doubled centroid; returns the number of references satisfying
/// `left` and the centroid bounds of both sides, gathered on the way. Branch-free (Lomuto's
/// scheme with an unconditional swap): which side a reference goes to is as good as random,
/// so a branch on it mispredicts about every other reference, which cost more than the swap.
fn partition(refs: &mut [PrimRef], left: impl Fn(Vec4) -> bool) -> (usize, Box4, Box4) {
    let (mut lc, mut rc) = (Box4::EMPTY, Box4::EMPTY);
    let mut l = 0;
    for i in 0..refs.len() {
        let r = refs[i];
        let c = r.c2();
        let go_left = left(c);
        // Invariant: refs[..l] go left, refs[l..i] go right.
        refs[i] = refs[l];
        refs[l] = r;
        l += go_left as usize;
        // The side's bounds grow by `c`, the other's by themselves (a no-op).
        let m = glam::BVec4A::splat(go_left);
        lc.lo = Vec4::select(m, c, lc.lo).min(lc.lo);
        lc.hi = Vec4::select(m, c, lc.hi).max(lc.hi);
        rc.lo = Vec4::select(m, rc.lo, c).min(rc.lo);
        rc.hi = Vec4::select(m, rc.hi, c).max(rc.hi);
    }
    (l, lc, rc)
}

/// A small node's references in centroid order on each axis (positions in its slice).
type Orders = [[u8; SWEEP_MAX]; 3];

/// What a node knows: its bounds and, below a swept node, its orders, derived from the
/// parent's so that only the first node of a small subtree sorts.
#[derive(Clone, Copy)]
struct NodeState {
    set: SetBounds,
    orders: Option<Orders>,
}

impl From<SetBounds> for NodeState {
    fn from(set: SetBounds) -> Self {
        NodeState { set, orders: None }
    }
}

/// Each axis's centroid order of `c2[..n]` (ties by position, so the order is unique).
fn sort_orders(refs: &[PrimRef]) -> Orders {
    let n = refs.len();
    let mut orders = [[0u8; SWEEP_MAX]; 3];
    for (k, order) in orders.iter_mut().enumerate() {
        // Key: the coordinate's total-order bits above the position: a sort of plain integers.
        let mut keys = [u64::MAX; SWEEP_MAX];
        for i in 0..n {
            // (`to_array`: indexing a `Vec4` by a variable is a jump table.)
            let bits = refs[i].c2().to_array()[k].to_bits();
            let ordered = bits ^ (((bits as i32 >> 31) as u32) >> 1) ^ (1 << 31);
            keys[i] = (ordered as u64) << 8 | i as u64;
        }
        keys[..n].sort_unstable();
        for i in 0..n {
            order[i] = keys[i] as u8;
        }
    }
    orders
}

/// Full sweep SAH over all three axes for a node of at most `SWEEP_MAX` primitives (reference
/// section 6.1, Algorithm 1): takes the references in centroid order on each axis and
/// evaluates every split position with the real bounds of both sides. The references are
/// permuted once for the chosen split, and the children's orders filtered from the node's (as
/// the sweep builder's stable partition does).
fn sweep_small(c: &SahCosts, refs: &mut [PrimRef], s: &NodeState) -> Step<NodeState> {
    let n = refs.len();
    debug_assert!((2..=SWEEP_MAX).contains(&n));
    let inv = inv_area(&s.set.geom);
    let orders = s.orders.unwrap_or_else(|| sort_orders(refs));
    let (mut best_cost, mut best_axis, mut best) = (f32::INFINITY, 0, 0);
    let mut right_area = [0f32; SWEEP_MAX];
    for (k, order) in orders.iter().enumerate() {
        let mut acc = Box4::EMPTY;
        for i in (1..n).rev() {
            let r = &refs[order[i] as usize];
            acc.extend(r.lo(), r.hi);
            right_area[i] = acc.area();
        }
        let mut acc = Box4::EMPTY;
        for i in 1..n {
            let r = &refs[order[i - 1] as usize];
            acc.extend(r.lo(), r.hi);
            let cost = split_cost(c, inv, acc.area(), i, right_area[i], n - i);
            if cost < best_cost {
                (best_cost, best_axis, best) = (cost, k, i);
            }
        }
    }
    if best == 0 {
        // No finite cost (unbounded boxes): halve along the first axis' order.
        best = n / 2;
    }
    leaf_or(c, n, best_cost, || {
        let mut tmp = [refs[0]; SWEEP_MAX];
        tmp[..n].copy_from_slice(refs);
        let (mut left, mut right) = (SetBounds::EMPTY, SetBounds::EMPTY);
        // New position of each reference.
        let mut pos = [0u8; SWEEP_MAX];
        for (i, &j) in orders[best_axis][..n].iter().enumerate() {
            refs[i] = tmp[j as usize];
            pos[j as usize] = i as u8;
            if i < best { &mut left } else { &mut right }.add(&refs[i]);
        }
        let (mut lord, mut rord) = ([[0u8; SWEEP_MAX]; 3], [[0u8; SWEEP_MAX]; 3]);
        for k in 0..3 {
            let (mut l, mut r) = (0, 0);
            // Branch-free: written to both sides, kept by one.
            for &j in &orders[k][..n] {
                let p = pos[j as usize];
                let go_left = (p as usize) < best;
                lord[k][l] = p;
                rord[k][r] = p.wrapping_sub(best as u8);
                l += go_left as usize;
                r += !go_left as usize;
            }
        }
        Step::Split {
            axis: best_axis,
            mid: best,
            left: NodeState {
                set: left,
                orders: Some(lord),
            },
            right: NodeState {
                set: right,
                orders: Some(rord),
            },
        }
    })
}

/// Object-median split along `axis` (O(n) selection), used when the SAH cannot separate.
fn median_split(refs: &mut [PrimRef], axis: usize) -> Step<NodeState> {
    let mid = refs.len() / 2;
    let key = |r: &PrimRef| r.c2().to_array()[axis];
    refs.select_nth_unstable_by(mid, |a, b| key(a).total_cmp(&key(b)));
    let (l, r) = refs.split_at(mid);
    Step::Split {
        axis,
        mid,
        left: SetBounds::of(l).into(),
        right: SetBounds::of(r).into(),
    }
}

/// The binned SAH splitter; a node's state is the bounds of its primitives and centroids.
struct Binned {
    costs: SahCosts,
}

impl Splitter<PrimRef> for Binned {
    type State = NodeState;

    fn bounds(&self, s: &NodeState) -> Aabb {
        s.set.geom.aabb()
    }

    fn step(&self, refs: &mut [PrimRef], s: NodeState, depth: usize) -> Step<NodeState> {
        decide(&self.costs, refs, s, depth)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::bvh::tests::Rng;
    use crate::accel::SAH;

    fn random_boxes(n: usize, seed: u64) -> Vec<Aabb> {
        let mut rng = Rng(seed);
        (0..n)
            .map(|_| {
                let c = rng.vec() * 10.0;
                Aabb::new(c - rng.vec(), c + rng.vec())
            })
            .collect()
    }

    fn sah(b: &Built) -> f32 {
        let root = b.nodes[0].bounds().area();
        b.nodes
            .iter()
            .map(|n| {
                let a = n.bounds().area() / root;
                if n.is_leaf() {
                    SAH.leaf(a, n.count() as usize)
                } else {
                    SAH.inner(a)
                }
            })
            .sum()
    }

    #[test]
    fn small_nodes_are_swept_exactly() {
        // Up to SWEEP_MAX primitives every decision is the full sweep's: same cost.
        for n in 2..=SWEEP_MAX {
            let b = random_boxes(n, n as u64);
            let (binned, sweep) = (
                sah(&build(&b, &SAH).unwrap()),
                sah(&super::super::build_sweep::build(&b, &SAH).unwrap()),
            );
            assert!(
                (binned - sweep).abs() <= 1e-5 * sweep,
                "{n}: {binned} vs {sweep}"
            );
        }
    }

    #[test]
    fn partition_gathers_centroid_bounds() {
        let b = random_boxes(1000, 3);
        let mut refs: Vec<PrimRef> = b
            .iter()
            .enumerate()
            .map(|(i, b)| PrimRef::new(b, i as u32))
            .collect();
        let (mid, lc, rc) = partition(&mut refs, |c| c.x < 10.0);
        let (l, r) = refs.split_at(mid);
        assert!(l.iter().all(|p| p.c2().x < 10.0) && r.iter().all(|p| p.c2().x >= 10.0));
        for (side, c) in [(l, lc), (r, rc)] {
            assert_eq!(c.aabb(), SetBounds::of(side).cent.aabb());
        }
        let mut seen: Vec<u32> = refs.iter().map(PrimRef::prim).collect();
        seen.sort_unstable();
        assert!(seen.iter().copied().eq(0..1000));
    }

    #[test]
    fn unbounded_boxes_still_build() {
        // Infinite boxes have infinite or NaN centroids: binning must put them somewhere and
        // still split every node, and the bounds must stay free of NaN.
        let mut b = random_boxes(300, 5);
        for i in (0..300).step_by(7) {
            b[i] = Aabb::new(Vec3::splat(f32::NEG_INFINITY), Vec3::splat(f32::INFINITY));
        }
        b[1].max.x = f32::INFINITY;
        let built = build(&b, &SAH).unwrap();
        let mut seen = built.prims.clone();
        seen.sort_unstable();
        assert!(seen.iter().copied().eq(0..300));
        for n in &built.nodes {
            assert!(!n.min.is_nan() && !n.max.is_nan());
            assert!(!n.is_leaf() || (1..=MAX_LEAF as u32).contains(&n.count()));
        }
        assert!(built.nodes[0]
            .bounds()
            .contains(&Aabb::new(Vec3::splat(-1e30), Vec3::splat(1e30))));
    }
}
