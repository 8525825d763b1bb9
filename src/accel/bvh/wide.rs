//! The 8-wide BVH used for single-ray traversal: the binary tree collapsed so that each node
//! holds up to eight children with their boxes in structure-of-arrays layout (one SIMD load
//! per coordinate tests all eight), and each leaf owns a block of up to eight triangles, also
//! SoA, tested against the ray in one go. Rebuilt from the binary tree after every build and
//! refit, in O(n).

use super::node::Node;
use crate::geometry::TriangleMesh;
use crate::math::{Aabb, Vec3};

pub const WIDTH: usize = 8;

/// Child slot of a wide node: an inner node index, a leaf, or empty.
pub const EMPTY: u32 = u32::MAX;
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
}

impl TriBlock {
    fn new(prims: &[u32], mesh: &TriangleMesh) -> Self {
        let mut b = TriBlock {
            v: [[[0.0; WIDTH]; 3]; 3],
            prim: [u32::MAX; WIDTH],
        };
        for (lane, &p) in prims.iter().enumerate() {
            for (vi, vert) in mesh.triangle(p).iter().enumerate() {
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
}

impl WideBvh {
    /// Collapses a binary tree (reference section 6: wide BVHs as in Embree and Dammertz et al.
    /// 2008): each wide node takes a binary node's children and repeatedly opens the inner child
    /// of largest surface area until it has eight children or only leaves.
    pub fn collapse(bin: &[Node], prims: &[u32], mesh: &TriangleMesh) -> WideBvh {
        let mut w = WideBvh {
            nodes: Vec::with_capacity(bin.len() / 4 + 1),
            root: EMPTY,
            blocks: Vec::new(),
        };
        if prims.is_empty() {
            return w;
        }
        w.root = if bin[0].is_leaf() {
            w.leaf(&bin[0], prims, mesh)
        } else {
            w.open(bin, 0, prims, mesh)
        };
        w
    }

    fn leaf(&mut self, n: &Node, prims: &[u32], mesh: &TriangleMesh) -> u32 {
        let range = &prims[n.offset as usize..(n.offset + n.count()) as usize];
        assert!(
            range.len() <= WIDTH,
            "builders make leaves of at most {WIDTH} triangles"
        );
        self.blocks.push(TriBlock::new(range, mesh));
        leaf_ref(self.blocks.len() as u32 - 1, n.count())
    }

    /// Emits the wide node for binary inner node `i`, returning its index.
    fn open(&mut self, bin: &[Node], i: usize, prims: &[u32], mesh: &TriangleMesh) -> u32 {
        let at = self.nodes.len();
        self.nodes.push(WideNode::EMPTY_NODE);
        let mut kids: Vec<usize> = vec![bin[i].offset as usize, bin[i].offset as usize + 1];
        while kids.len() < WIDTH {
            let best = kids
                .iter()
                .enumerate()
                .filter(|(_, &k)| !bin[k].is_leaf())
                .max_by(|a, b| {
                    bin[*a.1]
                        .bounds()
                        .area()
                        .total_cmp(&bin[*b.1].bounds().area())
                });
            let Some((slot, &k)) = best else { break };
            kids.swap_remove(slot);
            kids.push(bin[k].offset as usize);
            kids.push(bin[k].offset as usize + 1);
        }
        for (lane, &k) in kids.iter().enumerate() {
            let n = &bin[k];
            let r = if n.is_leaf() {
                self.leaf(n, prims, mesh)
            } else {
                self.open(bin, k, prims, mesh)
            };
            self.nodes[at].set(lane, n.bounds(), r);
        }
        at as u32
    }

    pub fn memory_bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<WideNode>()
            + self.blocks.capacity() * std::mem::size_of::<TriBlock>()
    }
}
