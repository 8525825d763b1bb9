//! An object's life: its current version (mesh + structure, shared with frames), its build and
//! update settings, and how a new version is made when vertices move (reference 6.4.1).

use std::sync::{Arc, Mutex};
use std::time::Instant;

use super::filter::HitFilter;
use crate::accel::engine::Engine;
use crate::accel::{Accel, BuildCtx};
use crate::error::{try_copy, Error, Result};
use crate::fault;
use crate::geometry::TriangleMesh;
use crate::math::{Aabb, Vec3};
use crate::types::{BuildKind, GridOptions, Motion, UpdateKind};

/// One version of an object's geometry with its acceleration structure. Immutable: frames
/// share it through `Arc`, and an update makes a new version.
pub struct ObjectGeom {
    pub mesh: TriangleMesh,
    pub accel: Box<dyn Accel>,
    /// `accel.bounds()`, which some engines derive: every instance of the version reads it at
    /// every commit that places it.
    pub bounds: Aabb,
}

impl ObjectGeom {
    pub fn new(mesh: TriangleMesh, accel: Box<dyn Accel>) -> Self {
        let bounds = accel.bounds();
        Self {
            mesh,
            accel,
            bounds,
        }
    }
}

/// Default growth of the SAH cost, relative to the last build, past which `RefitOrRebuild`
/// rebuilds.
pub(crate) const DEFAULT_REBUILD_THRESHOLD: f32 = 1.5;

/// A background rebuild in flight (asynchronous rebuild): the result appears in `done` (an
/// error if the build ran out of memory; the next frame then starts another).
pub(crate) struct AsyncJob {
    done: Arc<Mutex<Option<BuildResult>>>,
}

type BuildResult = Result<Box<dyn Accel>>;

/// An object as the editor keeps it.
pub(crate) struct ObjectSlot {
    /// The engine in force (`AccelKind::Auto` resolved when the object was built).
    pub engine: &'static Engine,
    pub motion: Motion,
    pub build: BuildKind,
    /// Build lazily (`Scene::set_lazy_build`).
    pub lazy: bool,
    /// A grid object's options (`Scene::set_grid_options`).
    pub grid: GridOptions,
    /// The hit filter frames committed from now on give the object (`Scene::set_filter`).
    pub filter: Option<Arc<dyn HitFilter>>,
    pub update: UpdateKind,
    pub rebuild_threshold: f32,
    pub geom: Arc<ObjectGeom>,
    /// Vertices given by `update_vertices`, applied at the next `end_frame`.
    pub pending: Option<Vec<Vec3>>,
    /// A new mesh given by `replace_triangles` (a dynamic object's topology change), built at
    /// the next `end_frame`; `pending`, if set after it, moves its vertices.
    pub replacement: Option<TriangleMesh>,
    /// The builder changed: rebuild at the next `end_frame` even without new vertices.
    pub rebuild_requested: bool,
    pub sah_at_build: f32,
    pub last_update_ms: f64,
    pub job: Option<AsyncJob>,
    /// Background rebuilds that failed (out of memory or a panic), counted when a frame
    /// consumed them.
    pub background_failures: u64,
    /// The version before `geom`, kept for refits (or in-place rebuilds) to reuse once no
    /// frame holds it (double buffering; see `Accel::refit_into`, `rebuild_in_place`). Only
    /// for objects that refit, or whose engine rebuilds in place.
    spare: Mutex<Option<Arc<ObjectGeom>>>,
}

/// What `end_frame` computed for one object, applied only once the frame is published.
pub(crate) struct NewVersion {
    pub geom: Arc<ObjectGeom>,
    pub rebuilt: bool,
    pub ms: f64,
    /// Start a background rebuild from this version's vertices.
    pub start_job: bool,
    /// The finished background job was consumed.
    pub job_taken: bool,
    /// It had failed (its message): the object kept its own tree and starts another job.
    pub job_failure: Option<String>,
}

