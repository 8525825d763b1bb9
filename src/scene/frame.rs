//! A committed frame: an immutable snapshot of the instances with a top-level BVH over their
//! world bounds. Rays are transformed into each instance's object space; geometry never is.
//! Frames are shared through `Arc`, so tracing a frame never waits for the next commit.

use std::sync::Arc;

use arc_swap::ArcSwap;

use super::instance_list::InstanceList;
use crate::accel::{InstanceTree, ObjHit, PacketCounters};
use crate::error::{try_vec, Result};
use crate::math::Aabb;
use crate::types::Hit;

/// The mask of rays traced without one, and of instances not given one: every bit.
pub(crate) const ALL: u32 = u32::MAX;

/// Growth of the top level's SAH cost since its last build past which a commit rebuilds it
/// rather than refitting. Tighter than an object's default (`DEFAULT_REBUILD_THRESHOLD`):
/// the top level is cheap to rebuild next to the rays a worse one slows down.
const TOP_REBUILD_THRESHOLD: f32 = 1.2;

/// A commit that moves more than one instance in this many refits the whole top level in one
/// parallel pass instead of path by path.
const PATH_REFIT_FRACTION: usize = 8;

pub struct Frame {
    number: u64,
    /// What the commit built; shared with the frames after it while nothing changes.
    pub(super) snapshot: Arc<Snapshot>,
}

/// The instances of a frame and the top level over them: what tracing reads.
pub(crate) struct Snapshot {
    pub(super) instances: InstanceList,
    /// BVH over `instances` (its primitive indices are positions in the list).
    pub(super) top: InstanceTree,
    /// Triangles the instances show (an object's count once per instance).
    triangles: u64,
    /// Where packet traversals' statistics go, when the scene asked for them.
    pub(super) packet_stats: Option<Arc<PacketCounters>>,
}

impl Frame {
    /// The frame before any commit: empty, every ray misses.
    pub fn empty() -> Self {
        Self {
            number: 0,
            snapshot: Arc::new(Snapshot {
                instances: InstanceList::empty(),
                top: InstanceTree::empty(),
                triangles: 0,
                packet_stats: None,
            }),
        }
    }

    /// Builds the top level over `instances`, which must all show something (the editor
    /// leaves out those of empty objects); fails only with `OutOfMemory`. Runs on the current
    /// rayon pool.
    pub(crate) fn new(
        number: u64,
        instances: InstanceList,
        packet_stats: Option<Arc<PacketCounters>>,
    ) -> Result<Self> {
        let mut bounds: Vec<Aabb> = try_vec(instances.len())?;
        bounds.extend(instances.iter().map(|fi| fi.world));
        debug_assert!(bounds.iter().all(|b| !b.is_empty()));
        let top = InstanceTree::build(&bounds)?;
        let triangles = instances.iter().map(|fi| fi.geom.mesh.len() as u64).sum();
        Ok(Self {
            number,
            snapshot: Arc::new(Snapshot {
                instances,
                top,
                triangles,
                packet_stats,
            }),
        })
    }

    /// Frame `number`: this one with the instances at positions `moved` (ascending) replaced,
    /// as `instances` holds them (the same count, none empty). The top level is refitted, and
    /// rebuilt only when the refit grew its SAH cost past `TOP_REBUILD_THRESHOLD` times its
    /// last build's; with few moved instances, the work follows their number. Fails only with
    /// `OutOfMemory`. Runs on the current rayon pool. `spare`: the top level of the frame
    /// before this one if nothing holds it any more, whose memory the refit reuses.
    pub(crate) fn updated(
        &self,
        number: u64,
        instances: InstanceList,
        moved: &[u32],
        spare: Option<InstanceTree>,
    ) -> Result<Self> {
        let old = &self.snapshot;
        debug_assert_eq!(instances.len(), old.instances.len());
        let bounds = |slot: u32| instances.get(slot as usize).world;
        let by_path = moved.len() * PATH_REFIT_FRACTION <= instances.len();
        let mut top = old.top.refitted(spare, by_path.then_some(moved), &bounds)?;
        if top.sah_cost() > TOP_REBUILD_THRESHOLD * top.built_cost() {
            let mut all: Vec<Aabb> = try_vec(instances.len())?;
            all.extend(instances.iter().map(|fi| fi.world));
            top = InstanceTree::build(&all)?;
        }
        let triangles = moved.iter().fold(old.triangles, |n, &p| {
            let len = |l: &InstanceList| l.get(p as usize).geom.mesh.len() as u64;
            n - len(&old.instances) + len(&instances)
        });
        Ok(Self {
            number,
            snapshot: Arc::new(Snapshot {
                instances,
                top,
                triangles,
                packet_stats: old.packet_stats.clone(),
            }),
        })
    }

