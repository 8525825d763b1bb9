//! The rtanim side: a `Scene` with 2 build threads (as Embree's device gets), objects made with
//! the configuration's engine, builder and update strategy, traced through the committed
//! `Frame` with intersect_many / intersect_packet / occluded_many.

use std::sync::Arc;

use rtanim::{Frame, Hit, InstanceId, Motion, ObjectId, Ray, Scene, PACKET_MAX};

use super::engines::Config;
use super::pipeline::{PipeError, Pipeline, StructStats, TileSet};
use super::rays::HitRec;
use super::scenario::{grow, Edit};

pub const BUILD_THREADS: u32 = 2;

pub struct RtanimPipe {
    cfg: Config,
    scene: Scene,
    frame: Arc<Frame>,
    objects: Vec<Option<ObjectId>>,
    instances: Vec<Option<InstanceId>>,
    /// Scenario key of each rtanim instance id.
    key_of: Vec<u32>,
    scratch: Vec<Hit>,
}

fn failed(e: rtanim::Error) -> PipeError {
    PipeError::Failed(e.to_string())
}

impl RtanimPipe {
    pub fn new(cfg: Config) -> Result<Self, PipeError> {
        Self::with_build_threads(cfg, BUILD_THREADS)
    }

    /// A pipe whose scene builds on `threads` threads (Table 4 builds on one, as the
    /// reference's figures were taken).
    pub fn with_build_threads(cfg: Config, threads: u32) -> Result<Self, PipeError> {
        let scene = Scene::new(threads).map_err(failed)?;
        let frame = scene.frame();
        Ok(Self {
            cfg,
            scene,
            frame,
            objects: Vec::new(),
            instances: Vec::new(),
            key_of: Vec::new(),
            scratch: Vec::new(),
        })
    }

    /// The threads of the scene's build pool.
    pub fn build_threads(&self) -> usize {
        self.scene.build_threads()
    }

    pub fn frame(&self) -> &Arc<Frame> {
        &self.frame
    }

    /// The library's own time of the object's last build or update.
    pub fn last_build_ms(&self, key: u32) -> Option<f64> {
        let id = self.obj(key).ok()?;
        Some(self.scene.object_stats(id).ok()?.last_update_ms)
    }

    fn obj(&self, key: u32) -> Result<ObjectId, PipeError> {
        self.objects
            .get(key as usize)
            .copied()
            .flatten()
            .ok_or_else(|| PipeError::Failed(format!("scenario used unknown object key {key}")))
    }

    fn inst(&self, key: u32) -> Result<InstanceId, PipeError> {
        self.instances
            .get(key as usize)
            .copied()
            .flatten()
            .ok_or_else(|| PipeError::Failed(format!("scenario used unknown instance key {key}")))
    }

    fn add_object(
        &mut self,
        key: u32,
        motion: Motion,
        mesh: &rtanim::io::MeshData,
    ) -> Result<(), PipeError> {
        let unsupported =
            |what: &str, e: rtanim::Error| PipeError::Unsupported(format!("{what}: {}", e.message));
        let id = self
            .scene
            .begin_object(self.cfg.engine.kind, motion)
            .map_err(|e| unsupported(self.cfg.engine.name, e))?;
        if let Err(e) = self.scene.set_build(id, self.cfg.build) {
            let _ = self.scene.end_object();
            return Err(unsupported(&format!("build {}", self.cfg.build_label()), e));
        }
        if let Some(g) = self.cfg.engine.grid {
            self.scene.set_grid_options(id, g).map_err(failed)?;
        }
        self.scene
            .push_triangles(&mesh.vertices, &mesh.triangles)
            .map_err(failed)?;
        self.scene.end_object().map_err(failed)?;
        if let (Some(u), true) = (self.cfg.update, motion != Motion::Static) {
            self.scene
                .set_update(id, u)
                .map_err(|e| unsupported(&format!("update {}", self.cfg.update_label()), e))?;
        }
        grow(&mut self.objects, key as usize);
        self.objects[key as usize] = Some(id);
        Ok(())
    }

