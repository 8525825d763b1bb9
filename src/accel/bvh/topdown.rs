//! The top-down build driver shared by the binned SAH, spatial-median and Morton builds: a
//! `Splitter` decides, node by node, between a leaf and a partition of the references; the
//! driver recurses, builds large subtrees in parallel (`rayon::join`) and lays the nodes out
//! with the root first, children adjacent and after their parent (what refit relies on).

use super::node::Node;
use crate::error::{try_push, try_vec, Result};
use crate::math::Aabb;

/// Below this size a subtree is built sequentially (task overhead outweighs the gain).
const PAR_SUBTREE: usize = 4096;

/// How a node is made.
pub(crate) enum Step<S> {
    Leaf,
    /// The first `mid` references go left; `axis` orders traversal.
    Split {
        axis: usize,
        mid: usize,
        left: S,
        right: S,
    },
}

pub(crate) trait Splitter<R>: Sync {
    /// What a node knows about its references (bounds, a box, a bit position...).
    type State: Copy + Send + Sync;
    /// Bounds stored in the node; `Aabb::EMPTY` when the splitter does not track them (the
    /// build then fits bounds bottom-up afterwards).
    fn bounds(&self, s: &Self::State) -> Aabb;
    /// Leaf or split; a split has partitioned `refs` with `0 < mid < refs.len()`.
    fn step(&self, refs: &mut [R], s: Self::State, depth: usize) -> Step<Self::State>;
}

/// Builds the tree over `refs` (permuting them into leaf order); fails only with
/// `OutOfMemory`.
pub(crate) fn build_tree<R: Send, P: Splitter<R>>(
    p: &P,
    refs: &mut [R],
    root: P::State,
) -> Result<Vec<Node>> {
    subtree(p, refs, 0, root, 0)
}

fn subtree<R: Send, P: Splitter<R>>(
    p: &P,
    refs: &mut [R],
    offset: usize,
    s: P::State,
    depth: usize,
) -> Result<Vec<Node>> {
    if refs.len() < PAR_SUBTREE {
        // Room for the root at least, so that this push cannot allocate.
        let mut out = try_vec(refs.len().max(1))?;
        out.push(Node::leaf(Aabb::EMPTY, 0, 0));
        sequential(p, &mut out, 0, refs, offset, s, depth)?;
        return Ok(out);
    }
    match p.step(refs, s, depth) {
        Step::Leaf => Ok(vec![Node::leaf(
            p.bounds(&s),
            offset as u32,
            refs.len() as u32,
        )]),
        Step::Split {
            axis,
            mid,
            left,
            right,
        } => {
            let (lrefs, rrefs) = refs.split_at_mut(mid);
            let (l, r) = rayon::join(
                || subtree(p, lrefs, offset, left, depth + 1),
                || subtree(p, rrefs, offset + mid, right, depth + 1),
            );
            let (l, r) = (l?, r?);
            // Stitch: [root, left root, right root, rest of left, rest of right]. Child links
            // inside each subtree shift by where its nodes land.
            let mut out = try_vec(l.len() + r.len() + 1)?;
            out.push(Node::inner(p.bounds(&s), 1, axis));
            let shift = |n: &Node, by: u32| {
                if n.is_leaf() {
                    *n
                } else {
                    Node {
                        offset: n.offset + by,
                        ..*n
                    }
                }
            };
            let (lshift, rshift) = (2, l.len() as u32 + 1);
            out.push(shift(&l[0], lshift));
            out.push(shift(&r[0], rshift));
            out.extend(l[1..].iter().map(|n| shift(n, lshift)));
            out.extend(r[1..].iter().map(|n| shift(n, rshift)));
            Ok(out)
        }
    }
}

fn sequential<R, P: Splitter<R>>(
    p: &P,
    out: &mut Vec<Node>,
    at: usize,
    refs: &mut [R],
    offset: usize,
    s: P::State,
    depth: usize,
) -> Result<()> {
    match p.step(refs, s, depth) {
        Step::Leaf => out[at] = Node::leaf(p.bounds(&s), offset as u32, refs.len() as u32),
        Step::Split {
            axis,
            mid,
            left,
            right,
        } => {
            let child = out.len();
            out[at] = Node::inner(p.bounds(&s), child as u32, axis);
            try_push(out, Node::leaf(Aabb::EMPTY, 0, 0))?;
            try_push(out, Node::leaf(Aabb::EMPTY, 0, 0))?;
            let (lrefs, rrefs) = refs.split_at_mut(mid);
            sequential(p, out, child, lrefs, offset, left, depth + 1)?;
            sequential(p, out, child + 1, rrefs, offset + mid, right, depth + 1)?;
        }
    }
    Ok(())
}

/// In-place two-pointer partition; returns the number of elements satisfying `pred`.
pub(crate) fn partition<R>(refs: &mut [R], pred: impl Fn(&R) -> bool) -> usize {
    let (mut i, mut j) = (0, refs.len());
    while i < j {
        if pred(&refs[i]) {
            i += 1;
        } else {
            j -= 1;
            refs.swap(i, j);
        }
    }
    i
}