    /// Frame `number`, the same as this one: a commit in which nothing changed costs one
    /// shared reference, whatever the scene's size.
    pub(crate) fn renumbered(&self, number: u64) -> Self {
        Self {
            number,
            snapshot: self.snapshot.clone(),
        }
    }

    /// Commit counter: 0 for the initial empty frame, then 1, 2, ... per `end_frame`.
    pub fn number(&self) -> u64 {
        self.number
    }

    /// Number of visible instances.
    pub fn instance_count(&self) -> usize {
        self.snapshot.instances.len()
    }

    /// Triangles the visible instances show (an object's count once per instance).
    pub fn triangle_count(&self) -> u64 {
        self.snapshot.triangles
    }

    /// Heap bytes of the frame's own parts: its instance list and top level.
    pub fn memory_bytes(&self) -> usize {
        let s = &self.snapshot;
        s.instances.memory_bytes() + s.top.memory_bytes()
    }

    /// World bounds of everything visible.
    pub fn bounds(&self) -> Aabb {
        if self.snapshot.instances.is_empty() {
            Aabb::EMPTY
        } else {
            self.snapshot.top.bounds()
        }
    }
}

impl Snapshot {
    pub(super) fn make_hit(&self, inst: usize, h: &ObjHit) -> Hit {
        let fi = self.instances.get(inst);
        let tri = fi.geom.mesh.triangle(h.prim);
        // Single precision where it is accurate (a well-shaped triangle of ordinary size),
        // double precision otherwise: the cross product of huge (1e20) or tiny (1e-25) edges
        // overflows or underflows in single precision, and slivers cancel.
        let (e1, e2) = (tri[1] - tri[0], tri[2] - tri[0]);
        let n = e1.cross(e2);
        let (l2, s2) = (
            n.length_squared(),
            e1.length_squared() * e2.length_squared(),
        );
        let n_obj = if l2.is_finite() && s2.is_finite() && l2 > 1e-30 && l2 > 1e-6 * s2 {
            n / l2.sqrt()
        } else {
            let [a, b, c] = tri.map(|p| p.as_dvec3());
            (b - a).cross(c - a).normalize_or_zero().as_vec3()
        };
        let normal = if fi.identity {
            n_obj
        } else {
            let w = fi.normal_to_world * n_obj;
            let l2 = w.length_squared();
            if l2.is_finite() && l2 > 1e-30 {
                w / l2.sqrt()
            } else {
                // A strongly uneven (accepted) scale makes the squared length of the
                // transformed normal overflow single precision.
                let m = glam::Mat3::from(fi.normal_to_world).as_dmat3();
                (m * n_obj.as_dvec3()).normalize_or_zero().as_vec3()
            }
        };
        Hit {
            t: h.t,
            u: h.u,
            v: h.v,
            normal,
            prim_id: h.prim,
            object_id: fi.object_id,
            instance_id: fi.instance_id,
        }
    }
}

/// The latest committed frame, shared between the editing thread and any number of tracing
/// threads. Loading is lock-free (`arc-swap`), so tracing never waits for a commit, and a
/// loaded frame stays alive as long as the caller holds it.
#[derive(Clone)]
pub struct FrameSource {
    slot: Arc<ArcSwap<Frame>>,
}

impl FrameSource {
    pub(crate) fn new() -> Self {
        Self {
            slot: Arc::new(ArcSwap::from_pointee(Frame::empty())),
        }
    }

    /// The latest frame; hold it to trace several calls against the same frame.
    pub fn current(&self) -> Arc<Frame> {
        self.slot.load_full()
    }

    /// Runs `f` on the latest frame without touching reference counts.
    pub fn with<R>(&self, f: impl FnOnce(&Frame) -> R) -> R {
        f(&self.slot.load())
    }

    pub(crate) fn publish(&self, frame: Frame) {
        self.slot.store(Arc::new(frame));
    }
}
