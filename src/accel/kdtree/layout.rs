//! Packs a builder's tree into the traversal's arrays: nodes depth first with the two
//! children of a node side by side, and each leaf's triangles in consecutive blocks.

use super::node::{KdNode, MAX_INDEX};
use super::tree::Tree;
use super::KdTree;
use crate::accel::isa::Isa;
use crate::accel::kernels::{TriBlock, LANES};
use crate::accel::SAH;
use crate::error::{try_vec, Error, Result};
use crate::geometry::TriangleMesh;
use crate::math::Aabb;

pub(super) fn lay_out(tree: &Tree, bounds: Aabb, mesh: &TriangleMesh) -> Result<KdTree> {
    let (mut nodes, mut blocks, mut references) = (0, 0, 0);
    count(tree, &mut nodes, &mut blocks, &mut references);
    if nodes > MAX_INDEX || blocks > MAX_INDEX {
        return Err(Error::out_of_memory(
            "the kd-tree has more nodes or blocks than its 30-bit references reach",
        ));
    }
    let mut l = Layout {
        mesh,
        nodes: try_vec(nodes)?,
        blocks: try_vec(blocks)?,
        root_area: area(&bounds),
        sah: 0.0,
    };
    l.nodes.push(KdNode::leaf(0, 0));
    l.node(0, tree, bounds);
    Ok(KdTree {
        nodes: l.nodes,
        blocks: l.blocks,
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

fn count(t: &Tree, nodes: &mut usize, blocks: &mut usize, references: &mut usize) {
    *nodes += 1;
    match t {
        Tree::Leaf(tris) => {
            *blocks += tris.len().div_ceil(LANES);
            *references += tris.len();
        }
        Tree::Inner { below, above, .. } => {
            count(below, nodes, blocks, references);
            count(above, nodes, blocks, references);
        }
    }
}

fn area(b: &Aabb) -> f64 {
    let e = (b.max - b.min).as_dvec3();
    2.0 * (e.x * e.y + e.y * e.z + e.z * e.x)
}

struct Layout<'a> {
    mesh: &'a TriangleMesh,
    nodes: Vec<KdNode>,
    blocks: Vec<TriBlock>,
    root_area: f64,
    /// SAH cost under the shared model, summed as nodes are laid out.
    sah: f64,
}

impl Layout<'_> {
    /// Lays out `t` in the slot `at`, which is reserved.
    fn node(&mut self, at: usize, t: &Tree, cell: Aabb) {
        let rel = (area(&cell) / self.root_area) as f32;
        match t {
            Tree::Leaf(tris) => {
                let first = self.blocks.len();
                for chunk in tris.chunks(LANES) {
                    self.blocks.push(TriBlock::new(chunk, self.mesh));
                }
                self.nodes[at] = KdNode::leaf(first, tris.len());
                self.sah += SAH.leaf(rel, tris.len()) as f64;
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
                let flags = empty(below) | empty(above) << 1;
                self.nodes[at] = KdNode::inner(*axis, *split, children, flags);
                self.sah += SAH.inner(rel) as f64;
                let (mut below_cell, mut above_cell) = (cell, cell);
                below_cell.max[*axis] = *split;
                above_cell.min[*axis] = *split;
                self.node(children, below, below_cell);
                self.node(children + 1, above, above_cell);
            }
        }
    }
}
