//! `topology`: a population of small static objects (spheres and tori, each of its own
//! tessellation, so every new one is a new build) that changes every frame: the oldest sixth
//! are deleted with their instances (delete_object), as many new ones are begun and built,
//! and a tenth of the survivors gain or lose an instance (instantiate / remove_instance).

use std::collections::VecDeque;
use std::sync::Arc;

use glam::{Affine3A, Quat, Vec3};
use rtanim::geometry::shapes;
use rtanim::io::MeshData;
use rtanim::Motion;

use super::scenario::{
    ground, orbit, Animation, Edit, InstKey, MotionClass, ObjKey, Rng, Scenario, View,
};

pub struct Topology {
    objects: usize,
    half: f32,
    floor: Arc<MeshData>,
}

/// Average triangles of a generated object (measured over the generator below).
const AVG_TRIANGLES: usize = 900;

impl Topology {
    pub fn new(target: usize) -> Self {
        let objects = target.div_ceil(AVG_TRIANGLES).max(12);
        let half = (objects as f32).sqrt() * 2.0;
        Self {
            objects,
            half,
            floor: Arc::new(ground(half + 4.0, 0.0)),
        }
    }
}

struct Live {
    key: ObjKey,
    instances: Vec<InstKey>,
}

struct Run<'a> {
    s: &'a Topology,
    rng: Rng,
    live: VecDeque<Live>,
    next_obj: ObjKey,
    next_inst: InstKey,
}

impl Run<'_> {
    fn place(&mut self) -> Affine3A {
        let h = self.s.half;
        let p = Vec3::new(
            self.rng.range(-h, h),
            self.rng.range(0.5, 2.5),
            self.rng.range(-h, h),
        );
        let q = Quat::from_axis_angle(self.rng.unit_vec(), self.rng.range(0.0, 6.3));
        Affine3A::from_scale_rotation_translation(Vec3::splat(self.rng.range(0.6, 1.4)), q, p)
    }

    fn new_object(&mut self, out: &mut Vec<Edit>) {
        let mesh = if self.rng.f32() < 0.5 {
            let n = 16 + (self.rng.f32() * 28.0) as usize;
            shapes::sphere(n, 0.6)
        } else {
            let n = 20 + (self.rng.f32() * 30.0) as usize;
            let m = 8 + (self.rng.f32() * 12.0) as usize;
            shapes::torus(n, m, 0.55, 0.2)
        };
        let key = self.next_obj;
        self.next_obj += 1;
        out.push(Edit::AddObject {
            key,
            motion: Motion::Static,
            mesh: Arc::new(mesh),
        });
        let n = 1 + (self.rng.f32() * 3.0) as usize;
        let mut instances = Vec::new();
        for _ in 0..n {
            instances.push(self.new_instance(key, out));
        }
        self.live.push_back(Live { key, instances });
    }

    fn new_instance(&mut self, object: ObjKey, out: &mut Vec<Edit>) -> InstKey {
        let key = self.next_inst;
        self.next_inst += 1;
        let transform = self.place();
        out.push(Edit::Instantiate {
            key,
            object,
            transform,
        });
        key
    }
}

impl Animation for Run<'_> {
    fn setup(&mut self) -> Vec<Edit> {
        let mut e = vec![
            Edit::AddObject {
                key: 0,
                motion: Motion::Static,
                mesh: self.s.floor.clone(),
            },
            Edit::Instantiate {
                key: 0,
                object: 0,
                transform: Affine3A::IDENTITY,
            },
        ];
        for _ in 0..self.s.objects {
            self.new_object(&mut e);
        }
        e
    }

    fn frame(&mut self, _f: usize, _frames: usize) -> Vec<Edit> {
        let mut e = Vec::new();
        let turnover = self.s.objects.div_ceil(6);
        for _ in 0..turnover {
            if let Some(old) = self.live.pop_front() {
                e.push(Edit::DeleteObject(old.key));
            }
        }
        for _ in 0..turnover {
            self.new_object(&mut e);
        }
        for _ in 0..self.s.objects.div_ceil(10) {
            let i = (self.rng.f32() * self.live.len() as f32) as usize % self.live.len();
            let key = self.live[i].key;
            if self.live[i].instances.len() > 1 && self.rng.f32() < 0.5 {
                let j = (self.rng.f32() * self.live[i].instances.len() as f32) as usize
                    % self.live[i].instances.len();
                let gone = self.live[i].instances.swap_remove(j);
                e.push(Edit::RemoveInstance(gone));
            } else {
                let k = self.new_instance(key, &mut e);
                self.live[i].instances.push(k);
            }
        }
        e
    }
}

impl Scenario for Topology {
    fn name(&self) -> String {
        "topology".into()
    }
    fn describe(&self) -> String {
        format!(
            "{} small static objects (about {} triangles each) with 1-3 instances; every frame \
             the oldest sixth are deleted, as many new objects built, a tenth of the rest gain or \
             lose an instance",
            self.objects, AVG_TRIANGLES
        )
    }
    fn motion(&self) -> MotionClass {
        MotionClass::Rigid
    }
    fn start(&self) -> Box<dyn Animation + '_> {
        Box::new(Run {
            s: self,
            rng: Rng(0x7090),
            live: VecDeque::new(),
            next_obj: 1,
            next_inst: 1,
        })
    }
    fn view(&self, f: usize, frames: usize) -> View {
        let d = self.half * 1.5 + 4.0;
        let center = Vec3::new(0.0, 1.0, 0.0);
        View {
            cam: orbit(center, d, d * 0.5, f, frames, 0.6),
            light: center + Vec3::new(0.3, 1.0, -0.5).normalize() * (2.5 * d),
            radius: d,
        }
    }
}
