//! Lazy builds (reference 5.2, the Razor system's deferred construction): the top of the
//! tree is built at once, down to cells of a few hundred to a few thousand triangles, and a
//! cell's subtree is built by the first ray that reaches it. Frames stay immutable to the
//! caller: a cell is built once (`OnceLock`), other rays reaching it meanwhile wait for that
//! build only, and the built subtree is never changed again.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

use super::tree::Ref;
use super::KdTree;
use crate::accel::hit::ObjHit;
use crate::accel::kernels::one_ray::Kernel;
use crate::accel::kernels::{TriBlock, LANES};
use crate::geometry::TriangleMesh;
use crate::math::{Aabb, RayPre};

/// Cells of a lazy build hold at most this many triangles: a 256th of the object, within
/// these bounds (smaller cells build less of what rays do not reach; larger ones cost fewer
/// waits and a smaller eager top).
pub(super) fn cell_size(triangles: usize) -> usize {
    (triangles / 256).clamp(256, 4096)
}

/// A cell whose subtree is built when a ray first reaches it.
#[derive(Debug)]
pub(super) struct LazyCell {
    /// Its triangles, with their bounds clipped to the cell.
    refs: Vec<Ref>,
    pub(super) cell: Aabb,
    /// The subtree once built; `None` if its build failed (out of memory): rays then test
    /// the cell's triangles one by one, which is slow but exact.
    tree: OnceLock<Option<KdTree>>,
}

impl LazyCell {
    pub(super) fn new(refs: Vec<Ref>, cell: Aabb) -> Self {
        Self {
            refs,
            cell,
            tree: OnceLock::new(),
        }
    }

    /// The subtree, built by `build` from the cell's triangles and box if no ray reached the
    /// cell before (`None` if that build failed).
    pub(super) fn tree_or(
        &self,
        build: impl FnOnce(&[Ref], Aabb) -> Option<KdTree>,
    ) -> Option<&KdTree> {
        self.tree
            .get_or_init(|| build(&self.refs, self.cell))
            .as_ref()
    }

    /// Whether a ray has reached the cell (and built it).
    #[cfg(test)]
    pub(super) fn is_built(&self) -> bool {
        self.tree.get().is_some()
    }

    /// Heap bytes: the triangles kept for the build, and the subtree once built.
    pub(super) fn memory_bytes(&self) -> usize {
        use crate::accel::Accel;
        self.refs.capacity() * std::mem::size_of::<Ref>()
            + self
                .tree
                .get()
                .and_then(|t| t.as_ref())
                .map_or(0, |t| t.memory_bytes())
    }
}

/// Nodes and triangle references built so far (the eager part, then each cell as built).
#[derive(Debug)]
pub(super) struct Progress {
    nodes: AtomicU64,
    references: AtomicU64,
}

impl Progress {
    pub(super) fn new(nodes: usize, references: usize) -> Self {
        Self {
            nodes: AtomicU64::new(nodes as u64),
            references: AtomicU64::new(references as u64),
        }
    }

    /// Counts a cell's subtree as built.
    pub(super) fn add(&self, nodes: usize, references: usize) {
        self.nodes.fetch_add(nodes as u64, Ordering::Relaxed);
        self.references
            .fetch_add(references as u64, Ordering::Relaxed);
    }

    /// Nodes and triangle references built so far.
    pub(super) fn get(&self) -> (u64, u64) {
        (
            self.nodes.load(Ordering::Relaxed),
            self.references.load(Ordering::Relaxed),
        )
    }
}

/// The closest hit among a cell's triangles, block by block (a cell whose build failed).
#[cold]
pub(super) fn cell_closest<K: Kernel>(
    t: &KdTree,
    i: usize,
    mesh: &TriangleMesh,
    r: &RayPre,
    tnear: f32,
    hit: &mut ObjHit,
    k: &mut K,
) -> bool {
    let mut found = false;
    for_blocks(t, i, mesh, |b, n| found |= k.closest(b, n, r, tnear, hit));
    found
}

/// Whether one of a cell's triangles lies in `(tnear, tfar)`, block by block.
#[cold]
pub(super) fn cell_any<K: Kernel>(
    t: &KdTree,
    i: usize,
    mesh: &TriangleMesh,
    r: &RayPre,
    tnear: f32,
    tfar: f32,
    k: &mut K,
) -> bool {
    let mut hit = false;
    for_blocks(t, i, mesh, |b, n| hit = hit || k.any(b, n, r, tnear, tfar));
    hit
}

/// Hands a cell's triangles to `test` in blocks gathered from the mesh (what the cell's
/// leaves would hold, degenerate lanes marked), so the caller's kernel tests them.
fn for_blocks(t: &KdTree, i: usize, mesh: &TriangleMesh, mut test: impl FnMut(&TriBlock, usize)) {
    let mut ids = [0u32; LANES];
    for chunk in t.lazy[i].refs.chunks(LANES) {
        for (id, rf) in ids.iter_mut().zip(chunk) {
            *id = rf.tri;
        }
        test(&TriBlock::new(&ids[..chunk.len()], mesh), chunk.len());
    }
}