impl ObjectSlot {
    pub fn new(
        engine: &'static Engine,
        motion: Motion,
        build: BuildKind,
        geom: ObjectGeom,
        ms: f64,
    ) -> Self {
        let sah_at_build = geom.accel.sah_cost();
        Self {
            engine,
            motion,
            build,
            lazy: false,
            grid: GridOptions::default(),
            filter: None,
            update: UpdateKind::Default,
            rebuild_threshold: DEFAULT_REBUILD_THRESHOLD,
            geom: Arc::new(geom),
            pending: None,
            replacement: None,
            rebuild_requested: false,
            sah_at_build,
            last_update_ms: ms,
            job: None,
            background_failures: 0,
            spare: Mutex::new(None),
        }
    }

    /// The update strategy in force: `Default` resolved from the motion.
    pub fn effective_update(&self) -> UpdateKind {
        self.engine.update_in_force(self.motion, self.update)
    }

    pub fn needs_new_version(&self) -> bool {
        self.pending.is_some() || self.rebuild_requested || self.replacement.is_some()
    }

    /// The vertex count `update_vertices` must give: the new mesh's, after `replace_triangles`.
    pub fn vertex_count(&self) -> usize {
        match &self.replacement {
            Some(m) => m.vertices.len(),
            None => self.geom.mesh.vertices.len(),
        }
    }

    /// Computes the next version (without changing anything).
    pub fn next_version(&self, pool: &rayon::ThreadPool) -> Result<NewVersion> {
        let start = Instant::now();
        let ctx = BuildCtx {
            pool,
            build: self.engine.build_in_force(self.motion, self.build),
            lazy: self.lazy,
            grid: self.grid,
        };
        // Copied, not taken: `pending` must survive a failure. The connectivity is shared.
        let (base, triangles) = match &self.replacement {
            Some(m) => (&m.vertices, &m.triangles),
            None => (&self.geom.mesh.vertices, &self.geom.mesh.triangles),
        };
        let vertices = self.pending.as_ref().unwrap_or(base);
        let mesh = TriangleMesh::new(try_copy(vertices)?, triangles.clone());
        let rebuild = |mesh: TriangleMesh| -> Result<ObjectGeom> {
            // In the spare's memory, where the engine can and no frame holds the spare.
            if self.engine.rebuilds_in_place {
                let spare = self.spare.lock().ok().and_then(|mut s| s.take());
                if let Some(Ok(mut old)) = spare.map(Arc::try_unwrap) {
                    if old.accel.rebuild_in_place(&mesh, &ctx)? {
                        return Ok(ObjectGeom::new(mesh, old.accel));
                    }
                }
            }
            let accel = self.engine.build(&mesh, &ctx)?;
            Ok(ObjectGeom::new(mesh, accel))
        };
        let refit = |mesh: TriangleMesh, from: &dyn Accel, fresh: bool| -> Result<ObjectGeom> {
            // The spare, if no frame holds it any more (`try_unwrap`: we are its only owner).
            let spare = self.spare.lock().ok().and_then(|mut s| s.take());
            if let Some(Ok(mut old)) = spare.map(Arc::try_unwrap) {
                // The spare fits its own vertices: a partial refit compares against those.
                if from.refit_into(old.accel.as_mut(), &mesh, Some(&old.mesh), &ctx) {
                    return Ok(ObjectGeom::new(mesh, old.accel));
                }
            }
            // `from` fits the current vertices, unless it is a fresh background build.
            let fitted = (!fresh).then_some(&self.geom.mesh);
            let accel = from.updated(&mesh, fitted, &ctx)?;
            Ok(ObjectGeom::new(mesh, accel))
        };
        let mut out = NewVersion {
            geom: self.geom.clone(),
            rebuilt: false,
            ms: 0.0,
            start_job: false,
            job_taken: false,
            job_failure: None,
        };
        // A new topology is always built afresh (no refit, no background tree of the old one).
        let geom = if self.rebuild_requested || self.pending.is_none() || self.replacement.is_some()
        {
            out.rebuilt = true;
            rebuild(mesh)?
        } else {
            match self.effective_update() {
                UpdateKind::Rebuild => {
                    out.rebuilt = true;
                    rebuild(mesh)?
                }
                UpdateKind::RefitOrRebuild => {
                    let g = refit(mesh, self.geom.accel.as_ref(), false)?;
                    if g.accel.sah_cost() > self.rebuild_threshold * self.sah_at_build {
                        out.rebuilt = true;
                        rebuild(g.mesh)?
                    } else {
                        g
                    }
                }
                UpdateKind::AsyncRebuild => {
                    // A finished background tree is refitted to the current vertices and
                    // replaces the old one; otherwise the old one is refitted. Never waits.
                    // The result is only looked at, not taken: if this frame fails, the next
                    // one still finds it (`adopt` drops the job once the frame is published).
                    let done = self.job.as_ref().and_then(|j| j.done.lock().ok());
                    let result = done.as_ref().and_then(|d| d.as_ref());
                    out.job_taken = result.is_some();
                    out.start_job = self.job.is_none() || out.job_taken;
                    if let Some(Err(e)) = result {
                        out.job_failure = Some(e.message.clone());
                    }
                    match result.and_then(|r| r.as_ref().ok()) {
                        Some(fresh) => {
                            out.rebuilt = true;
                            refit(mesh, fresh.as_ref(), true)?
                        }
                        None => refit(mesh, self.geom.accel.as_ref(), false)?,
                    }
                }
                UpdateKind::Refit | UpdateKind::Default => {
                    refit(mesh, self.geom.accel.as_ref(), false)?
                }
            }
        };
        out.geom = Arc::new(geom);
        out.ms = start.elapsed().as_secs_f64() * 1e3;
        Ok(out)
    }

