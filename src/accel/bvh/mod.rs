//! The BVH engine: a binary BVH built with one of four builders (sweep SAH, binned SAH,
//! spatial median, Morton), refitted for deformations.

mod build_binned;
mod build_median;
mod build_morton;
mod build_sweep;
mod built;
mod instances;
mod node;
#[cfg(target_arch = "x86_64")]
mod packet;
mod radix;
mod refit;
mod topdown;
pub(crate) mod traverse;
pub(crate) mod traverse_wide;
pub(crate) mod wide;

pub use built::Built;
#[cfg(test)]
use built::MAX_LEAF;
pub(crate) use instances::InstanceTree;

use crate::accel::isa::Isa;
use crate::error::{try_vec, Result};
use crate::types::BuildKind;
use wide::WideBvh;

/// Builds a BVH over primitive bounds with the chosen builder (`Default` is binned SAH). Runs
/// on the current rayon pool.
pub fn build_with(kind: BuildKind, prim_bounds: &[Aabb]) -> Result<Built> {
    match kind {
        BuildKind::Default | BuildKind::BinnedSah => build_binned::build(prim_bounds, &SAH),
        BuildKind::SweepSah => build_sweep::build(prim_bounds, &SAH),
        BuildKind::SpatialMedian => build_median::build(prim_bounds),
        BuildKind::Morton => build_morton::build(prim_bounds),
        // The engine registry refuses other engines' builders before a build starts.
        BuildKind::KdExactSah
        | BuildKind::KdBinnedSah
        | BuildKind::GridBounds
        | BuildKind::GridOverlap => Err(crate::error::Error::invalid_argument(format!(
            "{} is not a BVH builder",
            kind.c_name()
        ))),
    }
}
pub use node::Node;

use super::{Accel, Accept, BuildCtx, ObjHit, PacketQuery, SAH};
use crate::geometry::TriangleMesh;
use crate::math::{Aabb, RayPre};

/// A BVH: the binary tree (built, refitted, traversed by packets and by the top level) and,
/// for triangle meshes, its 8-wide collapse for single rays.
#[derive(Clone, Debug)]
pub struct Bvh {
    /// The binary tree. A refit of a mesh's tree refits only the wide tree, so read the boxes
    /// through `node_bounds` (they are current there); the topology never changes.
    pub(crate) nodes: Vec<Node>,
    /// Primitive indices in leaf order; leaves reference ranges of this array.
    pub prims: Vec<u32>,
    pub wide: WideBvh,
    /// Box-test instruction set for single rays, detected once.
    isa: Isa,
    /// Identifies the build this tree comes from; refits keep it (see `refit_into`).
    pub(crate) topology: u64,
}

/// Source of `Bvh::topology`.
static NEXT_TOPOLOGY: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

impl Bvh {
    /// A binary BVH without the wide collapse (the top level over instances).
    pub fn from_built(b: Built) -> Self {
        debug_assert!(
            b.depth() <= built::MAX_DEPTH,
            "the traversal stacks assume it"
        );
        Self {
            nodes: b.nodes,
            prims: b.prims,
            wide: WideBvh::default(),
            isa: Isa::detect(),
            topology: NEXT_TOPOLOGY.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
        }
    }

    /// A BVH over `mesh`'s triangles, with the wide collapse for single rays.
    pub fn for_mesh(b: Built, mesh: &TriangleMesh) -> Result<Self> {
        let wide = WideBvh::collapse(&b.nodes, &b.prims, mesh)?;
        Ok(Self {
            wide,
            ..Self::from_built(b)
        })
    }

    /// Forces the single-ray box-test instruction set (it must be supported; for tests).
    #[cfg(test)]
    pub fn set_isa(&mut self, isa: Isa) {
        assert!(Isa::all_supported().contains(&isa));
        self.isa = isa;
    }

    pub fn is_empty(&self) -> bool {
        self.prims.is_empty()
    }

    /// SAH cost of the tree under the shared model (sum over nodes of area relative to the
    /// root times node cost).
    pub fn sah_cost(&self) -> f32 {
        // Areas in double precision: boxes of huge objects overflow single precision.
        let area = |i: usize| self.node_bounds(i).area_f64();
        if self.is_empty() {
            return 0.0;
        }
        let root = area(0);
        if !(root > 0.0 && root.is_finite()) {
            return 0.0;
        }
        self.nodes
            .iter()
            .enumerate()
            .map(|(i, n)| {
                let a = (area(i) / root) as f32;
                if n.is_leaf() {
                    SAH.leaf(a, n.count() as usize)
                } else {
                    SAH.inner(a)
                }
            })
            .sum()
    }

    /// The current box of binary node `i` (see `nodes`).
    pub fn node_bounds(&self, i: usize) -> Aabb {
        self.wide.binary_bounds(&self.nodes, i)
    }

