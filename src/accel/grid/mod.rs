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
use super::kernels::is_degenerate;
use super::{Accel, BuildCtx, ObjHit, PacketQuery};
use crate::error::{try_vec, Error, Result};
use crate::geometry::TriangleMesh;
use crate::math::{Aabb, RayPre, Vec3};
use crate::types::{BuildKind, GridOptions};
use build::Cells;
use resolution::Shape;

/// Cells per triangle when the object does not say (`GridOptions::cells_per_triangle`).
pub(crate) const DEFAULT_DENSITY: f32 = 2.0;

/// A uniform grid over a mesh's triangles.
pub struct Grid {
    shape: Shape,
    cells: Cells,
    /// The mesh's triangles, copied so that a cell's triangles are read without indirection.
    tris: Vec<[Vec3; 3]>,
    /// Bounds of the triangles (the grid's box is slightly larger).
    bounds: Aabb,
    options: GridOptions,
    sah: f32,
    isa: Isa,
}

impl Grid {
    /// Triangles of cell `c` (an index inside the grid).
    #[inline(always)]
    fn cell(&self, c: usize) -> &[u32] {
        debug_assert!(c + 1 < self.cells.start.len());
        // SAFETY: `c` indexes a cell, and `fill` writes starts within `items`, in order.
        unsafe {
            let a = *self.cells.start.get_unchecked(c) as usize;
            let b = *self.cells.start.get_unchecked(c + 1) as usize;
            self.cells.items.get_unchecked(a..b)
        }
    }

    #[inline(always)]
    fn triangle(&self, t: u32) -> &[Vec3; 3] {
        debug_assert!((t as usize) < self.tris.len());
        // SAFETY: cells hold indices of the mesh's triangles, which `tris` copies.
        unsafe { self.tris.get_unchecked(t as usize) }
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
        let overlap = match ctx.build {
            BuildKind::Default | BuildKind::GridBounds => false,
            BuildKind::GridOverlap => true,
            other => {
                return Err(Error::invalid_argument(format!(
                    "{} is not a grid builder",
                    other.c_name()
                )))
            }
        };
        if mesh.len() >= u32::MAX as usize {
            return Err(Error::out_of_memory(
                "a grid object holds fewer than 2^32 - 1 triangles",
            ));
        }
        ctx.pool.install(|| {
            let mut tris = try_vec(mesh.len())?;
            (0..mesh.len() as u32)
                .into_par_iter()
                .map(|t| mesh.triangle(t))
                .collect_into_vec(&mut tris);
            // Zero-area triangles are never hit: they stay out of the cells.
            let live: Vec<u32> = (0..mesh.len() as u32)
                .into_par_iter()
                .filter(|&t| !is_degenerate(&tris[t as usize]))
                .collect();
            let bounds = live
                .par_iter()
                .map(|&t| build::bounds(&tris[t as usize]))
                .reduce(|| Aabb::EMPTY, Aabb::union);
            let density = match ctx.grid.cells_per_triangle {
                d if d > 0.0 => d,
                _ => DEFAULT_DENSITY,
            };
            let shape = if live.is_empty() {
                Shape::fit(&Aabb::new(Vec3::ZERO, Vec3::ZERO), 0, 1.0)
            } else {
                Shape::fit(&bounds, live.len(), density)
            };
            let cells = build::fill(&shape, &tris, &live, overlap)?;
            // Each cell is entered by a ray through the box with probability area(cell) /
            // area(box) (reference 6.1), then pays its blocks.
            let sah = if live.is_empty() {
                0.0
            } else {
                let cell = Aabb::new(Vec3::ZERO, shape.cell).area_f64();
                (cells.cost_sum * cell / shape.bounds().area_f64()) as f32
            };
            Ok(Grid {
                shape,
                cells,
                tris,
                bounds,
                options: ctx.grid,
                sah,
                isa: Isa::detect(),
            })
        })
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

    /// Coherent grid traversal with AVX2 (`packet`), else ray by ray.
    fn intersect_packet(&self, _mesh: &TriangleMesh, q: &mut PacketQuery, first: usize) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2` is only chosen when the CPU supports AVX2.
        if self.isa == Isa::Avx2 {
            unsafe { packet::closest(self, q, first) };
            return;
        }
        q.stats.fallback_packets += 1;
        for i in first..q.len {
            if q.active(i) {
                let mut h = ObjHit::miss(q.t[i]);
                if traverse::closest(self, &q.ray(i), q.tnear[i], &mut h) {
                    q.record(i, h.t, h.u, h.v, h.prim);
                }
            }
        }
    }

    fn occluded_packet(&self, _mesh: &TriangleMesh, q: &mut PacketQuery, first: usize) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        if self.isa == Isa::Avx2 {
            unsafe { packet::any(self, q, first) };
            return;
        }
        q.stats.fallback_packets += 1;
        for i in first..q.len {
            if q.active(i) && traverse::any(self, &q.ray(i), q.tnear[i], q.t[i]) {
                q.record(i, f32::NEG_INFINITY, 0.0, 0.0, 0);
            }
        }
    }

    fn sah_cost(&self) -> f32 {
        self.sah
    }

    fn memory_bytes(&self) -> usize {
        self.cells.start.capacity() * 4
            + self.cells.items.capacity() * 4
            + self.cells.macrocells.memory_bytes()
            + self.tris.capacity() * std::mem::size_of::<[Vec3; 3]>()
    }

    /// Cells and triangle references: a grid is built whole.
    fn built_so_far(&self) -> (u64, u64) {
        (self.shape.cells() as u64, self.references() as u64)
    }
}
