//! The uniform grid engine (reference 7): cells of equal size over the object's bounds, each
//! listing the triangles it holds, rebuilt from scratch whenever the object changes, in time
//! linear in the triangles, and walked cell by cell (3D-DDA) front to back.

mod build;
mod macrocells;
mod overlap;
#[cfg(target_arch = "x86_64")]
mod packet;
mod resolution;
#[cfg(test)]
mod tests;
mod traverse;

use rayon::prelude::*;

use super::isa::Isa;
use super::kernels::one_ray::Filtered;
use super::{Accel, Accept, BuildCtx, ObjHit, PacketQuery};
use crate::error::{Error, Result};
use crate::geometry::TriangleMesh;
use crate::math::{Aabb, RayPre, Vec3};
use crate::types::{BuildKind, GridOptions};
use build::{Cells, Scratch};
use resolution::Shape;

/// Cells per triangle when the object does not say (`GridOptions::cells_per_triangle`).
pub(crate) const DEFAULT_DENSITY: f32 = 2.0;

/// A uniform grid over a mesh's triangles.
pub struct Grid {
    shape: Shape,
    cells: Cells,
    /// The mesh's triangles, copied so that a cell's triangles are read without indirection.
    tris: Vec<[Vec3; 3]>,
    /// The build's other buffers, kept for the next rebuild's reuse.
    scratch: Scratch,
    /// Bounds of the triangles (the grid's box is slightly larger).
    bounds: Aabb,
    options: GridOptions,
    sah: f32,
    isa: Isa,
}

impl Grid {
    /// The builder `ctx` asks for: whether triangles go in by overlap (else by bounds).
    fn insertion(ctx: &BuildCtx) -> Result<bool> {
        match ctx.build {
            BuildKind::Default | BuildKind::GridBounds => Ok(false),
            BuildKind::GridOverlap => Ok(true),
            other => Err(Error::invalid_argument(format!(
                "{} is not a grid builder",
                other.c_name()
            ))),
        }
    }

    /// Builds over `mesh` on the current pool, in the memory of `tris` and `scratch` (an
    /// older grid's, or empty).
    fn build_reusing(
        mesh: &TriangleMesh,
        ctx: &BuildCtx,
        overlap: bool,
        mut tris: Vec<[Vec3; 3]>,
        scratch: Scratch,
    ) -> Result<Self> {
        // The grid spans the vertices (a pass over fewer, contiguous points): the fill then
        // needs no pass of its own over the triangles before it can place them.
        let span = mesh
            .vertices
            .par_chunks(4096)
            .map(Aabb::from_points)
            .reduce(|| Aabb::EMPTY, Aabb::union);
        let density = match ctx.grid.cells_per_triangle {
            d if d > 0.0 => d,
            _ => DEFAULT_DENSITY,
        };
        let shape = if span.is_empty() {
            Shape::fit(&Aabb::new(Vec3::ZERO, Vec3::ZERO), 0, 1.0)
        } else {
            Shape::fit(&span, mesh.len(), density)
        };
        let (cells, scratch, bounds) = build::fill(&shape, mesh, &mut tris, overlap, scratch)?;
        // Each cell is entered by a ray through the box with probability area(cell) /
        // area(box) (reference 6.1), then pays its blocks.
        let sah = if bounds.is_empty() {
            0.0
        } else {
            let cell = Aabb::new(Vec3::ZERO, shape.cell).area_f64();
            (cells.cost_sum * cell / shape.bounds().area_f64()) as f32
        };
        Ok(Grid {
            shape,
            cells,
            tris,
            scratch,
            bounds,
            options: ctx.grid,
            sah,
            isa: Isa::detect(),
        })
    }

    /// Triangles of cell `c` (an index inside the grid).
    #[inline(always)]
    fn cell(&self, c: usize) -> &[u32] {
        debug_assert!(c < self.cells.runs.len());
        // SAFETY: `c` indexes a cell, and `fill` gives every cell with triangles a run
        // inside `items` (the others have count 0).
        unsafe {
            let r = *self.cells.runs.get_unchecked(c);
            let a = if r.count == 0 { 0 } else { r.start as usize };
            self.cells.items.get_unchecked(a..a + r.count as usize)
        }
    }

