//! The 8-wide BVH used for single-ray traversal: the binary tree collapsed so that each node
//! holds up to eight children with their boxes in structure-of-arrays layout (one SIMD load
//! per coordinate tests all eight), and each leaf owns a block of up to eight triangles, also
//! SoA, tested against the ray in one go. Rebuilt from the binary tree after every build and
//! refit, in O(n).

use super::node::Node;
use crate::accel::kernels::TriBlock;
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
    /// Union of the used lanes' boxes.
    fn bounds(&self) -> Aabb {
        (0..WIDTH)
            .take_while(|&l| self.child[l] != EMPTY)
            .fold(Aabb::EMPTY, |b, l| b.union(self.lane_box(l)))
    }

    /// The box in `lane`.
    pub(crate) fn lane_box(&self, lane: usize) -> Aabb {
        let (min, max) = (&self.min, &self.max);
        Aabb::new(
            Vec3::new(min[0][lane], min[1][lane], min[2][lane]),
            Vec3::new(max[0][lane], max[1][lane], max[2][lane]),
        )
    }

    pub(crate) fn set_box(&mut self, lane: usize, b: Aabb) {
        for k in 0..3 {
            self.min[k][lane] = b.min[k];
            self.max[k][lane] = b.max[k];
        }
    }

    const EMPTY_NODE: WideNode = WideNode {
        min: [[f32::INFINITY; WIDTH]; 3],
        max: [[f32::INFINITY; WIDTH]; 3],
        child: [EMPTY; WIDTH],
    };

    fn set(&mut self, lane: usize, b: Aabb, r: u32) {
        self.set_box(lane, b);
        self.child[lane] = r;
    }
}

/// The wide tree: `root` is a node index, or a leaf reference for a one-leaf tree. Leaf
/// references hold a block index and the block's triangle count.
/// Fields are crate-private: only the collapse makes one, so every child reference is in
/// range and traversal indexes without bounds checks (`traverse_wide`).
#[derive(Clone, Debug, Default)]
pub struct WideBvh {
    pub(crate) nodes: Vec<WideNode>,
    pub(crate) root: u32,
    pub(crate) blocks: Vec<TriBlock>,
    /// For each binary node that became a lane, `node * WIDTH + lane` (`EMPTY` for the binary
    /// nodes opened inside a wide node): a refit fits only the wide tree, and the binary
    /// boxes are read through the lanes (`binary_bounds`).
    lane_of: Vec<u32>,
}

/// Collapses binary tree `bin` into `nodes` (reference section 6: wide BVHs as in Embree and
/// Dammertz et al. 2008): each wide node takes a binary node's children and repeatedly opens
/// the inner child of largest surface area until it has eight children or only leaves.
/// `leaf(n)` gives the child reference of binary leaf `n`; `lane_of[k]` receives
/// `node * WIDTH + lane` for each binary node `k` that became a lane. Returns the root's
/// reference. Fails only with `OutOfMemory`.
pub(crate) fn collapse_nodes(
    bin: &[Node],
    nodes: &mut Vec<WideNode>,
    lane_of: &mut [u32],
    leaf: &mut dyn FnMut(&Node) -> Result<u32>,
) -> Result<u32> {
    if bin[0].is_leaf() {
        leaf(&bin[0])
    } else {
        open(bin, 0, nodes, lane_of, leaf)
    }
}

/// Emits the wide node for binary inner node `i`, returning its index (see `collapse_nodes`).
fn open(
    bin: &[Node],
    i: usize,
    nodes: &mut Vec<WideNode>,
    lane_of: &mut [u32],
    leaf: &mut dyn FnMut(&Node) -> Result<u32>,
) -> Result<u32> {
    let at = nodes.len();
    try_push(nodes, WideNode::EMPTY_NODE)?;
    let mut kids = [0usize; WIDTH];
    // Surface area of each inner child, -1 for leaves (never opened); computed once per
    // child rather than at every opening.
    let mut areas = [-1f32; WIDTH];
    let area = |k: usize| {
        if bin[k].is_leaf() {
            -1.0
        } else {
            bin[k].bounds().area()
        }
    };
    kids[0] = bin[i].offset as usize;
    kids[1] = kids[0] + 1;
    (areas[0], areas[1]) = (area(kids[0]), area(kids[1]));
    let mut n = 2;
    while n < WIDTH {
        // Open the inner child of largest surface area (the first of equal ones).
        let mut slot = 0;
        for s in 1..n {
            if areas[s] > areas[slot] {
                slot = s;
            }
        }
        if areas[slot] < 0.0 {
            break;
        }
        let k = kids[slot];
        kids[slot] = bin[k].offset as usize;
        kids[n] = bin[k].offset as usize + 1;
        (areas[slot], areas[n]) = (area(kids[slot]), area(kids[n]));
        n += 1;
    }
    for (lane, &k) in kids[..n].iter().enumerate() {
        let node = &bin[k];
        let r = if node.is_leaf() {
            leaf(node)?
        } else {
            open(bin, k, nodes, lane_of, leaf)?
        };
        nodes[at].set(lane, node.bounds(), r);
        lane_of[k] = (at * WIDTH + lane) as u32;
    }
    Ok(at as u32)
}