    /// Depth of the deepest leaf (root = 1).
    #[cfg(test)]
    pub fn depth(&self) -> usize {
        fn rec(nodes: &[Node], i: usize) -> usize {
            let n = &nodes[i];
            if n.is_leaf() {
                1
            } else {
                1 + rec(nodes, n.offset as usize).max(rec(nodes, n.offset as usize + 1))
            }
        }
        rec(&self.nodes, 0)
    }
}

impl Accel for Bvh {
    fn build(mesh: &TriangleMesh, ctx: &BuildCtx) -> Result<Self> {
        ctx.pool.install(|| {
            use rayon::prelude::*;
            let mut bounds: Vec<Aabb> = try_vec(mesh.len())?;
            (0..mesh.len() as u32)
                .into_par_iter()
                .with_min_len(4096)
                .map(|p| mesh.triangle_bounds(p))
                .collect_into_vec(&mut bounds);
            Self::for_mesh(build_with(ctx.build, &bounds)?, mesh)
        })
    }

    fn updated(
        &self,
        mesh: &TriangleMesh,
        fitted: Option<&TriangleMesh>,
        ctx: &BuildCtx,
    ) -> Result<Box<dyn Accel>> {
        let mut b = self.try_clone()?;
        ctx.pool.install(|| b.refit_from(mesh, fitted))?;
        Ok(Box::new(b))
    }

    /// A spare refitted from the same build has this tree's topology exactly, and a refit
    /// rewrites every box and every triangle block from the mesh: nothing to copy.
    fn refit_into(
        &self,
        spare: &mut dyn Accel,
        mesh: &TriangleMesh,
        fitted: Option<&TriangleMesh>,
        ctx: &BuildCtx,
    ) -> bool {
        let Some(s) = spare.as_any_mut().downcast_mut::<Bvh>() else {
            return false;
        };
        if s.topology != self.topology {
            return false;
        }
        // A failed allocation for the partial refit's marks leaves `s` unusable.
        ctx.pool.install(|| s.refit_from(mesh, fitted)).is_ok()
    }

    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }

    fn bounds(&self) -> Aabb {
        if self.is_empty() {
            Aabb::EMPTY
        } else {
            self.node_bounds(0)
        }
    }

    fn intersect(&self, _mesh: &TriangleMesh, ray: &RayPre, tnear: f32, hit: &mut ObjHit) -> bool {
        traverse_wide::closest(self.isa, &self.wide, ray, tnear, hit)
    }

    fn occluded(&self, _mesh: &TriangleMesh, ray: &RayPre, tnear: f32, tfar: f32) -> bool {
        traverse_wide::any(self.isa, &self.wide, ray, tnear, tfar)
    }

    fn intersect_filtered(
        &self,
        _mesh: &TriangleMesh,
        ray: &RayPre,
        tnear: f32,
        hit: &mut ObjHit,
        accept: &mut Accept,
    ) -> bool {
        traverse_wide::closest_filtered(&self.wide, ray, tnear, hit, accept)
    }

    fn occluded_filtered(
        &self,
        _mesh: &TriangleMesh,
        ray: &RayPre,
        tnear: f32,
        tfar: f32,
        accept: &mut Accept,
    ) -> bool {
        traverse_wide::any_filtered(&self.wide, ray, tnear, tfar, accept)
    }

    /// DynBVH over the wide tree with AVX2 (`packet`); ray by ray through the wide
    /// tree without AVX2 or when the packet's rays are too incoherent.
    fn intersect_packet(&self, _mesh: &TriangleMesh, q: &mut PacketQuery, first: usize) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2` is only chosen when the CPU supports AVX2.
        if self.isa == Isa::Avx2 {
            unsafe { packet::closest(&self.wide, q, first) };
            return;
        }
        q.stats.fallback_packets += 1;
        for i in first..q.len {
            if q.active(i) {
                let mut h = ObjHit::miss(q.t[i]);
                if traverse_wide::closest(self.isa, &self.wide, &q.ray(i), q.tnear[i], &mut h) {
                    q.record(i, h.t, h.u, h.v, h.prim);
                }
            }
        }
    }

    fn occluded_packet(&self, _mesh: &TriangleMesh, q: &mut PacketQuery, first: usize) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        if self.isa == Isa::Avx2 {
            unsafe { packet::any(&self.wide, q, first) };
            return;
        }
        q.stats.fallback_packets += 1;
        for i in first..q.len {
            if q.active(i)
                && traverse_wide::any(self.isa, &self.wide, &q.ray(i), q.tnear[i], q.t[i])
            {
                q.record(i, f32::NEG_INFINITY, 0.0, 0.0, 0);
            }
        }
    }

    fn sah_cost(&self) -> f32 {
        Bvh::sah_cost(self)
    }

    fn built_so_far(&self) -> (u64, u64) {
        (self.nodes.len() as u64, self.prims.len() as u64)
    }

    fn memory_bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<Node>()
            + self.prims.capacity() * 4
            + self.wide.memory_bytes()
    }
}

#[cfg(test)]
mod tests;
