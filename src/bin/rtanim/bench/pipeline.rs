//! What the frame loop asks of an engine: apply a frame's edits, commit, and trace ray arrays
//! single-threaded on the calling thread (per-core rates, as in bench/embree_vs_rtanim.c).
//! Every trace call writes engine-neutral `HitRec`s, so its marshalling is inside the timing
//! for every engine alike.

use rtanim::Ray;

use super::rays::{HitRec, Tiles};
use super::scenario::Edit;

pub enum PipeError {
    /// The engine refused the configuration (an unsupported engine, builder or update).
    Unsupported(String),
    /// Anything else: a real failure, reported as such.
    Failed(String),
}

impl std::fmt::Display for PipeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PipeError::Unsupported(m) => write!(f, "unsupported: {m}"),
            PipeError::Failed(m) => write!(f, "failed: {m}"),
        }
    }
}

/// Primary-ray tile orders: 8x8 for rtanim's 64-ray packets, 4x4 for Embree's 16-wide ones.
pub struct TileSet {
    pub t8: Tiles,
    #[cfg_attr(not(feature = "embree"), allow(dead_code))]
    pub t4: Tiles,
}

/// Summed over the live objects.
#[derive(Clone, Copy, Default)]
pub struct StructStats {
    pub sah: f64,
    pub memory_bytes: u64,
}

pub trait Pipeline {
    /// Engine, builder and update labels of the table row.
    fn labels(&self) -> (String, String, String);
    fn apply(&mut self, edits: &[Edit]) -> Result<(), PipeError>;
    fn commit(&mut self) -> Result<(), PipeError>;
    /// Closest hits, one ray at a time.
    fn intersect(&mut self, rays: &[Ray], out: &mut [HitRec]);
    /// Closest hits of the primary rays in packets of the engine's tile size.
    fn intersect_tiles(&mut self, rays: &[Ray], tiles: &TileSet, out: &mut [HitRec]);
    fn occluded(&mut self, rays: &[Ray], out: &mut [bool]);
    /// World-space normals for the secondary rays, where the trace calls leave them out
    /// (untimed).
    fn finish_normals(&self, _hits: &mut [HitRec]) {}
    /// SAH cost and memory of the structures; `None` where the engine does not tell.
    fn stats(&self) -> Option<StructStats>;
}