impl WideBvh {
    /// The object tree: `collapse_nodes`, with a block of triangles per leaf. Fails only with
    /// `OutOfMemory`.
    pub fn collapse(bin: &[Node], prims: &[u32], mesh: &TriangleMesh) -> Result<WideBvh> {
        let mut w = WideBvh {
            nodes: try_vec(bin.len() / 4 + 1)?,
            root: EMPTY,
            blocks: try_vec(bin.len() / 2 + 1)?,
            lane_of: try_vec(bin.len())?,
        };
        if prims.is_empty() {
            return Ok(w);
        }
        w.lane_of.resize(bin.len(), EMPTY);
        // The structure is made sequentially, recording each block's first primitive and
        // count; the blocks (random reads of the mesh) are then made in parallel, each written
        // once.
        let mut ranges: Vec<(u32, u32)> = try_vec(bin.len() / 2 + 1)?;
        w.root = collapse_nodes(bin, &mut w.nodes, &mut w.lane_of, &mut |n| {
            assert!(
                n.count() as usize <= WIDTH,
                "builders make leaves of at most {WIDTH} triangles"
            );
            try_push(&mut ranges, (n.offset, n.count()))?;
            Ok(leaf_ref(ranges.len() as u32 - 1, n.count()))
        })?;
        use rayon::prelude::*;
        ranges
            .par_iter()
            .with_min_len(1024)
            .map(|&(f, c)| TriBlock::new(&prims[f as usize..(f + c) as usize], mesh))
            .collect_into_vec(&mut w.blocks);
        Ok(w)
    }

    /// A copy to refit, made fallibly.
    pub(crate) fn try_clone(&self) -> Result<WideBvh> {
        Ok(WideBvh {
            nodes: try_copy(&self.nodes)?,
            root: self.root,
            blocks: try_copy(&self.blocks)?,
            lane_of: try_copy(&self.lane_of)?,
        })
    }

    /// Refits to `mesh` (reference section 6.4.1) bottom-up over the wide tree alone: each
    /// block is rewritten from the mesh, giving its lane's box, and each inner lane's box is
    /// the union of its child's lanes. The binary tree is not touched: its boxes are the
    /// lanes' (`binary_bounds`), so one pass over the triangles and the wide nodes does it.
    /// A depth-first sweep, which visits nodes and blocks in memory order (the collapse laid
    /// them out depth-first). O(n), no allocation. Runs on the current rayon pool: the
    /// subtrees below the top two levels are independent tasks.
    /// Returns the root's box.
    pub fn refit(&mut self, mesh: &TriangleMesh) -> Aabb {
        if self.root == EMPTY {
            return Aabb::EMPTY;
        }
        let par_depth = if self.blocks.len() < PAR_BLOCKS {
            0
        } else {
            PAR_DEPTH
        };
        let w = Shared {
            nodes: self.nodes.as_mut_ptr(),
            n_nodes: self.nodes.len(),
            blocks: self.blocks.as_mut_ptr(),
            n_blocks: self.blocks.len(),
            mesh,
        };
        fit_ref(&w, self.root, par_depth)
    }

