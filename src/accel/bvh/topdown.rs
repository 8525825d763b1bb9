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
    let tree = subtree(p, refs, 0, root, 0)?;
    if let Part::Seq(nodes) = tree {
        return Ok(nodes);
    }
    // The subtrees were built into their own arrays; each node is copied once, in parallel,
    // into the final layout (stitching at every parallel level copied the lower nodes once per
    // level).
    let mut out = try_vec(tree.len())?;
    out.resize(tree.len(), Node::leaf(Aabb::EMPTY, 0, 0));
    let (root, rest) = out.split_at_mut(1);
    place(tree, &mut root[0], rest, 1);
    Ok(out)
}

/// A subtree as built: the top levels (built in parallel) as split nodes, below them arrays
/// of nodes built sequentially, each with its root first.
enum Part {
    Seq(Vec<Node>),
    Split {
        node: Node,
        len: usize,
        /// Left and right.
        kids: Vec<Part>,
    },
}

impl Part {
    /// Number of nodes.
    fn len(&self) -> usize {
        match self {
            Part::Seq(v) => v.len(),
            Part::Split { len, .. } => *len,
        }
    }
}

/// Writes `part` with its root at `root` and its other nodes in `rest`, which starts at index
/// `base` of the final array. The layout is [root, left root, right root, rest of left, rest of
/// right], recursively: children adjacent and after their parent.
fn place(part: Part, root: &mut Node, rest: &mut [Node], base: usize) {
    match part {
        Part::Seq(v) => {
            // Local index j >= 1 lands at base + j - 1.
            let shift = |n: &Node| {
                if n.is_leaf() {
                    *n
                } else {
                    Node {
                        offset: n.offset + base as u32 - 1,
                        ..*n
                    }
                }
            };
            *root = shift(&v[0]);
            for (d, s) in rest.iter_mut().zip(&v[1..]) {
                *d = shift(s);
            }
        }
        Part::Split { node, kids, .. } => {
            *root = Node {
                offset: base as u32,
                ..node
            };
            let [l, r]: [Part; 2] = kids.try_into().unwrap_or_else(|_| unreachable!());
            let (roots, rest) = rest.split_at_mut(2);
            let (lroot, rroot) = roots.split_at_mut(1);
            let (lrest, rrest) = rest.split_at_mut(l.len() - 1);
            let rbase = base + 2 + lrest.len();
            rayon::join(
                || place(l, &mut lroot[0], lrest, base + 2),
                || place(r, &mut rroot[0], rrest, rbase),
            );
        }
    }
}

fn subtree<R: Send, P: Splitter<R>>(
    p: &P,
    refs: &mut [R],
    offset: usize,
    s: P::State,
    depth: usize,
) -> Result<Part> {
    if refs.len() < PAR_SUBTREE {
        // Room for the root at least, so that this push cannot allocate.
        let mut out = try_vec(refs.len().max(1))?;
        out.push(Node::leaf(Aabb::EMPTY, 0, 0));
        sequential(p, &mut out, 0, refs, offset, s, depth)?;
        return Ok(Part::Seq(out));
    }
    match p.step(refs, s, depth) {
        Step::Leaf => {
            let mut out = try_vec(1)?;
            out.push(Node::leaf(p.bounds(&s), offset as u32, refs.len() as u32));
            Ok(Part::Seq(out))
        }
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
            let len = 1 + l.len() + r.len();
            let mut kids = try_vec(2)?;
            kids.extend([l, r]);
            Ok(Part::Split {
                node: Node::inner(p.bounds(&s), 0, axis),
                len,
                kids,
            })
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
