//! The 8-wide BVH used for single-ray traversal: the binary tree collapsed so that each node
//! holds up to eight children with their boxes in structure-of-arrays layout (one SIMD load
//! per coordinate tests all eight), and each leaf owns a block of up to eight triangles, also
//! SoA, tested against the ray in one go. Rebuilt from the binary tree after every build and
//! refit, in O(n).

use super::node::Node;
use crate::error::{try_copy, try_push, try_vec, Result};
use crate::geometry::TriangleMesh;
use crate::math::{Aabb, Vec3};

pub(crate) const WIDTH: usize = 8;

/// Child slot of a wide node: an inner node index, a leaf, or empty.
pub(crate) const EMPTY: u32 = u32::MAX;
const LEAF_BIT: u32 = 1 << 31;
const COUNT_SHIFT: u32 = 27;
/// Leaves may reference at most 16 triangles starting below 2^27.
const FIRST_MASK: u32 = (1 << COUNT_SHIFT) - 1;

#[inline]
pub fn leaf_ref(first: u32, count: u32) -> u32 {
    debug_assert!((1..=16).contains(&count) && first <= FIRST_MASK);
    LEAF_BIT | ((count - 1) << COUNT_SHIFT) | first
}

#[inline]
pub fn is_leaf(r: u32) -> bool {
    r & LEAF_BIT != 0 && r != EMPTY
}

/// `(first, count)` of a leaf reference.
#[inline]
pub fn leaf_range(r: u32) -> (usize, usize) {
    (
        (r & FIRST_MASK) as usize,
        (((r >> COUNT_SHIFT) & 0xF) + 1) as usize,
    )
}

/// Eight children's boxes (SoA) and references. Empty slots have a box at +infinity, which no
/// ray can enter, so the box test needs no validity mask.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub struct WideNode {
    pub min: [[f32; WIDTH]; 3],
    pub max: [[f32; WIDTH]; 3],
    pub child: [u32; WIDTH],
}

impl WideNode {
    const EMPTY_NODE: WideNode = WideNode {
        min: [[f32::INFINITY; WIDTH]; 3],
        max: [[f32::INFINITY; WIDTH]; 3],
        child: [EMPTY; WIDTH],
    };

    fn set(&mut self, lane: usize, b: Aabb, r: u32) {
        for k in 0..3 {
            self.min[k][lane] = b.min[k];
            self.max[k][lane] = b.max[k];
        }
        self.child[lane] = r;
    }
}

/// Up to eight triangles of one leaf: `v[vertex][axis][lane]`, with the original triangle
/// index per lane. Lanes past the leaf's count are unused.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub struct TriBlock {
    pub v: [[[f32; WIDTH]; 3]; 3],
    pub prim: [u32; WIDTH],
    /// Bit per lane: the triangle has zero area (its edges' cross product is exactly zero in
    /// double precision). Such triangles are never hit, even where rounding in the single
    /// precision test would find a non-zero determinant.
    pub degenerate: u8,
}

/// Whether a triangle has exactly zero area in double precision.
fn is_degenerate(t: &[Vec3; 3]) -> bool {
    let [a, b, c] = t.map(|p| p.as_dvec3());
    (b - a).cross(c - a) == glam::DVec3::ZERO
}

impl TriBlock {
    fn new(prims: &[u32], mesh: &TriangleMesh) -> Self {
        let mut b = TriBlock {
            v: [[[0.0; WIDTH]; 3]; 3],
            prim: [u32::MAX; WIDTH],
            degenerate: 0,
        };
        for (lane, &p) in prims.iter().enumerate() {
            let tri = mesh.triangle(p);
            b.degenerate |= (is_degenerate(&tri) as u8) << lane;
            for (vi, vert) in tri.iter().enumerate() {
                for k in 0..3 {
                    b.v[vi][k][lane] = vert[k];
                }
            }
            b.prim[lane] = p;
        }
        b
    }

    /// The triangle in `lane`.
    #[inline(always)]
    pub fn triangle(&self, lane: usize) -> [Vec3; 3] {
        let p = |vi: usize| {
            Vec3::new(
                self.v[vi][0][lane],
                self.v[vi][1][lane],
                self.v[vi][2][lane],
            )
        };
        [p(0), p(1), p(2)]
    }
}

/// The wide tree: `root` is a node index, or a leaf reference for a one-leaf tree. Leaf
/// references hold a block index and the block's triangle count.
#[derive(Clone, Debug, Default)]
pub struct WideBvh {
    pub nodes: Vec<WideNode>,
    pub root: u32,
    pub blocks: Vec<TriBlock>,
    /// The binary node behind each lane (`EMPTY` for empty lanes), so a refit of the binary
    /// tree carries over by copying boxes instead of collapsing again.
    src: Vec<[u32; WIDTH]>,
    /// Triangle count of each block.
    counts: Vec<u8>,
}