    /// The refit as it was before the wide tree was refitted directly: lanes copied from the
    /// binary tree `bin` (already refitted), blocks rewritten from the mesh.
    #[cfg(test)]
    pub(crate) fn refit_from_binary(&mut self, bin: &[Node], mesh: &TriangleMesh) {
        for (k, &at) in self.lane_of.iter().enumerate() {
            if at != EMPTY {
                let (node, lane) = (&mut self.nodes[at as usize / WIDTH], at as usize % WIDTH);
                let r = node.child[lane];
                node.set(lane, bin[k].bounds(), r);
            }
        }
        for block in &mut self.blocks {
            block.degenerate = 0;
            for lane in 0..WIDTH {
                if block.prim[lane] == u32::MAX {
                    break;
                }
                let tri = mesh.triangle(block.prim[lane]);
                block.degenerate |= (crate::accel::kernels::is_degenerate(&tri) as u8) << lane;
                for (vi, vert) in tri.iter().enumerate() {
                    for a in 0..3 {
                        block.v[vi][a][lane] = vert[a];
                    }
                }
            }
        }
    }

    /// The box of binary node `i` of `bin` (the tree this one was collapsed from), current
    /// after refits: a lane's box, or for a node opened inside a wide node, the union of its
    /// children's. Nodes of a tree without the collapse keep their own boxes.
    pub fn binary_bounds(&self, bin: &[Node], i: usize) -> Aabb {
        if self.lane_of.is_empty() {
            return bin[i].bounds();
        }
        let at = self.lane_of[i];
        if at != EMPTY {
            return self.nodes[at as usize / WIDTH].lane_box(at as usize % WIDTH);
        }
        let n = &bin[i];
        if n.is_leaf() {
            // A one-leaf tree: no lanes, and `Bvh::refit` keeps the leaf's box.
            return n.bounds();
        }
        let l = n.offset as usize;
        self.binary_bounds(bin, l)
            .union(self.binary_bounds(bin, l + 1))
    }

    pub fn memory_bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<WideNode>()
            + self.blocks.capacity() * std::mem::size_of::<TriBlock>()
            + self.lane_of.capacity() * 4
    }
}

/// A refit is partial when at most this share of the vertices moved (1/PARTIAL_SHARE);
/// beyond it, marking what moved costs more than it saves.
const PARTIAL_SHARE: usize = 8;

impl WideBvh {
    /// The partial refit of reference section 6.4.1: rewrites only the blocks holding a
    /// triangle with a vertex that differs (bit for bit) between `old`, the vertices the tree
    /// fits now, and `mesh`, and the lanes above them. False, having changed nothing, when
    /// too many vertices moved for it to pay (the caller refits in full). The walk still
    /// visits every wide node (a fifth of the blocks' memory), not the clean blocks.
    pub(crate) fn refit_partial(
        &mut self,
        mesh: &TriangleMesh,
        old: &TriangleMesh,
    ) -> Result<bool> {
        let n = mesh.vertices.len();
        if self.root == EMPTY || old.vertices.len() != n || is_leaf(self.root) {
            return Ok(false);
        }
        let mut moved: Vec<bool> = try_vec(n)?;
        let (mut count, limit) = (0, n / PARTIAL_SHARE);
        for (a, b) in mesh.vertices.iter().zip(&old.vertices) {
            let m = a.to_array().map(f32::to_bits) != b.to_array().map(f32::to_bits);
            count += m as usize;
            if count > limit {
                return Ok(false); // early: a deformation of everything costs a few compares
            }
            moved.push(m);
        }
        let mut dirty: Vec<bool> = try_vec(self.blocks.len())?;
        dirty.extend(self.blocks.iter().map(|b| {
            b.prim.iter().take_while(|&&p| p != u32::MAX).any(|&p| {
                mesh.triangles[p as usize]
                    .iter()
                    .any(|&v| moved[v as usize])
            })
        }));
        self.fit_dirty(self.root as usize, &dirty, mesh);
        Ok(true)
    }

    /// Refits the dirty blocks below wide node `j` and the lanes above them; whether any
    /// lane of `j` changed.
    fn fit_dirty(&mut self, j: usize, dirty: &[bool], mesh: &TriangleMesh) -> bool {
        let child = self.nodes[j].child;
        let mut changed = false;
        for (lane, &c) in child.iter().enumerate().take_while(|(_, &c)| c != EMPTY) {
            let b = if is_leaf(c) {
                let (first, count) = leaf_range(c);
                if !dirty[first] {
                    continue;
                }
                self.blocks[first].refit(count, mesh)
            } else {
                if !self.fit_dirty(c as usize, dirty, mesh) {
                    continue;
                }
                self.nodes[c as usize].bounds()
            };
            self.nodes[j].set_box(lane, b);
            changed = true;
        }
        changed
    }
}

