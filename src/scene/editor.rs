//! The editing side of a scene: the open object, the matrix stack, objects and instances as
//! last edited. `end_frame` turns the edits into a new immutable [`Frame`] and publishes it.
//! Every call validates before it changes anything, so a failed call leaves the open object,
//! the edits and the committed frame exactly as they were.

use std::sync::Arc;
use std::time::Instant;

use glam::{Affine3A, Vec3};
use rayon::prelude::*;

use super::filter::HitFilter;
use super::frame::{Frame, FrameSource, Snapshot, ALL};
use super::frame_instance::FrameInstance;
use super::instance_list::InstanceList;
use super::matrix_stack::{check_matrix, MatrixStack};
use super::object::{NewVersion, ObjectGeom, ObjectSlot};
use crate::accel::engine::{engine, Engine};
use crate::accel::{BuildCtx, PacketCounters, PacketStats};
use crate::error::{try_push, try_vec, Error, Result};
use crate::fault;
use crate::geometry::TriangleMesh;
use crate::types::{
    AccelKind, BuildKind, GridOptions, InstanceId, Motion, ObjectId, UpdateKind, INVALID_ID,
};

/// Most threads a context may own; more would only exhaust the process.
pub const MAX_BUILD_THREADS: u32 = 1024;

/// What `object_stats` reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectStats {
    /// The engine in force (what `AccelKind::Auto` chose).
    pub accel: AccelKind,
    /// The builder in force (`BuildKind::Default` resolved for the engine).
    pub build: BuildKind,
    /// The update in force (`UpdateKind::Default` resolved from the motion; `Default` for
    /// a static object, which is never updated).
    pub update: UpdateKind,
    pub triangles: usize,
    /// Time of the last build or update of the structure, in milliseconds.
    pub last_update_ms: f64,
    pub sah_cost: f32,
    pub sah_cost_at_build: f32,
    /// Heap bytes of the structure and the mesh.
    pub memory_bytes: u64,
    /// Background (asynchronous) rebuilds of the object that failed; it kept its tree each time.
    pub background_failures: u64,
    /// Whether the object is built lazily (`Scene::set_lazy_build`).
    pub lazy: bool,
    /// Nodes and triangle references (a triangle counts once per leaf holding it) built so
    /// far: for a lazy build, what rays have reached in the frames traced up to now.
    pub nodes_built: u64,
    pub triangle_refs_built: u64,
}

/// What the last `end_frame` did (`Scene::frame_stats`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameStats {
    /// The frame's number (0 before the first commit).
    pub frame: u64,
    /// Milliseconds: updating objects (refits, rebuilds), collecting the instances and
    /// building the top level, and the whole commit.
    pub update_ms: f64,
    pub top_level_ms: f64,
    pub commit_ms: f64,
    /// Live objects, and what the commit did with them: first built since the last commit
    /// (`end_object`), rebuilt, refitted, given a finished background rebuild, or left alone.
    pub objects: u32,
    pub built: u32,
    pub rebuilt: u32,
    pub refitted: u32,
    pub swapped: u32,
    pub unchanged: u32,
    /// Instances in the frame (those of empty objects left out) and the triangles they show.
    pub instances: u64,
    pub triangles: u64,
    /// Heap bytes of every object's structure and mesh, and of the frame's top level.
    pub memory_bytes: u64,
}

struct InstanceSlot {
    object: ObjectId,
    transform: Affine3A,
    /// Rays whose mask shares no bit with it skip the instance (`set_instance_mask`).
    mask: u32,
    /// Its position in the last committed frame's instance list (`INVALID_ID` when not there:
    /// new since, or an instance of an empty object).
    frame_pos: u32,
    /// Edited since the last commit (listed in `Scene::dirty_instances`).
    dirty: bool,
}

struct OpenObject {
    id: ObjectId,
    /// The engine `begin_object`'s kind resolved to.
    engine: &'static Engine,
    motion: Motion,
    build: BuildKind,
    lazy: bool,
    grid: GridOptions,
    filter: Option<Arc<dyn HitFilter>>,
    vertices: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
}