impl WideBvh {
    /// Collapses a binary tree (reference section 6: wide BVHs as in Embree and Dammertz et al.
    /// 2008): each wide node takes a binary node's children and repeatedly opens the inner child
    /// of largest surface area until it has eight children or only leaves.
    /// Fails only with `OutOfMemory`.
    pub fn collapse(bin: &[Node], prims: &[u32], mesh: &TriangleMesh) -> Result<WideBvh> {
        let mut w = WideBvh {
            nodes: try_vec(bin.len() / 4 + 1)?,
            root: EMPTY,
            blocks: try_vec(bin.len() / 2 + 1)?,
            src: try_vec(bin.len() / 4 + 1)?,
            counts: try_vec(bin.len() / 2 + 1)?,
        };
        if prims.is_empty() {
            return Ok(w);
        }
        w.root = if bin[0].is_leaf() {
            w.leaf(&bin[0], prims, mesh)?
        } else {
            w.open(bin, 0, prims, mesh)?
        };
        Ok(w)
    }

    /// A copy to refit, made fallibly.
    pub(crate) fn try_clone(&self) -> Result<WideBvh> {
        Ok(WideBvh {
            nodes: try_copy(&self.nodes)?,
            root: self.root,
            blocks: try_copy(&self.blocks)?,
            src: try_copy(&self.src)?,
            counts: try_copy(&self.counts)?,
        })
    }

    fn leaf(&mut self, n: &Node, prims: &[u32], mesh: &TriangleMesh) -> Result<u32> {
        let range = &prims[n.offset as usize..(n.offset + n.count()) as usize];
        assert!(
            range.len() <= WIDTH,
            "builders make leaves of at most {WIDTH} triangles"
        );
        try_push(&mut self.blocks, TriBlock::new(range, mesh))?;
        try_push(&mut self.counts, range.len() as u8)?;
        Ok(leaf_ref(self.blocks.len() as u32 - 1, n.count()))
    }

    /// Emits the wide node for binary inner node `i`, returning its index.
    fn open(&mut self, bin: &[Node], i: usize, prims: &[u32], mesh: &TriangleMesh) -> Result<u32> {
        let at = self.nodes.len();
        try_push(&mut self.nodes, WideNode::EMPTY_NODE)?;
        try_push(&mut self.src, [EMPTY; WIDTH])?;
        let mut kids = [0usize; WIDTH];
        kids[0] = bin[i].offset as usize;
        kids[1] = kids[0] + 1;
        let mut n = 2;
        while n < WIDTH {
            // Open the inner child of largest surface area.
            let mut best: Option<(usize, f32)> = None;
            for (slot, &k) in kids[..n].iter().enumerate() {
                let area = bin[k].bounds().area();
                if !bin[k].is_leaf() && best.is_none_or(|b| area > b.1) {
                    best = Some((slot, area));
                }
            }
            let Some((slot, _)) = best else { break };
            let k = kids[slot];
            kids[slot] = bin[k].offset as usize;
            kids[n] = bin[k].offset as usize + 1;
            n += 1;
        }
        for (lane, &k) in kids[..n].iter().enumerate() {
            let node = &bin[k];
            let r = if node.is_leaf() {
                self.leaf(node, prims, mesh)?
            } else {
                self.open(bin, k, prims, mesh)?
            };
            self.nodes[at].set(lane, node.bounds(), r);
            self.src[at][lane] = k as u32;
        }
        Ok(at as u32)
    }

    /// Carries a refit of the binary tree over: boxes from the lanes' binary nodes, and the
    /// moved vertices into the triangle blocks. O(n), no allocation.
    /// Runs on the current rayon pool: nodes and blocks are independent of each other.
    pub fn refit(&mut self, bin: &[Node], mesh: &TriangleMesh) {
        use rayon::prelude::*;
        // Chunks of a few thousand: enough work per task to pay for the scheduling.
        const CHUNK: usize = 2048;
        let nodes = self.nodes.par_iter_mut().zip(self.src.par_iter());
        nodes.with_min_len(CHUNK).for_each(|(node, src)| {
            for (lane, &k) in src.iter().enumerate() {
                if k != EMPTY {
                    let b = bin[k as usize].bounds();
                    for a in 0..3 {
                        node.min[a][lane] = b.min[a];
                        node.max[a][lane] = b.max[a];
                    }
                }
            }
        });
        let blocks = self.blocks.par_iter_mut().zip(self.counts.par_iter());
        blocks.with_min_len(CHUNK).for_each(|(block, &count)| {
            block.degenerate = 0;
            for lane in 0..count as usize {
                let tri = mesh.triangle(block.prim[lane]);
                block.degenerate |= (is_degenerate(&tri) as u8) << lane;
                for (vi, vert) in tri.iter().enumerate() {
                    for a in 0..3 {
                        block.v[vi][a][lane] = vert[a];
                    }
                }
            }
        });
    }

    pub fn memory_bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<WideNode>()
            + self.blocks.capacity() * std::mem::size_of::<TriBlock>()
            + self.src.capacity() * std::mem::size_of::<[u32; WIDTH]>()
            + self.counts.capacity()
    }
}
