//! Spatial-median build in the style of the Bounding Interval Hierarchy (reference section
//! 6.4.2, after Waechter and Keller 2006): the centroid bounds are computed once, then the
//! current box is split at its middle along its longest axis and primitives go left or right
//! by centroid, without ever recomputing a subtree's bounds. A split that leaves one side empty
//! just shrinks the box and tries again, so the subdivision stays regular. No cost function:
//! the fastest build, with lower tree quality. Node bounds are fitted bottom-up at the end.

use rayon::prelude::*;

use super::built::{Built, MAX_SPLIT_DEPTH};
use super::topdown::{build_tree, partition, Splitter, Step};
use crate::error::{try_vec, Result};
use crate::math::{Aabb, Vec3};

/// Leaves of up to one triangle block (`SAH.block`): without a cost function to weigh
/// them, leaves that fill the eight-lane blocks are the better default.
const LEAF_SIZE: usize = crate::accel::SAH.block;
/// After this many empty halvings (or past `MAX_SPLIT_DEPTH`) split by index.
const MAX_HALVINGS: usize = 32;

#[derive(Clone, Copy)]
pub(crate) struct CentRef {
    c: Vec3,
    prim: u32,
}

struct SpatialMedian;

impl Splitter<CentRef> for SpatialMedian {
    /// The node's box in centroid space (a piece of the root's centroid box).
    type State = Aabb;

    fn bounds(&self, _: &Aabb) -> Aabb {
        Aabb::EMPTY
    }

    fn step(&self, refs: &mut [CentRef], mut b: Aabb, depth: usize) -> Step<Aabb> {
        let n = refs.len();
        if n <= LEAF_SIZE {
            return Step::Leaf;
        }
        if depth < MAX_SPLIT_DEPTH {
            for _ in 0..MAX_HALVINGS {
                let axis = b.largest_axis();
                let mid = 0.5 * (b.min[axis] + b.max[axis]);
                let k = partition(refs, |r| r.c[axis] < mid);
                let (mut left, mut right) = (b, b);
                left.max[axis] = mid;
                right.min[axis] = mid;
                match k {
                    0 => b = right,
                    k if k == n => b = left,
                    k => {
                        return Step::Split {
                            axis,
                            mid: k,
                            left,
                            right,
                        }
                    }
                }
            }
        }
        // Coincident centroids or the depth limit: split by index along the box's long axis.
        let axis = b.largest_axis();
        let mid = n / 2;
        refs.select_nth_unstable_by(mid, |x, y| x.c[axis].total_cmp(&y.c[axis]));
        Step::Split {
            axis,
            mid,
            left: b,
            right: b,
        }
    }
}

pub fn build(prim_bounds: &[Aabb]) -> Result<Built> {
    if prim_bounds.is_empty() {
        return Ok(Built::empty());
    }
    let mut refs: Vec<CentRef> = try_vec(prim_bounds.len())?;
    prim_bounds
        .par_iter()
        .enumerate()
        .map(|(i, b)| CentRef {
            c: b.center(),
            prim: i as u32,
        })
        .collect_into_vec(&mut refs);
    let root = refs.iter().fold(Aabb::EMPTY, |a, r| a.grow(r.c));
    let mut nodes = build_tree(&SpatialMedian, &mut refs, root)?;
    let mut prims: Vec<u32> = try_vec(refs.len())?;
    prims.extend(refs.iter().map(|r| r.prim));
    super::refit::fit(&mut nodes, &prims, &|p| prim_bounds[p as usize]);
    Ok(Built { nodes, prims })
}
