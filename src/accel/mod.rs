//! Acceleration structures. Every engine implements [`Accel`]; objects hold one behind a trait
//! object, and the top level of a frame is a BVH over instances (see `scene::frame`).

pub mod bvh;
pub(crate) mod engine;
pub mod grid;
mod hit;
pub mod isa;
pub mod kdtree;
pub(crate) mod kernels;
mod packet;
mod packet_stats;
mod sah;
#[cfg(test)]
pub(crate) mod testing;
pub(crate) mod widen;

pub(crate) use bvh::InstanceTree;
pub use hit::ObjHit;
pub(crate) use hit::NO_PRIM;
pub use packet::{PacketQuery, PooledPacket, RaySet, PACKET_MAX};
pub(crate) use packet_stats::PacketCounters;
pub use packet_stats::PacketStats;
pub use sah::{SahCosts, SAH};

pub(crate) use kernels::one_ray::Accept;

use crate::error::Result;
use crate::geometry::TriangleMesh;
use crate::math::{Aabb, RayPre};

/// How and where to build: the builder in force for the object (`BuildKind::Default` already
/// resolved by the engine registry, except in engines' own tests), and the context's thread
/// pool (never the host's global one).
pub struct BuildCtx<'a> {
    pub pool: &'a rayon::ThreadPool,
    pub build: crate::types::BuildKind,
    /// Build lazily where the engine can: parts of the structure only once a ray reaches
    /// them (reference 5.2).
    pub lazy: bool,
    /// A grid's density and traversal options (other engines ignore them).
    pub grid: crate::types::GridOptions,
}

/// The internal engine interface. Engines are immutable once built: an update returns a new
/// structure, because frames still being traced keep the old one (frame pipelining).
pub trait Accel: Send + Sync {
    /// Builds the structure over all triangles of `mesh`; fails only with `OutOfMemory`.
    fn build(mesh: &TriangleMesh, ctx: &BuildCtx) -> Result<Self>
    where
        Self: Sized;

    /// A structure for `mesh`, which has the connectivity this one was built for and moved
    /// vertices (refit for a BVH); fails only with `OutOfMemory`, leaving `self` as it was.
    /// `fitted`, when known, holds the vertices `self` fits now: an engine may then update
    /// only what lies around the vertices that moved.
    fn updated(
        &self,
        mesh: &TriangleMesh,
        fitted: Option<&TriangleMesh>,
        ctx: &BuildCtx,
    ) -> Result<Box<dyn Accel>>;

    /// Turns `spare`, an older version of this structure that no frame uses any more, into
    /// what `updated` would return, in its own memory: double buffering, so a refit copies and
    /// allocates nothing. False (and `spare` unusable) when it cannot: another engine, or
    /// another topology; the caller then uses `updated`. `fitted`: the vertices `spare`
    /// fits now, as for `updated`.
    fn refit_into(
        &self,
        _spare: &mut dyn Accel,
        _mesh: &TriangleMesh,
        _fitted: Option<&TriangleMesh>,
        _ctx: &BuildCtx,
    ) -> bool {
        false
    }

    /// Rebuilds this structure, an older version that no frame uses any more, over `mesh`
    /// in its own memory (for engines whose updates are rebuilds: frame-to-frame rebuilds
    /// then allocate nothing). False when the engine cannot, and `self` is as it was; on an
    /// error `self` is unusable (the caller drops it).
    fn rebuild_in_place(&mut self, _mesh: &TriangleMesh, _ctx: &BuildCtx) -> Result<bool> {
        Ok(false)
    }

    /// For `refit_into`: the concrete structure behind a spare.
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any;

    /// Bounds of everything the structure holds (empty for an empty mesh).
    fn bounds(&self) -> Aabb;

    /// Closest hit with `tnear < t < hit.t`; updates `hit` and returns true when one is found.
    fn intersect(&self, mesh: &TriangleMesh, ray: &RayPre, tnear: f32, hit: &mut ObjHit) -> bool;

    /// Whether anything lies in `(tnear, tfar)`; stops at the first hit.
    fn occluded(&self, mesh: &TriangleMesh, ray: &RayPre, tnear: f32, tfar: f32) -> bool;

    /// `intersect` through a hit filter: each candidate hit the plain test would take goes to
    /// `accept` first, and a rejected one is as if its triangle were absent. A candidate may
    /// be offered more than once (a triangle in several leaves or cells).
    fn intersect_filtered(
        &self,
        mesh: &TriangleMesh,
        ray: &RayPre,
        tnear: f32,
        hit: &mut ObjHit,
        accept: &mut Accept,
    ) -> bool;

    /// `occluded` through a hit filter: true once `accept` takes a candidate.
    fn occluded_filtered(
        &self,
        mesh: &TriangleMesh,
        ray: &RayPre,
        tnear: f32,
        tfar: f32,
        accept: &mut Accept,
    ) -> bool;

    /// Closest hits for the packet's rays `first..len` (rays with `t = -inf` are inactive).
    fn intersect_packet(&self, mesh: &TriangleMesh, q: &mut PacketQuery, first: usize);

    /// Occlusion for the packet's rays `first..len`: an occluded ray gets `t = -inf` and a
    /// `prim` other than `NO_PRIM`.
    fn occluded_packet(&self, mesh: &TriangleMesh, q: &mut PacketQuery, first: usize);

    /// SAH cost under the shared cost model ([`SAH`]), comparable across engines.
    fn sah_cost(&self) -> f32;

    /// Heap bytes held by the structure (not counting the mesh).
    fn memory_bytes(&self) -> usize;

    /// Nodes and triangle references (a triangle counts once per leaf holding it) built so
    /// far: a lazy build grows them as rays reach new parts, an eager one has them all.
    fn built_so_far(&self) -> (u64, u64);
}
