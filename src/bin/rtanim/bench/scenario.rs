//! What a bench scenario is: a set-up and a per-frame list of scene edits (computed before the
//! clock starts, so the engines are timed on the edits alone), a camera path and a light.
//! Edits name objects and instances by the scenario's own keys; every pipeline maps them to
//! its ids, so one scenario replays identically on rtanim and on Embree.

use std::sync::Arc;

use glam::{Affine3A, Vec3};
use rtanim::io::MeshData;
use rtanim::Motion;

use crate::render::Camera;

/// A scenario's name for an object; never reused within a run.
pub type ObjKey = u32;
/// A scenario's name for an instance; never reused within a run (Embree uses it as geomID).
pub type InstKey = u32;

pub enum Edit {
    /// Create and build an object (begin_object, push_triangles, end_object).
    AddObject {
        key: ObjKey,
        motion: Motion,
        mesh: Arc<MeshData>,
    },
    /// Delete an object and, as rtanim does, every instance of it.
    DeleteObject(ObjKey),
    UpdateVertices(ObjKey, Arc<Vec<[f32; 3]>>),
    Instantiate {
        key: InstKey,
        object: ObjKey,
        transform: Affine3A,
    },
    SetTransform(InstKey, Affine3A),
    RemoveInstance(InstKey),
}

/// Which update strategies make sense for a scenario's moving objects.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum MotionClass {
    /// Nothing but instance transforms changes (or nothing at all): no update strategy applies.
    Rigid,
    /// Vertices move with fixed connectivity: every strategy applies.
    Deformable,
    /// Vertices change arbitrarily (Motion::Dynamic): rebuilt every frame.
    Dynamic,
}

/// Camera, light and scale of the scene at one frame.
pub struct View {
    pub cam: Camera,
    pub light: Vec3,
    /// Rough size of the scene, for ray offsets.
    pub radius: f32,
}

impl View {
    /// The table modes' view of one mesh bounded by `lo`, `hi`: from in front, left and
    /// above, the mesh filling a 40-degree view; the light at `light` times the mesh's
    /// radius from its centre.
    pub fn of_mesh(lo: Vec3, hi: Vec3, light: Vec3) -> View {
        let center = (lo + hi) * 0.5;
        let radius = (hi - lo).length() * 0.5;
        let dir = Vec3::new(-0.3, -0.4, -1.0).normalize();
        View {
            cam: Camera {
                eye: center - dir * (radius / 20f32.to_radians().sin() * 0.9),
                target: center,
                fov_deg: 40.0,
            },
            light: center + light * radius,
            radius,
        }
    }
}

pub trait Scenario {
    /// Row label, e.g. `hierarchical-100k`.
    fn name(&self) -> String;
    /// One line on what moves and how objects are grouped.
    fn describe(&self) -> String;
    fn motion(&self) -> MotionClass;
    /// A fresh animation state (each configuration replays the scenario from the start).
    fn start(&self) -> Box<dyn Animation + '_>;
    fn view(&self, frame: usize, frames: usize) -> View;
}

pub trait Animation {
    fn setup(&mut self) -> Vec<Edit>;
    /// Edits taking the scene to frame `f` of `frames` (f >= 1; frame 0 is the set-up).
    fn frame(&mut self, f: usize, frames: usize) -> Vec<Edit>;
}

/// Counts of what a scene holds, followed from the edits (engine-independent).
#[derive(Default)]
pub struct Census {
    objects: Vec<Option<usize>>,
    instances: Vec<Option<ObjKey>>,
    pub live_objects: usize,
    pub live_instances: usize,
}

impl Census {
    pub fn apply(&mut self, edits: &[Edit]) {
        for e in edits {
            match e {
                Edit::AddObject { key, mesh, .. } => {
                    grow(&mut self.objects, *key as usize);
                    self.objects[*key as usize] = Some(mesh.triangles.len());
                    self.live_objects += 1;
                }
                Edit::DeleteObject(k) => {
                    if self.objects[*k as usize].take().is_some() {
                        self.live_objects -= 1;
                    }
                    for i in self.instances.iter_mut() {
                        if *i == Some(*k) {
                            *i = None;
                            self.live_instances -= 1;
                        }
                    }
                }
                Edit::Instantiate { key, object, .. } => {
                    grow(&mut self.instances, *key as usize);
                    self.instances[*key as usize] = Some(*object);
                    self.live_instances += 1;
                }
                Edit::RemoveInstance(k) => {
                    if self.instances[*k as usize].take().is_some() {
                        self.live_instances -= 1;
                    }
                }
                Edit::UpdateVertices(..) | Edit::SetTransform(..) => {}
            }
        }
    }

    /// Triangles as seen through the instances.
    pub fn instanced_triangles(&self) -> usize {
        self.instances
            .iter()
            .flatten()
            .map(|&o| self.objects[o as usize].unwrap_or(0))
            .sum()
    }
}

pub fn grow<T: Default>(v: &mut Vec<T>, i: usize) {
    if v.len() <= i {
        v.resize_with(i + 1, T::default);
    }
}

/// splitmix64: a fixed-seed generator so every run places and moves things identically.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / 16_777_216.0)
    }
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f32()
    }
    pub fn unit_vec(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
            );
            let l = v.length_squared();
            if l > 1e-4 && l <= 1.0 {
                return v / l.sqrt();
            }
        }
    }
}

/// A square ground quad of half-size `half` at height `y`, facing up.
pub fn ground(half: f32, y: f32) -> MeshData {
    MeshData {
        vertices: vec![
            [-half, y, -half],
            [half, y, -half],
            [half, y, half],
            [-half, y, half],
        ],
        triangles: vec![[0, 2, 1], [0, 3, 2]],
    }
}

/// A camera circling `center` at `dist`, `height` above it, one turn over `frames + 1` frames
/// (`phase` in turns offsets the start).
pub fn orbit(center: Vec3, dist: f32, height: f32, f: usize, frames: usize, phase: f32) -> Camera {
    let a = (phase + f as f32 / (frames + 1) as f32) * std::f32::consts::TAU;
    Camera {
        eye: center + Vec3::new(dist * a.cos(), height, dist * a.sin()),
        target: center,
        fov_deg: 50.0,
    }
}