/// A scene under construction, with the frames committed from it. Editing needs `&mut self`;
/// tracing goes through [`Scene::frames`], which any number of threads may use meanwhile.
pub struct Scene {
    pool: rayon::ThreadPool,
    /// One thread for asynchronous rebuilds, started on first use, so that they never take
    /// threads from the work of a frame.
    background: Option<Arc<rayon::ThreadPool>>,
    objects: Vec<Option<ObjectSlot>>,
    instances: Vec<Option<InstanceSlot>>,
    open: Option<OpenObject>,
    matrices: MatrixStack,
    frames: FrameSource,
    committed: u64,
    /// Packet traversal statistics, when asked for (`set_packet_stats`): frames committed
    /// while they are on sum into them.
    packet_stats: Option<Arc<PacketCounters>>,
    /// What the last commit had to report though it succeeded (a failed background rebuild).
    commit_warning: Option<String>,
    /// What the last commit did.
    stats: FrameStats,
    /// Objects built (`end_object`) since the last commit, for `FrameStats::built`.
    built_since_commit: u32,
    /// An edit since the last commit may change the next frame (a conservative flag, set by
    /// every call that could, failed ones included): without one, a commit republishes the
    /// last frame's snapshot (commit cost proportional to change, reference 4).
    changed: bool,
    /// Instances edited since the last commit (transform, mask, object): a commit updates
    /// only these, and the instances of objects with a new version, in the last frame.
    dirty_instances: Vec<InstanceId>,
    /// The next commit must build its frame from scratch: instances were added or removed,
    /// or something every instance of an object carries changed (its filter).
    restructure: bool,
    /// The snapshot of the frame before the current one: once no tracer holds it, the next
    /// commit refits its top level in place (`Frame::updated`) instead of copying one.
    spare: Option<Arc<Snapshot>>,
}

fn check_finite(xyz: &[[f32; 3]], what: &str) -> Result<()> {
    match xyz.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
        Some(i) => Err(Error::invalid_argument(format!(
            "{what} {i} has a NaN or infinite coordinate"
        ))),
        None => Ok(()),
    }
}

/// Finite vertices and indices in range, as `push_triangles` and `replace_triangles` need.
fn check_mesh(vertices: &[[f32; 3]], indices: &[[u32; 3]]) -> Result<()> {
    check_finite(vertices, "vertex")?;
    if let Some(t) = indices
        .iter()
        .position(|t| t.iter().any(|&i| i as usize >= vertices.len()))
    {
        return Err(Error::invalid_argument(format!(
            "triangle {t} has index {:?}, out of range for {} vertices",
            indices[t],
            vertices.len()
        )));
    }
    if vertices.len() >= INVALID_ID as usize || indices.len() >= INVALID_ID as usize {
        return Err(Error::invalid_argument(
            "a mesh holds at most 2^32 - 2 vertices and triangles",
        ));
    }
    Ok(())
}

