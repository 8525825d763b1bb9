//! Packs a builder's tree into the traversal's arrays: nodes depth first with the two
//! children of a node side by side, and each leaf's triangles in consecutive blocks.

use super::lazy::{LazyCell, Progress};
use super::node::{KdNode, MAX_INDEX};
use super::tree::Tree;
use super::KdTree;
use crate::accel::isa::Isa;
use crate::accel::kernels::{TriBlock, LANES};
use crate::accel::SAH;
use crate::error::{try_vec, Error, Result};
use crate::geometry::TriangleMesh;
use crate::math::Aabb;
use crate::types::BuildKind;

pub(super) fn lay_out(
    tree: Tree,
    bounds: Aabb,
    mesh: &TriangleMesh,
    cell_build: BuildKind,
) -> Result<KdTree> {
    let (mut nodes, mut blocks, mut references, mut cells) = (0, 0, 0, 0);
    count(&tree, &mut nodes, &mut blocks, &mut references, &mut cells);
    if nodes > MAX_INDEX || blocks > MAX_INDEX {
        return Err(Error::out_of_memory(
            "the kd-tree has more nodes or blocks than its 30-bit references reach",
        ));
    }
    let mut l = Layout {
        mesh,
        nodes: try_vec(nodes)?,
        blocks: try_vec(blocks)?,
        lazy: try_vec(cells)?,
        root_area: bounds.area_f64(),
        sah: 0.0,
    };
    l.nodes.push(KdNode::leaf(0, 0));
    l.node(0, tree, bounds);
    let progress = Progress::new(l.nodes.len() - l.lazy.len(), references);
    Ok(KdTree {
        nodes: l.nodes,
        blocks: l.blocks,
        lazy: l.lazy,
        cell_build,
        progress,
        bounds,
        sah: if l.root_area > 0.0 && l.root_area.is_finite() {
            l.sah as f32
        } else {
            0.0
        },
        references,
        isa: Isa::detect(),
    })
}

fn count(t: &Tree, nodes: &mut usize, blocks: &mut usize, refs: &mut usize, cells: &mut usize) {
    *nodes += 1;
    match t {
        Tree::Leaf(tris) => {
            *blocks += tris.len().div_ceil(LANES);
            *refs += tris.len();
        }
        Tree::Lazy(_) => *cells += 1,
        Tree::Inner { below, above, .. } => {
            count(below, nodes, blocks, refs, cells);
            count(above, nodes, blocks, refs, cells);
        }
    }
}

struct Layout<'a> {
    mesh: &'a TriangleMesh,
    nodes: Vec<KdNode>,
    blocks: Vec<TriBlock>,
    lazy: Vec<LazyCell>,
    root_area: f64,
    /// SAH cost under the shared model, summed as nodes are laid out.
    sah: f64,
}

impl Layout<'_> {
    /// Lays out `t` in the slot `at`, which is reserved.
    fn node(&mut self, at: usize, t: Tree, cell: Aabb) {
        let rel = (cell.area_f64() / self.root_area) as f32;
        match t {
            Tree::Leaf(tris) => {
                let first = self.blocks.len();
                for chunk in tris.chunks(LANES) {
                    self.blocks.push(TriBlock::new(chunk, self.mesh));
                }
                self.nodes[at] = KdNode::leaf(first, tris.len());
                self.sah += SAH.leaf(rel, tris.len()) as f64;
            }
            Tree::Lazy(refs) => {
                // Costed as the leaf it is until built.
                self.sah += SAH.leaf(rel, refs.len()) as f64;
                self.nodes[at] = KdNode::lazy(self.lazy.len());
                self.lazy.push(LazyCell::new(refs, cell));
            }
            Tree::Inner {
                axis,
                split,
                below,
                above,
            } => {
                let children = self.nodes.len();
                self.nodes.push(KdNode::leaf(0, 0));
                self.nodes.push(KdNode::leaf(0, 0));
                let empty = |t: &Tree| matches!(t, Tree::Leaf(v) if v.is_empty()) as u32;
                let flags = empty(&below) | empty(&above) << 1;
                self.nodes[at] = KdNode::inner(axis, split, children, flags);
                self.sah += SAH.inner(rel) as f64;
                let (mut below_cell, mut above_cell) = (cell, cell);
                below_cell.max[axis] = split;
                above_cell.min[axis] = split;
                self.node(children, *below, below_cell);
                self.node(children + 1, *above, above_cell);
            }
        }
    }
}