    /// Triangle references in cells (a triangle counts once per cell holding it).
    fn references(&self) -> usize {
        self.cells.items.len()
    }

    #[cfg(test)]
    fn dims(&self) -> [u32; 3] {
        self.shape.dims
    }
}

impl Accel for Grid {
    fn build(mesh: &TriangleMesh, ctx: &BuildCtx) -> Result<Self> {
        let overlap = Self::insertion(ctx)?;
        if mesh.len() >= u32::MAX as usize {
            return Err(Error::out_of_memory(
                "a grid object holds fewer than 2^32 - 1 triangles",
            ));
        }
        ctx.pool
            .install(|| Self::build_reusing(mesh, ctx, overlap, Vec::new(), Scratch::default()))
    }

    /// A rebuild in the memory of this (older, unused) grid: nothing allocated once the
    /// sizes have settled, frame to frame.
    fn rebuild_in_place(&mut self, mesh: &TriangleMesh, ctx: &BuildCtx) -> Result<bool> {
        let overlap = Self::insertion(ctx)?;
        if mesh.len() >= u32::MAX as usize {
            return Ok(false);
        }
        let mut scratch = std::mem::take(&mut self.scratch);
        scratch.runs = std::mem::take(&mut self.cells.runs);
        scratch.items = std::mem::take(&mut self.cells.items);
        scratch.full = std::mem::take(&mut self.cells.macrocells.full);
        let tris = std::mem::take(&mut self.tris);
        *self = ctx
            .pool
            .install(|| Self::build_reusing(mesh, ctx, overlap, tris, scratch))?;
        Ok(true)
    }

    /// Grids have no refit (the engine offers none): an update is a rebuild.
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

    fn intersect(&self, _mesh: &TriangleMesh, ray: &RayPre, tnear: f32, hit: &mut ObjHit) -> bool {
        traverse::closest(self, ray, tnear, hit)
    }

    fn occluded(&self, _mesh: &TriangleMesh, ray: &RayPre, tnear: f32, tfar: f32) -> bool {
        traverse::any(self, ray, tnear, tfar)
    }

    fn intersect_filtered(
        &self,
        _mesh: &TriangleMesh,
        ray: &RayPre,
        tnear: f32,
        hit: &mut ObjHit,
        accept: &mut Accept,
    ) -> bool {
        traverse::closest_with(self, ray, tnear, hit, &mut Filtered { accept })
    }

    fn occluded_filtered(
        &self,
        _mesh: &TriangleMesh,
        ray: &RayPre,
        tnear: f32,
        tfar: f32,
        accept: &mut Accept,
    ) -> bool {
        traverse::any_with(self, ray, tnear, tfar, &mut Filtered { accept })
    }

    /// Coherent grid traversal with AVX2 (`packet`), else ray by ray.
    fn intersect_packet(&self, _mesh: &TriangleMesh, q: &mut PacketQuery, first: usize) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2` is only chosen when the CPU supports AVX2.
        if self.isa == Isa::Avx2 {
            unsafe { packet::closest(self, q, first) };
            return;
        }
        q.closest_each(first, |r, tnear, h| traverse::closest(self, r, tnear, h));
    }

    fn occluded_packet(&self, _mesh: &TriangleMesh, q: &mut PacketQuery, first: usize) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        if self.isa == Isa::Avx2 {
            unsafe { packet::any(self, q, first) };
            return;
        }
        q.occluded_each(first, |r, tnear, tfar| traverse::any(self, r, tnear, tfar));
    }

    fn sah_cost(&self) -> f32 {
        self.sah
    }

    fn memory_bytes(&self) -> usize {
        self.cells.runs.capacity() * std::mem::size_of::<build::Run>()
            + self.cells.items.capacity() * 4
            + self.cells.macrocells.memory_bytes()
            + self.tris.capacity() * std::mem::size_of::<[Vec3; 3]>()
            + self.scratch.memory_bytes()
    }

    /// Cells and triangle references: a grid is built whole.
    fn built_so_far(&self) -> (u64, u64) {
        (self.shape.cells() as u64, self.references() as u64)
    }
}
