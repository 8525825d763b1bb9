//! Morton-code build (LBVH, Lauvaux et al. 2009): primitives are sorted along a Z-order curve
//! of their centroids (30-bit codes, 10 bits per axis, parallel radix sort), and the hierarchy
//! follows the sorted codes: a node's range splits where its highest differing code bit flips,
//! found by binary search. The fastest rebuild, for objects that change completely every
//! frame; node bounds are fitted bottom-up at the end.

use rayon::prelude::*;

use super::built::Built;
use super::radix;
use super::topdown::{build_tree, Splitter, Step};
use crate::error::{try_vec, Result};
use crate::math::Aabb;

/// Leaves of up to one triangle block (`SAH.block`): without a cost function to weigh
/// them, leaves that fill the eight-lane blocks are the better default.
const LEAF_SIZE: usize = crate::accel::SAH.block;

/// Spreads the low 10 bits of `x` to every third bit.
fn spread(mut x: u32) -> u32 {
    x &= 0x3FF;
    x = (x | (x << 16)) & 0x0300_00FF;
    x = (x | (x << 8)) & 0x0300_F00F;
    x = (x | (x << 4)) & 0x030C_30C3;
    x = (x | (x << 2)) & 0x0924_9249;
    x
}

/// Code of a point normalised to `[0, 1]^3`: bit 3i+2 from x, 3i+1 from y, 3i from z.
fn morton(p: [f32; 3]) -> u32 {
    let q = |v: f32| (v * 1024.0).clamp(0.0, 1023.0) as u32;
    (spread(q(p[0])) << 2) | (spread(q(p[1])) << 1) | spread(q(p[2]))
}

struct Morton;

impl Splitter<(u32, u32)> for Morton {
    /// Unused: the split bit is recomputed from the range's first and last codes.
    type State = ();

    fn bounds(&self, _: &()) -> Aabb {
        Aabb::EMPTY
    }

    fn step(&self, refs: &mut [(u32, u32)], _: (), _depth: usize) -> Step<()> {
        let n = refs.len();
        if n <= LEAF_SIZE {
            return Step::Leaf;
        }
        let (first, last) = (refs[0].0, refs[n - 1].0);
        if first == last {
            // Identical codes: halve by index (a balanced subtree, depth log2 n).
            return Step::Split {
                axis: 0,
                mid: n / 2,
                left: (),
                right: (),
            };
        }
        let bit = 31 - (first ^ last).leading_zeros();
        // First index whose code has `bit` set (the range is sorted and shares higher bits).
        let mid = refs.partition_point(|r| r.0 & (1 << bit) == 0);
        let axis = [2, 1, 0][(bit % 3) as usize];
        Step::Split {
            axis,
            mid,
            left: (),
            right: (),
        }
    }
}

pub fn build(prim_bounds: &[Aabb]) -> Result<Built> {
    if prim_bounds.is_empty() {
        return Ok(Built::empty());
    }
    let cb = prim_bounds
        .par_iter()
        .fold(|| Aabb::EMPTY, |a, b| a.grow(b.center()))
        .reduce(|| Aabb::EMPTY, Aabb::union);
    let ext = cb.extent();
    let inv = |e: f32| if e > 0.0 { 1.0 / e } else { 0.0 };
    let scale = [inv(ext.x), inv(ext.y), inv(ext.z)];
    let mut refs: Vec<(u32, u32)> = try_vec(prim_bounds.len())?;
    prim_bounds
        .par_iter()
        .enumerate()
        .map(|(i, b)| {
            let c = b.center() - cb.min;
            (
                morton([c.x * scale[0], c.y * scale[1], c.z * scale[2]]),
                i as u32,
            )
        })
        .collect_into_vec(&mut refs);
    radix::sort_by_key(&mut refs)?;
    let mut nodes = build_tree(&Morton, &mut refs, ())?;
    let mut prims: Vec<u32> = try_vec(refs.len())?;
    prims.extend(refs.iter().map(|r| r.1));
    super::refit::fit(&mut nodes, &prims, &|p| prim_bounds[p as usize]);
    Ok(Built { nodes, prims })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_interleave_axes() {
        assert_eq!(morton([0.0, 0.0, 0.0]), 0);
        assert_eq!(morton([1.0, 1.0, 1.0]), (1 << 30) - 1);
        // The top bit of x is code bit 29, of y bit 28, of z bit 27.
        assert_eq!(morton([0.5, 0.0, 0.0]), 1 << 29);
        assert_eq!(morton([0.0, 0.5, 0.0]), 1 << 28);
        assert_eq!(morton([0.0, 0.0, 0.5]), 1 << 27);
    }
}