    fn rec(&self, h: &Hit) -> HitRec {
        if h.is_hit() {
            HitRec {
                t: h.t,
                inst: self.key_of[h.instance_id as usize],
                prim: h.prim_id,
                normal: h.normal,
            }
        } else {
            HitRec::NONE
        }
    }
}

impl Pipeline for RtanimPipe {
    fn labels(&self) -> (String, String, String) {
        (
            self.cfg.engine.name.to_string(),
            self.cfg.build_label().to_string(),
            self.cfg.update_label().to_string(),
        )
    }

    fn apply(&mut self, edits: &[Edit]) -> Result<(), PipeError> {
        for e in edits {
            match e {
                Edit::AddObject { key, motion, mesh } => self.add_object(*key, *motion, mesh)?,
                Edit::DeleteObject(k) => {
                    let id = self.obj(*k)?;
                    self.scene.delete_object(id).map_err(failed)?;
                    self.objects[*k as usize] = None;
                }
                Edit::UpdateVertices(k, v) => {
                    let id = self.obj(*k)?;
                    self.scene.update_vertices(id, v).map_err(failed)?;
                }
                Edit::Instantiate {
                    key,
                    object,
                    transform,
                } => {
                    let o = self.obj(*object)?;
                    self.scene.matrices().load(*transform).map_err(failed)?;
                    let id = self.scene.instantiate(o).map_err(failed)?;
                    grow(&mut self.instances, *key as usize);
                    self.instances[*key as usize] = Some(id);
                    grow(&mut self.key_of, id as usize);
                    self.key_of[id as usize] = *key;
                }
                Edit::SetTransform(k, m) => {
                    let id = self.inst(*k)?;
                    self.scene.set_transform(id, *m).map_err(failed)?;
                }
                Edit::RemoveInstance(k) => {
                    let id = self.inst(*k)?;
                    self.scene.remove_instance(id).map_err(failed)?;
                    self.instances[*k as usize] = None;
                }
            }
        }
        Ok(())
    }

    fn commit(&mut self) -> Result<(), PipeError> {
        self.frame = self.scene.end_frame().map_err(failed)?;
        Ok(())
    }

    fn intersect(&mut self, rays: &[Ray], out: &mut [HitRec]) {
        self.scratch.resize(rays.len(), Hit::MISS);
        self.frame
            .intersect_many(rays, &mut self.scratch)
            .expect("one result per ray");
        for (o, h) in out.iter_mut().zip(&self.scratch) {
            *o = self.rec(h);
        }
    }

    fn intersect_tiles(&mut self, rays: &[Ray], tiles: &TileSet, out: &mut [HitRec]) {
        const { assert!(64 <= PACKET_MAX) };
        let mut pk: Vec<Ray> = Vec::with_capacity(64);
        let mut ph = [Hit::MISS; 64];
        for tile in tiles.t8.iter() {
            pk.clear();
            pk.extend(tile.iter().map(|&i| rays[i as usize]));
            let n = pk.len();
            self.frame
                .intersect_packet(&pk, &mut ph[..n])
                .expect("an 8x8 tile fits a packet");
            for (j, &i) in tile.iter().enumerate() {
                out[i as usize] = self.rec(&ph[j]);
            }
        }
    }

    fn occluded(&mut self, rays: &[Ray], out: &mut [bool]) {
        self.frame
            .occluded_many(rays, out)
            .expect("one result per ray");
    }

    fn stats(&self) -> Option<StructStats> {
        let mut s = StructStats::default();
        for &id in self.objects.iter().flatten() {
            let st = self.scene.object_stats(id).ok()?;
            s.sah += st.sah_cost as f64;
            s.memory_bytes += st.memory_bytes;
        }
        Some(s)
    }
}
