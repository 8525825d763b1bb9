//! The kd-tree engine (reference 5.1-5.2): axis-aligned split planes down to leaves of
//! triangle blocks, with triangles clipped to their cells when built ("perfect splits"), and
//! traversed front to back. kd-trees have no refit: a moving object is rebuilt.

mod build_binned;
mod build_exact;
mod clip;
mod cost;
mod events;
mod layout;
mod lazy;
mod lazy_build;
mod node;
#[cfg(target_arch = "x86_64")]
mod packet;
mod sides;
mod sweep;
#[cfg(test)]
mod tests;
mod traverse;
mod tree;

use super::isa::Isa;
use super::kernels::one_ray::Filtered;
use super::kernels::{is_degenerate, TriBlock, LANES};
use super::{Accel, Accept, BuildCtx, ObjHit, PacketQuery};
use crate::error::{try_vec, Error, Result};
use crate::geometry::TriangleMesh;
use crate::math::{Aabb, RayPre};
use crate::types::BuildKind;
use node::KdNode;
use tree::{Plan, Ref};

/// Deepest tree the builders make and the traversal's stack holds.
pub(crate) const MAX_DEPTH: usize = 64;

/// A kd-tree over a mesh's triangles.
#[derive(Debug)]
pub struct KdTree {
    nodes: Vec<KdNode>,
    /// Leaves' triangles, copied into blocks; a triangle in several cells is in several.
    blocks: Vec<TriBlock>,
    bounds: Aabb,
    /// Cells of a lazy build, built when a ray first reaches them (`lazy`).
    lazy: Vec<lazy::LazyCell>,
    /// The builder of those cells.
    cell_build: BuildKind,
    progress: lazy::Progress,
    sah: f32,
    /// Triangle references in leaves (a triangle counts once per leaf holding it).
    #[cfg_attr(not(test), allow(dead_code))]
    references: usize,
    isa: Isa,
}

impl KdTree {
    /// Node `i`; traversal follows references the layout wrote, always in range.
    #[inline(always)]
    fn node(&self, i: usize) -> KdNode {
        debug_assert!(i < self.nodes.len());
        // SAFETY: `layout` writes only in-range child indices, and the fields are private.
        unsafe { *self.nodes.get_unchecked(i) }
    }

    /// The blocks of leaf `n`.
    #[inline(always)]
    fn leaf_blocks(&self, n: KdNode) -> &[TriBlock] {
        let first = n.first_block();
        let count = n.triangles().div_ceil(LANES);
        debug_assert!(first + count <= self.blocks.len());
        // SAFETY: as for `node`: a leaf's blocks are in range.
        unsafe { self.blocks.get_unchecked(first..first + count) }
    }

    #[cfg(test)]
    fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Triangle references in leaves: a triangle counts once per leaf holding it.
    #[cfg(test)]
    fn references(&self) -> usize {
        self.references
    }

    #[cfg(test)]
    fn set_isa(&mut self, isa: Isa) {
        self.isa = isa;
    }
}