impl Scene {
    /// A scene whose builds run on a pool of `build_threads` threads (0: one per core).
    pub fn new(build_threads: u32) -> Result<Self> {
        if build_threads > MAX_BUILD_THREADS {
            return Err(Error::invalid_argument(format!(
                "build_threads = {build_threads} exceeds the limit of {MAX_BUILD_THREADS}"
            )));
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(build_threads as usize)
            .thread_name(|i| format!("rtanim-build-{i}"))
            .build()
            .map_err(|e| {
                Error::out_of_memory(format!("cannot start the build thread pool: {e}"))
            })?;
        Ok(Self {
            pool,
            background: None,
            objects: Vec::new(),
            instances: Vec::new(),
            open: None,
            matrices: MatrixStack::default(),
            frames: FrameSource::new(),
            committed: 0,
            packet_stats: None,
            commit_warning: None,
            changed: true,
            stats: FrameStats::default(),
            built_since_commit: 0,
            dirty_instances: Vec::new(),
            restructure: true,
            spare: None,
        })
    }

    /// The committed frames, for tracing from any thread.
    pub fn frames(&self) -> &FrameSource {
        &self.frames
    }

    /// The last committed frame.
    pub fn frame(&self) -> Arc<Frame> {
        self.frames.current()
    }

    /// Turns the counting of packet traversal decisions (the reference's Table 2) on or off
    /// for the frames committed from now on. Off by default: then tracing threads write
    /// nothing shared.
    pub fn set_packet_stats(&mut self, on: bool) {
        self.changed = true;
        self.restructure = true;
        self.packet_stats = on.then(|| self.packet_stats.take().unwrap_or_default());
    }

    /// The packet statistics summed since the previous call (zero when they are off),
    /// resetting them.
    pub fn take_packet_stats(&self) -> PacketStats {
        self.packet_stats
            .as_ref()
            .map_or_else(PacketStats::default, |c| c.take())
    }

    /// What the last successful `end_frame` had to report though it succeeded: a background
    /// rebuild that failed (the object went on refitting its previous tree). `None` otherwise.
    pub fn commit_warning(&self) -> Option<&str> {
        self.commit_warning.as_deref()
    }

    pub fn build_threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    fn object(&self, id: ObjectId) -> Result<&ObjectSlot> {
        if self.open.as_ref().is_some_and(|o| o.id == id) {
            return Err(Error::invalid_operation(format!(
                "object {id} is still open (call end_object first)"
            )));
        }
        match self.objects.get(id as usize) {
            Some(Some(o)) => Ok(o),
            Some(None) => Err(Error::unknown_id(format!("object {id} was deleted"))),
            None => Err(Error::unknown_id(format!("no object with id {id}"))),
        }
    }

    fn instance_mut(&mut self, id: InstanceId) -> Result<&mut InstanceSlot> {
        match self.instances.get_mut(id as usize) {
            Some(Some(i)) => Ok(i),
            Some(None) => Err(Error::unknown_id(format!("instance {id} was removed"))),
            None => Err(Error::unknown_id(format!("no instance with id {id}"))),
        }
    }

    // ----- objects -------------------------------------------------------------------------

    /// Opens a new object; its id is returned now, it becomes usable after `end_object`.
    pub fn begin_object(&mut self, kind: AccelKind, motion: Motion) -> Result<ObjectId> {
        if let Some(o) = &self.open {
            return Err(Error::invalid_operation(format!(
                "object {} is already open (nested begin_object)",
                o.id
            )));
        }
        let engine = engine(kind)?;
        let id = self.objects.len();
        if id >= INVALID_ID as usize {
            return Err(Error::out_of_memory("object ids are exhausted"));
        }
        self.open = Some(OpenObject {
            id: id as ObjectId,
            engine,
            motion,
            build: BuildKind::Default,
            lazy: false,
            grid: GridOptions::default(),
            filter: None,
            vertices: Vec::new(),
            triangles: Vec::new(),
        });
        Ok(id as ObjectId)
    }

    /// Appends triangles to the open object; `indices` refer to this call's `vertices`.
    pub fn push_triangles(&mut self, vertices: &[[f32; 3]], indices: &[[u32; 3]]) -> Result<()> {
        let Some(open) = self.open.as_mut() else {
            return Err(Error::invalid_operation(
                "push_triangles outside begin_object/end_object",
            ));
        };
        check_mesh(vertices, indices)?;
        let base = open.vertices.len();
        if base + vertices.len() > INVALID_ID as usize
            || open.triangles.len() + indices.len() >= INVALID_ID as usize
        {
            return Err(Error::invalid_argument(
                "object would exceed 2^32 - 1 vertices or triangles",
            ));
        }
        open.vertices.try_reserve(vertices.len())?;
        open.triangles.try_reserve(indices.len())?;
        open.vertices
            .extend(vertices.iter().map(|&v| Vec3::from(v)));
        let b = base as u32;
        open.triangles
            .extend(indices.iter().map(|t| [t[0] + b, t[1] + b, t[2] + b]));
        Ok(())
    }

    /// Closes the open object and builds its acceleration structure. On failure (out of
    /// memory) the object stays open with all its triangles.
    pub fn end_object(&mut self) -> Result<ObjectId> {
        let Some(open) = self.open.as_mut() else {
            return Err(Error::invalid_operation("end_object without begin_object"));
        };
        let engine = open.engine;
        self.objects.try_reserve(1)?;
        let start = std::time::Instant::now();
        // The vertices and triangles move into the mesh (no copy, and the `Arc` is a small
        // fixed block), and back into the open object if the build fails.
        let triangles = Arc::new(std::mem::take(&mut open.triangles));
        let mesh = TriangleMesh::new(std::mem::take(&mut open.vertices), triangles);
        let ctx = BuildCtx {
            pool: &self.pool,
            build: engine.build_in_force(open.motion, open.build),
            lazy: open.lazy,
            grid: open.grid,
        };
        // A build that panics fails like one out of memory: the triangles go back either way.
        let built = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            fault::reach("end_object:build")?;
            let accel = engine.build(&mesh, &ctx)?;
            fault::reach("end_object:store")?;
            Ok(accel)
        }))
        .unwrap_or_else(|p| Err(Error::from_panic("the object's build", p)));
        let accel = match built {
            Ok(a) => a,
            Err(e) => {
                open.vertices = mesh.vertices;
                // The failed build kept no reference.
                open.triangles = Arc::into_inner(mesh.triangles).unwrap_or_default();
                return Err(e);
            }
        };
        let ms = start.elapsed().as_secs_f64() * 1e3;
        let open = self.open.take().expect("checked above");
        debug_assert_eq!(open.id as usize, self.objects.len());
        let geom = ObjectGeom::new(mesh, accel);
        let mut slot = ObjectSlot::new(engine, open.motion, open.build, geom, ms);
        slot.lazy = open.lazy;
        slot.grid = open.grid;
        slot.filter = open.filter;
        self.objects.push(Some(slot));
        self.built_since_commit += 1;
        Ok(open.id)
    }

    /// Chooses the builder of an object: for an open object at `end_object`, for a built one
    /// at the next `end_frame` (which rebuilds it).
    pub fn set_build(&mut self, id: ObjectId, build: BuildKind) -> Result<()> {
        self.changed = true;
        if let Some(o) = self.open.as_mut().filter(|o| o.id == id) {
            o.engine.check_build(build)?;
            o.build = build;
            return Ok(());
        }
        self.object(id)?.engine.check_build(build)?;
        let slot = self.objects[id as usize].as_mut().expect("checked");
        if slot.build != build {
            slot.build = build;
            slot.rebuild_requested = true;
        }
        Ok(())
    }

    /// Builds an object lazily or not (reference 5.2): parts of its structure are built only
    /// once a ray reaches them. For an open object at `end_object`, for a built one at the
    /// next `end_frame` (which rebuilds it). Only engines that can (the kd-tree) accept it.
    pub fn set_lazy_build(&mut self, id: ObjectId, lazy: bool) -> Result<()> {
        self.changed = true;
        if let Some(o) = self.open.as_mut().filter(|o| o.id == id) {
            o.engine.check_lazy(lazy)?;
            o.lazy = lazy;
            return Ok(());
        }
        self.object(id)?.engine.check_lazy(lazy)?;
        let slot = self.objects[id as usize].as_mut().expect("checked");
        if slot.lazy != lazy {
            slot.lazy = lazy;
            slot.rebuild_requested = true;
        }
        Ok(())
    }

    /// Sets a grid object's density and traversal options (reference 7): for an open object
    /// at `end_object`, for a built one at the next `end_frame` (which rebuilds it). Only
    /// grid objects accept them; the density must be 0 (the default) or a positive finite
    /// number of cells per triangle.
    pub fn set_grid_options(&mut self, id: ObjectId, options: GridOptions) -> Result<()> {
        self.changed = true;
        let d = options.cells_per_triangle;
        if !(d.is_finite() && d >= 0.0) {
            return Err(Error::invalid_argument(format!(
                "cells_per_triangle is {d}; it must be 0 (the default) or a positive finite number"
            )));
        }
        if let Some(o) = self.open.as_mut().filter(|o| o.id == id) {
            o.engine.check_grid()?;
            o.grid = options;
            return Ok(());
        }
        self.object(id)?.engine.check_grid()?;
        let slot = self.objects[id as usize].as_mut().expect("checked");
        if slot.grid != options {
            slot.grid = options;
            slot.rebuild_requested = true;
        }
        Ok(())
    }

    /// Gives an object a hit filter, or removes it (`None`), from the next `end_frame` on
    /// (frames committed before keep the filter they had): every candidate hit on the
    /// object's triangles goes to it, and only those it accepts count.
    pub fn set_filter(&mut self, id: ObjectId, filter: Option<Arc<dyn HitFilter>>) -> Result<()> {
        self.changed = true;
        self.restructure = true;
        if let Some(o) = self.open.as_mut().filter(|o| o.id == id) {
            o.filter = filter;
            return Ok(());
        }
        self.object(id)?;
        self.objects[id as usize].as_mut().expect("checked").filter = filter;
        Ok(())
    }

    /// Chooses how a built object follows `update_vertices` from now on. The object's engine
    /// must support it, and a static object takes only `UpdateKind::Default`.
    pub fn set_update(&mut self, id: ObjectId, update: UpdateKind) -> Result<()> {
        self.changed = true;
        let o = self.object(id)?;
        o.engine.check_update(o.motion, update)?;
        self.objects[id as usize].as_mut().expect("checked").update = update;
        Ok(())
    }

    /// Sets the SAH growth factor past which `UpdateKind::RefitOrRebuild` rebuilds (> 1).
    pub fn set_rebuild_threshold(&mut self, id: ObjectId, factor: f32) -> Result<()> {
        self.changed = true;
        self.object(id)?;
        if !(factor.is_finite() && factor >= 1.0) {
            return Err(Error::invalid_argument(format!(
                "rebuild threshold {factor} must be a finite factor >= 1"
            )));
        }
        self.objects[id as usize]
            .as_mut()
            .expect("checked")
            .rebuild_threshold = factor;
        Ok(())
    }

    /// The structure's settings and figures as of the last commit or build.
    pub fn object_stats(&self, id: ObjectId) -> Result<ObjectStats> {
        let o = self.object(id)?;
        let a = &o.geom.accel;
        Ok(ObjectStats {
            accel: o.engine.kind,
            build: o.engine.build_in_force(o.motion, o.build),
            update: if o.motion == Motion::Static {
                UpdateKind::Default
            } else {
                o.effective_update()
            },
            triangles: o.geom.mesh.len(),
            last_update_ms: o.last_update_ms,
            sah_cost: a.sah_cost(),
            sah_cost_at_build: o.sah_at_build,
            memory_bytes: (a.memory_bytes() + o.geom.mesh.memory_bytes()) as u64,
            background_failures: o.background_failures,
            lazy: o.lazy,
            nodes_built: a.built_so_far().0,
            triangle_refs_built: a.built_so_far().1,
        })
    }

    /// Replaces all vertices of a deformable or dynamic object from the next frame on.
    pub fn update_vertices(&mut self, id: ObjectId, vertices: &[[f32; 3]]) -> Result<()> {
        self.changed = true;
        let slot = self.object(id)?;
        if slot.motion == Motion::Static {
            return Err(Error::invalid_operation(format!(
                "object {id} is static; create it with RTA_MOTION_DEFORMABLE or RTA_MOTION_DYNAMIC to update vertices"
            )));
        }
        let n = slot.vertex_count();
        if vertices.len() != n {
            return Err(Error::invalid_argument(format!(
                "object {id} has {n} vertices, update gives {}",
                vertices.len()
            )));
        }
        check_finite(vertices, "vertex")?;
        let mut v = Vec::new();
        v.try_reserve_exact(n)?;
        v.extend(vertices.iter().map(|&p| Vec3::from(p)));
        self.objects[id as usize].as_mut().expect("checked").pending = Some(v);
        Ok(())
    }

    /// Gives a dynamic object a new mesh (any number of vertices and triangles, numbered as
    /// given), built at the next `end_frame` with the object's builder: a topology change.
    /// `update_vertices` before that commit moves the new mesh's vertices.
    pub fn replace_triangles(
        &mut self,
        id: ObjectId,
        vertices: &[[f32; 3]],
        indices: &[[u32; 3]],
    ) -> Result<()> {
        self.changed = true;
        let slot = self.object(id)?;
        if slot.motion != Motion::Dynamic {
            return Err(Error::invalid_operation(format!(
                "object {id} is not dynamic; only RTA_MOTION_DYNAMIC objects change topology"
            )));
        }
        check_mesh(vertices, indices)?;
        let mut v = Vec::new();
        v.try_reserve_exact(vertices.len())?;
        v.extend(vertices.iter().map(|&p| Vec3::from(p)));
        let mut t = Vec::new();
        t.try_reserve_exact(indices.len())?;
        t.extend_from_slice(indices);
        let slot = self.objects[id as usize].as_mut().expect("checked");
        slot.replacement = Some(TriangleMesh::new(v, Arc::new(t)));
        // Vertices given for the old mesh do not fit the new one.
        slot.pending = None;
        Ok(())
    }

    /// Deletes an object and every instance of it, from the next frame on.
    pub fn delete_object(&mut self, id: ObjectId) -> Result<()> {
        self.changed = true;
        self.restructure = true;
        self.object(id)?;
        self.objects[id as usize] = None;
        for i in self.instances.iter_mut() {
            if i.as_ref().is_some_and(|i| i.object == id) {
                *i = None;
            }
        }
        Ok(())
    }

    /// Number of vertices of a built object (of its new mesh, after `replace_triangles`).
    pub fn object_vertex_count(&self, id: ObjectId) -> Result<usize> {
        Ok(self.object(id)?.vertex_count())
    }

    // ----- matrix stack --------------------------------------------------------------------

    pub fn matrices(&mut self) -> &mut MatrixStack {
        &mut self.matrices
    }

    pub fn current_matrix(&self) -> Affine3A {
        self.matrices.current()
    }

    // ----- instances -----------------------------------------------------------------------

    /// Places an object with the current matrix.
    pub fn instantiate(&mut self, object: ObjectId) -> Result<InstanceId> {
        self.changed = true;
        self.restructure = true;
        self.object(object)?;
        let id = self.instances.len();
        if id >= INVALID_ID as usize {
            return Err(Error::out_of_memory("instance ids are exhausted"));
        }
        self.instances.try_reserve(1)?;
        self.instances.push(Some(InstanceSlot {
            object,
            transform: self.matrices.current(),
            mask: ALL,
            frame_pos: INVALID_ID,
            dirty: false,
        }));
        Ok(id as InstanceId)
    }

    pub fn set_transform(&mut self, id: InstanceId, m: Affine3A) -> Result<()> {
        self.changed = true;
        self.instance_mut(id)?;
        check_matrix(&m, "transform")?;
        self.instance_mut(id)?.transform = m;
        self.touch(id);
        Ok(())
    }

    /// Sets an instance's mask (all ones until set), from the next `end_frame` on: a ray
    /// traced with mask `m` skips the instance when `m & mask == 0`.
    pub fn set_instance_mask(&mut self, id: InstanceId, mask: u32) -> Result<()> {
        self.changed = true;
        self.instance_mut(id)?.mask = mask;
        self.touch(id);
        Ok(())
    }

    /// Points an instance at another built object from the next `end_frame` on, keeping its
    /// transform and mask (pose switching: prebuilt poses of a character, reference 4.3).
    pub fn set_instance_object(&mut self, id: InstanceId, object: ObjectId) -> Result<()> {
        self.changed = true;
        self.instance_mut(id)?;
        self.object(object)?;
        self.instance_mut(id)?.object = object;
        self.touch(id);
        Ok(())
    }

    /// Lists a live instance as edited for the next commit. (Out of memory for the list, the
    /// commit rebuilds the frame instead: the edit itself never fails for it.)
    fn touch(&mut self, id: InstanceId) {
        let Some(Some(slot)) = self.instances.get_mut(id as usize) else {
            return;
        };
        if !slot.dirty {
            if self.dirty_instances.try_reserve(1).is_ok() {
                slot.dirty = true;
                self.dirty_instances.push(id);
            } else {
                self.restructure = true;
            }
        }
    }

    pub fn remove_instance(&mut self, id: InstanceId) -> Result<()> {
        self.changed = true;
        self.restructure = true;
        self.instance_mut(id)?;
        self.instances[id as usize] = None;
        Ok(())
    }

    // ----- frames --------------------------------------------------------------------------

    /// The positions in the last frame of the instances whose entries change at this commit
    /// (ascending): those edited, and those of the objects in `updated`. `None` when the set
    /// of instances shown changes (one of them starts or stops showing something:
    /// `shows(object)`), which needs a frame built from scratch.
    fn changed_positions(
        &self,
        updated: &[(usize, NewVersion)],
        shows: &impl Fn(ObjectId) -> bool,
    ) -> Result<Option<Vec<u32>>> {
        let by_object = if updated.is_empty() {
            0
        } else {
            self.instances.len()
        };
        let mut moved: Vec<u32> = try_vec(self.dirty_instances.len().max(by_object.min(1024)))?;
        let mut add = |slot: &InstanceSlot| -> Result<bool> {
            match (slot.frame_pos, shows(slot.object)) {
                (INVALID_ID, false) => Ok(true),
                (INVALID_ID, true) | (_, false) => Ok(false),
                (pos, true) => try_push(&mut moved, pos).map(|_| true),
            }
        };
        for &id in &self.dirty_instances {
            if let Some(slot) = &self.instances[id as usize] {
                if !add(slot)? {
                    return Ok(None);
                }
            }
        }
        if !updated.is_empty() {
            let is_updated = |o: ObjectId| {
                updated
                    .binary_search_by_key(&(o as usize), |(i, _)| *i)
                    .is_ok()
            };
            for slot in self.instances.iter().flatten() {
                if !slot.dirty && is_updated(slot.object) && !add(slot)? {
                    return Ok(None);
                }
            }
        }
        moved.sort_unstable();
        moved.dedup();
        Ok(Some(moved))
    }

    /// What the last `end_frame` did: times, what happened to the objects, instance and
    /// triangle counts, memory.
    pub fn frame_stats(&self) -> FrameStats {
        self.stats
    }

    /// Commits the edits as a new frame: applies pending vertex updates (refit or rebuild, in
    /// parallel across objects), builds the top level over the instances and publishes the
    /// frame. Frames in use by tracing threads stay valid.
    pub fn end_frame(&mut self) -> Result<Arc<Frame>> {
        if let Some(o) = &self.open {
            return Err(Error::invalid_operation(format!(
                "end_frame while object {} is open",
                o.id
            )));
        }
        let start = Instant::now();
        if !self.changed {
            let frame = self.frames.current().renumbered(self.committed + 1);
            fault::reach("end_frame:publish")?;
            self.frames.publish(frame);
            self.committed += 1;
            self.commit_warning = None;
            let s = &mut self.stats;
            (s.frame, s.built, s.rebuilt, s.refitted, s.swapped) = (self.committed, 0, 0, 0, 0);
            s.unchanged = s.objects;
            s.update_ms = 0.0;
            s.top_level_ms = 0.0;
            s.commit_ms = start.elapsed().as_secs_f64() * 1e3;
            return Ok(self.frames.current());
        }
        // New object versions, computed without touching the slots so a failure changes nothing.
        // Every list here grows with the scene, so each is reserved fallibly up front (counted
        // first: deleted objects and removed instances keep their slots).
        let stale = self
            .objects
            .iter()
            .flatten()
            .filter(|o| o.needs_new_version());
        let mut pending: Vec<(usize, &ObjectSlot)> = try_vec(stale.count())?;
        pending.extend(
            self.objects
                .iter()
                .enumerate()
                .filter_map(|(i, o)| o.as_ref().filter(|o| o.needs_new_version()).map(|o| (i, o))),
        );
        let pool = &self.pool;
        let mut results: Vec<Result<(usize, NewVersion)>> = try_vec(pending.len())?;
        fault::reach("end_frame:versions")?;
        // Taken here, reached on the pool's threads.
        let armed = fault::take("end_frame:version");
        pool.install(|| {
            pending
                .par_iter()
                .map(|&(i, o)| {
                    fault::reach_with(armed, "end_frame:version")?;
                    o.next_version(pool).map(|v| (i, v))
                })
                .collect_into_vec(&mut results)
        });
        let mut updated: Vec<(usize, NewVersion)> = try_vec(results.len())?;
        for r in results {
            updated.push(r?);
        }
        let update_ms = start.elapsed().as_secs_f64() * 1e3;
        let top_start = Instant::now();
        // `updated` is in object order (collect keeps the order of `pending`).
        let new_geom = |id: ObjectId| -> Option<&Arc<ObjectGeom>> {
            let k = updated
                .binary_search_by_key(&(id as usize), |(i, _)| *i)
                .ok()?;
            Some(&updated[k].1.geom)
        };
        let geom_of = |id: ObjectId| -> Arc<ObjectGeom> {
            new_geom(id)
                .unwrap_or_else(|| {
                    &self.objects[id as usize]
                        .as_ref()
                        .expect("instances refer to live objects")
                        .geom
                })
                .clone()
        };
        let shows = |id: ObjectId| match new_geom(id) {
            Some(g) => !g.bounds.is_empty(),
            None => !self.objects[id as usize]
                .as_ref()
                .expect("instances refer to live objects")
                .geom
                .bounds
                .is_empty(),
        };
        let entry = |id: InstanceId| -> FrameInstance {
            let s = self.instances[id as usize]
                .as_ref()
                .expect("a live instance");
            let filter = self.objects[s.object as usize]
                .as_ref()
                .and_then(|o| o.filter.clone());
            FrameInstance::new(geom_of(s.object), s.object, id, s.transform, s.mask, filter)
        };
        fault::reach("end_frame:instances")?;
        let number = self.committed + 1;
        let stats = self.packet_stats.clone();
        // With the same instances in the frame as last time, only the changed entries are
        // made again, and the top level is refitted (`Frame::updated`).
        let changes = if self.restructure {
            None
        } else {
            self.changed_positions(&updated, &shows)?
        };
        let (frame, full) = match changes {
            Some(moved) => {
                let last = self.frames.current();
                let instances = self.pool.install(|| {
                    last.snapshot
                        .instances
                        .with_changes(&moved, |_, old| entry(old.instance_id))
                })?;
                fault::reach("end_frame:top_level")?;
                // (`try_unwrap`: only if no frame in use holds it.)
                let spare = self.spare.take().and_then(|s| Arc::try_unwrap(s).ok());
                let spare = spare.map(|s| s.top);
                let frame = self
                    .pool
                    .install(|| last.updated(number, instances, &moved, spare))?;
                (frame, None)
            }
            None => {
                let count = self
                    .instances
                    .iter()
                    .flatten()
                    .filter(|s| shows(s.object))
                    .count();
                let mut shown: Vec<InstanceId> = try_vec(count)?;
                shown.extend(
                    self.instances
                        .iter()
                        .enumerate()
                        .filter(|(_, s)| s.as_ref().is_some_and(|s| shows(s.object)))
                        .map(|(id, _)| id as InstanceId),
                );
                let instances = self
                    .pool
                    .install(|| InstanceList::build(shown.len(), |k| entry(shown[k])))?;
                fault::reach("end_frame:top_level")?;
                let frame = self.pool.install(|| Frame::new(number, instances, stats))?;
                (frame, Some(shown))
            }
        };
        // The asynchronous rebuilds' thread is started before the frame is published: past
        // publication nothing may fail.
        if self.background.is_none() && updated.iter().any(|(_, v)| v.start_job) {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .thread_name(|_| "rtanim-async-rebuild".into())
                .build()
                .map_err(|e| {
                    Error::out_of_memory(format!(
                        "cannot start the asynchronous rebuild thread: {e}"
                    ))
                })?;
            self.background = Some(Arc::new(pool));
        }
        // Made before publication, like everything that may allocate.
        let warning = updated
            .iter()
            .find_map(|(i, v)| Some((i, v.job_failure.as_ref()?)))
            .map(|(i, m)| {
                format!(
                    "the asynchronous rebuild of object {i} failed ({m}); it keeps refitting its previous tree, and another rebuild has started"
                )
            });
        let top_level_ms = top_start.elapsed().as_secs_f64() * 1e3;
        // The last step that may fail: from here on, nothing does.
        fault::reach("end_frame:publish")?;
        let mut s = FrameStats {
            frame: number,
            update_ms,
            top_level_ms,
            instances: frame.instance_count() as u64,
            triangles: frame.triangle_count(),
            memory_bytes: frame.memory_bytes() as u64,
            built: self.built_since_commit,
            ..FrameStats::default()
        };
        for (_, v) in &updated {
            let swapped = v.job_taken && v.job_failure.is_none();
            s.swapped += swapped as u32;
            s.rebuilt += (v.rebuilt && !swapped) as u32;
            s.refitted += !v.rebuilt as u32;
        }
        let previous = self.frames.current();
        self.frames.publish(frame);
        self.spare = Some(previous.snapshot.clone());
        drop(previous);
        self.committed = number;
        self.commit_warning = warning;
        self.changed = false;
        self.built_since_commit = 0;
        for &id in &self.dirty_instances {
            if let Some(slot) = self.instances[id as usize].as_mut() {
                slot.dirty = false;
            }
        }
        self.dirty_instances.clear();
        if let Some(shown) = full {
            for slot in self.instances.iter_mut().flatten() {
                slot.frame_pos = INVALID_ID;
            }
            for (pos, &id) in shown.iter().enumerate() {
                if let Some(slot) = self.instances[id as usize].as_mut() {
                    slot.frame_pos = pos as u32;
                }
            }
            self.restructure = false;
        }
        for (i, v) in updated {
            // (Every index is a live object's: `updated` was made from them above.)
            if let Some(slot) = self.objects[i].as_mut() {
                slot.adopt(v, self.background.as_ref());
            }
        }
        for o in self.objects.iter().flatten() {
            s.objects += 1;
            s.memory_bytes += (o.geom.accel.memory_bytes() + o.geom.mesh.memory_bytes()) as u64;
        }
        let touched = s.built + s.rebuilt + s.refitted + s.swapped;
        s.unchanged = s.objects.saturating_sub(touched);
        s.commit_ms = start.elapsed().as_secs_f64() * 1e3;
        self.stats = s;
        Ok(self.frames.current())
    }
}