    /// Adopts a version computed by [`ObjectSlot::next_version`]; starts a background rebuild
    /// on `background` when asked (the caller started that pool before publishing the frame,
    /// so nothing here can fail).
    pub fn adopt(&mut self, v: NewVersion, background: Option<&Arc<rayon::ThreadPool>>) {
        if v.rebuilt {
            self.sah_at_build = v.geom.accel.sah_cost();
        }
        let old = std::mem::replace(&mut self.geom, v.geom);
        if self.effective_update() != UpdateKind::Rebuild || self.engine.rebuilds_in_place {
            if let Ok(mut s) = self.spare.lock() {
                *s = Some(old);
            }
        }
        if self.replacement.take().is_some() {
            // A background tree of the old topology cannot serve the new one.
            self.job = None;
        }
        self.pending = None;
        self.rebuild_requested = false;
        self.last_update_ms = v.ms;
        if v.job_taken {
            self.job = None;
        }
        self.background_failures += v.job_failure.is_some() as u64;
        if let Some(pool) = background.filter(|_| v.start_job && self.job.is_none()) {
            let done = Arc::new(Mutex::new(None));
            // The job shares this version's mesh rather than copying it (no allocation here,
            // after the frame is published, that could fail).
            let (slot, geom, engine) = (done.clone(), self.geom.clone(), self.engine);
            let build = engine.build_in_force(self.motion, self.build);
            let (lazy, grid) = (self.lazy, self.grid);
            let p = pool.clone();
            let armed = fault::take("async_rebuild");
            pool.spawn(move || {
                let ctx = BuildCtx {
                    pool: &p,
                    build,
                    lazy,
                    grid,
                };
                // A panic must not reach rayon, which would abort the host: it becomes the
                // job's error, and the object keeps refitting its current tree.
                let a = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    fault::reach_with(armed, "async_rebuild")?;
                    engine.build(&geom.mesh, &ctx)
                }))
                .unwrap_or_else(|p| Err(Error::from_panic("asynchronous rebuild", p)));
                if let Ok(mut s) = slot.lock() {
                    *s = Some(a);
                }
            });
            self.job = Some(AsyncJob { done });
        }
    }
}