impl Accel for KdTree {
    fn build(mesh: &TriangleMesh, ctx: &BuildCtx) -> Result<Self> {
        if mesh.len() >= events::MAX_TRIANGLES {
            return Err(Error::out_of_memory(format!(
                "a kd-tree object holds fewer than {} triangles",
                events::MAX_TRIANGLES
            )));
        }
        ctx.pool.install(|| {
            use rayon::prelude::*;
            // Zero-area triangles are never hit: they stay out of the tree.
            let tris: Vec<u32> = (0..mesh.len() as u32)
                .into_par_iter()
                .filter(|&t| !is_degenerate(&mesh.triangle(t)))
                .collect();
            let bounds = tris
                .par_iter()
                .map(|&t| mesh.triangle_bounds(t))
                .reduce(|| Aabb::EMPTY, |a, b| a.union(b));
            let mut refs = try_vec(tris.len())?;
            tris.par_iter()
                .map(|&tri| Ref {
                    tri,
                    bounds: mesh.triangle_bounds(tri),
                })
                .collect_into_vec(&mut refs);
            let build = match ctx.build {
                BuildKind::Default => BuildKind::KdExactSah,
                b @ (BuildKind::KdExactSah | BuildKind::KdBinnedSah) => b,
                other => {
                    return Err(Error::invalid_argument(format!(
                        "{} is not a kd-tree builder",
                        other.c_name()
                    )))
                }
            };
            // A lazy build's eager top is binned whatever the builder: its cells get the
            // builder asked for.
            let tree = if ctx.lazy {
                let plan = Plan {
                    lazy_max: lazy::cell_size(refs.len()),
                    clip: false,
                    parallel: true,
                };
                build_binned::build(mesh, refs, bounds, plan)?
            } else if build == BuildKind::KdExactSah {
                build_exact::build(mesh, &refs, bounds, true)?
            } else {
                let plan = Plan {
                    lazy_max: 0,
                    clip: true,
                    parallel: true,
                };
                build_binned::build(mesh, refs, bounds, plan)?
            };
            layout::lay_out(tree, bounds, mesh, build)
        })
    }

    /// kd-trees have no refit (the engine offers none): an update is a rebuild.
    fn updated(
        &self,
        mesh: &TriangleMesh,
        _fitted: Option<&TriangleMesh>,
        ctx: &BuildCtx,
    ) -> Result<Box<dyn Accel>> {
        Ok(Box::new(Self::build(mesh, ctx)?))
    }

    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }

    fn bounds(&self) -> Aabb {
        self.bounds
    }

    fn intersect(&self, mesh: &TriangleMesh, ray: &RayPre, tnear: f32, hit: &mut ObjHit) -> bool {
        traverse::closest(self, mesh, ray, tnear, hit)
    }

    fn occluded(&self, mesh: &TriangleMesh, ray: &RayPre, tnear: f32, tfar: f32) -> bool {
        traverse::any(self, mesh, ray, tnear, tfar)
    }

    fn intersect_filtered(
        &self,
        mesh: &TriangleMesh,
        ray: &RayPre,
        tnear: f32,
        hit: &mut ObjHit,
        accept: &mut Accept,
    ) -> bool {
        traverse::closest_with(self, mesh, ray, tnear, hit, &mut Filtered { accept })
    }

    fn occluded_filtered(
        &self,
        mesh: &TriangleMesh,
        ray: &RayPre,
        tnear: f32,
        tfar: f32,
        accept: &mut Accept,
    ) -> bool {
        traverse::any_with(self, mesh, ray, tnear, tfar, &mut Filtered { accept })
    }

    /// Groups of eight rays with AVX2 (`packet`), else ray by ray.
    fn intersect_packet(&self, mesh: &TriangleMesh, q: &mut PacketQuery, first: usize) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2` is only chosen when the CPU supports AVX2.
        if self.isa == Isa::Avx2 {
            unsafe { packet::closest(self, mesh, q, first) };
            return;
        }
        q.closest_each(first, |r, tnear, h| {
            traverse::closest(self, mesh, r, tnear, h)
        });
    }

    fn occluded_packet(&self, mesh: &TriangleMesh, q: &mut PacketQuery, first: usize) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        if self.isa == Isa::Avx2 {
            unsafe { packet::any(self, mesh, q, first) };
            return;
        }
        q.occluded_each(first, |r, tnear, tfar| {
            traverse::any(self, mesh, r, tnear, tfar)
        });
    }

    fn sah_cost(&self) -> f32 {
        self.sah
    }

    fn built_so_far(&self) -> (u64, u64) {
        self.progress()
    }

    fn memory_bytes(&self) -> usize {
        // Cells built so far count too.
        let cells: usize = self.lazy.iter().map(|c| c.memory_bytes()).sum();
        self.nodes.capacity() * std::mem::size_of::<KdNode>()
            + self.blocks.capacity() * std::mem::size_of::<TriBlock>()
            + cells
    }
}