/// Refits below this many blocks run on the calling thread only.
const PAR_BLOCKS: usize = 4096;
/// Subtrees below the top `PAR_DEPTH` levels of wide nodes (up to 8^PAR_DEPTH) are refitted as
/// separate tasks: plenty for two threads to balance, few enough to cost little to schedule.
const PAR_DEPTH: usize = 2;

/// The node and block arrays shared by refit tasks. Each task writes only the nodes and blocks
/// of its own subtree, and a tree reaches every node and block exactly once (the collapse gives
/// each wide node one parent lane and each block one leaf lane), so the writes never overlap.
struct Shared<'a> {
    nodes: *mut WideNode,
    n_nodes: usize,
    blocks: *mut TriBlock,
    n_blocks: usize,
    mesh: &'a TriangleMesh,
}
// SAFETY: the pointers are only dereferenced as described above.
unsafe impl Send for Shared<'_> {}
unsafe impl Sync for Shared<'_> {}

/// Refits what child reference `r` points to and returns its box.
fn fit_ref(w: &Shared, r: u32, par_depth: usize) -> Aabb {
    if is_leaf(r) {
        let (first, count) = leaf_range(r);
        assert!(first < w.n_blocks);
        // SAFETY: in bounds, and block `first` is reached only through this lane (above).
        let block = unsafe { &mut *w.blocks.add(first) };
        block.refit(count, w.mesh)
    } else {
        fit_node(w, r as usize, par_depth)
    }
}

/// Refits wide node `j`'s children, then its lanes; returns the union of its lanes.
fn fit_node(w: &Shared, j: usize, par_depth: usize) -> Aabb {
    assert!(j < w.n_nodes);
    // SAFETY: in bounds, and node `j` is read and written only by this call (above); the
    // children are other nodes and blocks.
    let child = unsafe { (*w.nodes.add(j)).child };
    // Lanes are filled from the first: the used ones are a prefix.
    let n = child.iter().take_while(|&&c| c != EMPTY).count();
    // The children's memory is read and rewritten next: ask for all of it at once (the
    // sweep is bound by memory latency, one child after another otherwise).
    for &c in &child[..n] {
        if is_leaf(c) {
            let first = leaf_range(c).0.min(w.n_blocks - 1);
            prefetch(
                w.blocks.wrapping_add(first) as *const u8,
                size_of::<TriBlock>(),
            );
        } else {
            let k = (c as usize).min(w.n_nodes - 1);
            prefetch(w.nodes.wrapping_add(k) as *const u8, size_of::<WideNode>());
        }
    }
    let mut boxes = [Aabb::EMPTY; WIDTH];
    if par_depth > 0 {
        fit_lanes_par(w, &child[..n], &mut boxes[..n], par_depth - 1);
    } else {
        for (b, &c) in boxes.iter_mut().zip(&child[..n]) {
            *b = fit_ref(w, c, 0);
        }
    }
    // SAFETY: as above.
    let node = unsafe { &mut *w.nodes.add(j) };
    let mut all = Aabb::EMPTY;
    for (lane, b) in boxes[..n].iter().enumerate() {
        node.set_box(lane, *b);
        all = all.union(*b);
    }
    all
}

/// Hints that the `len` bytes at `p` will be written soon (no effect on results).
#[inline(always)]
fn prefetch(p: *const u8, len: usize) {
    #[cfg(target_arch = "x86_64")]
    for off in (0..len).step_by(64) {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: a prefetch never faults, whatever the address.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(off) as *const i8) };
    }
}

/// `fit_ref` of the children `refs` into `out`, split in halves across the pool.
fn fit_lanes_par(w: &Shared, refs: &[u32], out: &mut [Aabb], par_depth: usize) {
    if let [r] = refs {
        out[0] = fit_ref(w, *r, par_depth);
        return;
    }
    let mid = refs.len() / 2;
    let (a, b) = out.split_at_mut(mid);
    rayon::join(
        || fit_lanes_par(w, &refs[..mid], a, par_depth),
        || fit_lanes_par(w, &refs[mid..], b, par_depth),
    );
}
