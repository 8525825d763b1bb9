//! Full sweep SAH build (reference section 6.1, Algorithm 1): for every node and every axis,
//! sweep the primitives in centroid order, evaluating the SAH at every possible split with the
//! real bounds of both sides. The quality baseline. The three axis orders are sorted once and
//! partitioned stably at each split, so the build is O(N log N) with no per-node sorting.

use rayon::prelude::*;

use super::built::{Built, MAX_LEAF, MAX_SPLIT_DEPTH};
use super::node::Node;
use crate::accel::SahCosts;
use crate::error::{try_push, try_vec, Result};
use crate::math::Aabb;

struct Sweep<'a> {
    bounds: &'a [Aabb],
    costs: SahCosts,
    /// Primitive indices sorted by centroid along each axis; a node owns the same range
    /// `lo..hi` of all three.
    order: [Vec<u32>; 3],
    /// Scratch: does a primitive go left in the split being applied?
    left: Vec<bool>,
    /// Scratch: area of the right side for each split position.
    right_area: Vec<f32>,
    tmp: Vec<u32>,
    nodes: Vec<Node>,
}

pub fn build(prim_bounds: &[Aabb], costs: &SahCosts) -> Result<Built> {
    let n = prim_bounds.len();
    if n == 0 {
        return Ok(Built::empty());
    }
    let sorted = |axis: usize| -> Result<Vec<u32>> {
        let mut v = try_vec(n)?;
        v.extend(0..n as u32);
        // The unstable parallel sort works in place (the stable one would allocate).
        v.par_sort_unstable_by(|&a, &b| {
            let (ca, cb) = (
                prim_bounds[a as usize].center()[axis],
                prim_bounds[b as usize].center()[axis],
            );
            ca.total_cmp(&cb).then(a.cmp(&b))
        });
        Ok(v)
    };
    fn filled<T: Clone>(len: usize, x: T) -> Result<Vec<T>> {
        let mut v = try_vec(len)?;
        v.resize(len, x);
        Ok(v)
    }
    let mut nodes = try_vec(1)?;
    nodes.push(Node::leaf(Aabb::EMPTY, 0, 0));
    let mut s = Sweep {
        bounds: prim_bounds,
        costs: *costs,
        order: [sorted(0)?, sorted(1)?, sorted(2)?],
        left: filled(n, false)?,
        right_area: filled(n + 1, 0.0)?,
        tmp: filled(n, 0)?,
        nodes,
    };
    s.split(0, 0, n, 0)?;
    let [prims, _, _] = s.order;
    Ok(Built {
        nodes: s.nodes,
        prims,
    })
}

impl Sweep<'_> {
    fn split(&mut self, at: usize, lo: usize, hi: usize, depth: usize) -> Result<()> {
        let n = hi - lo;
        let node_bounds = self.order[0][lo..hi]
            .iter()
            .fold(Aabb::EMPTY, |b, &p| b.union(self.bounds[p as usize]));
        if n == 1 {
            self.nodes[at] = Node::leaf(node_bounds, lo as u32, 1);
            return Ok(());
        }
        let parent_area = node_bounds.area().max(f32::MIN_POSITIVE);
        // Best split over all axes: (cost, axis, number of primitives on the left).
        let mut best = (f32::INFINITY, 0usize, n / 2);
        if depth < MAX_SPLIT_DEPTH {
            for axis in 0..3 {
                let ord = &self.order[axis][lo..hi];
                let mut acc = Aabb::EMPTY;
                for i in (1..n).rev() {
                    acc = acc.union(self.bounds[ord[i] as usize]);
                    self.right_area[i] = acc.area();
                }
                let mut acc = Aabb::EMPTY;
                for i in 1..n {
                    acc = acc.union(self.bounds[ord[i - 1] as usize]);
                    let c = &self.costs;
                    let cost = c.inner(1.0)
                        + c.leaf(acc.area() / parent_area, i)
                        + c.leaf(self.right_area[i] / parent_area, n - i);
                    if cost < best.0 {
                        best = (cost, axis, i);
                    }
                }
            }
        } else {
            best.1 = node_bounds.largest_axis();
        }
        if n <= MAX_LEAF && self.costs.leaf(1.0, n) <= best.0 {
            self.nodes[at] = Node::leaf(node_bounds, lo as u32, n as u32);
            return Ok(());
        }
        let (_, axis, k) = best;
        for &p in &self.order[axis][lo..lo + k] {
            self.left[p as usize] = true;
        }
        for &p in &self.order[axis][lo + k..hi] {
            self.left[p as usize] = false;
        }
        // Stable partition of the other two orders, so they stay sorted within each side.
        for a in (0..3).filter(|&a| a != axis) {
            let (mut l, mut r) = (lo, lo + k);
            for i in lo..hi {
                let p = self.order[a][i];
                if self.left[p as usize] {
                    self.tmp[l] = p;
                    l += 1;
                } else {
                    self.tmp[r] = p;
                    r += 1;
                }
            }
            self.order[a][lo..hi].copy_from_slice(&self.tmp[lo..hi]);
        }
        let child = self.nodes.len();
        self.nodes[at] = Node::inner(node_bounds, child as u32, axis);
        try_push(&mut self.nodes, Node::leaf(Aabb::EMPTY, 0, 0))?;
        try_push(&mut self.nodes, Node::leaf(Aabb::EMPTY, 0, 0))?;
        self.split(child, lo, lo + k, depth + 1)?;
        self.split(child + 1, lo + k, hi, depth + 1)
    }
}
