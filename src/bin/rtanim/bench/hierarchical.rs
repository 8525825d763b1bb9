//! `hierarchical`: many rigid instances of two static objects, a torus and the camel, each
//! bobbing along its own small circle and spinning about its own axis every frame
//! (`set_transform`), so the top level is rebuilt per frame while the objects' own structures
//! never change. Two sizes: 1,000 and 100,000 instances on a ground quad.

use std::sync::Arc;

use glam::{Affine3A, Quat, Vec3};
use rtanim::geometry::shapes;
use rtanim::io::MeshData;
use rtanim::Motion;

use super::assets::Assets;
use super::scenario::{ground, orbit, Animation, Edit, MotionClass, Rng, Scenario, View};

/// Seconds of animation over the whole run, whatever the frame count.
const DURATION: f32 = 4.0;

struct Mover {
    base: Vec3,
    radius: f32,
    speed: f32,
    phase: f32,
    axis: Vec3,
    spin: f32,
}

impl Mover {
    fn at(&self, t: f32) -> Affine3A {
        let a = self.phase + self.speed * t;
        let p = self.base + Vec3::new(a.cos(), 0.3 * (2.0 * a).sin(), a.sin()) * self.radius;
        Affine3A::from_rotation_translation(
            Quat::from_axis_angle(self.axis, self.spin * t + self.phase),
            p,
        )
    }
}

pub struct Hierarchical {
    count: usize,
    torus: Arc<MeshData>,
    camel: Arc<MeshData>,
    floor: Arc<MeshData>,
    movers: Vec<Mover>,
    half: f32,
}

impl Hierarchical {
    pub fn new(assets: &Assets, count: usize) -> Result<Self, String> {
        let camel = assets.mesh("camel.off", 1.2)?;
        let torus = Arc::new(shapes::torus(48, 16, 0.5, 0.18));
        let side = (count as f32).sqrt().ceil();
        let spacing = 2.0;
        let half = side * spacing * 0.5;
        let mut rng = Rng(0x41E2A2C1);
        let movers = (0..count)
            .map(|i| {
                let (gx, gz) = ((i as f32 % side), (i as f32 / side).floor());
                Mover {
                    base: Vec3::new(
                        (gx + 0.5) * spacing - half + rng.range(-0.3, 0.3),
                        rng.range(0.6, 1.6),
                        (gz + 0.5) * spacing - half + rng.range(-0.3, 0.3),
                    ),
                    radius: rng.range(0.1, 0.4),
                    speed: rng.range(0.5, 2.0),
                    phase: rng.range(0.0, std::f32::consts::TAU),
                    axis: rng.unit_vec(),
                    spin: rng.range(0.5, 3.0),
                }
            })
            .collect();
        Ok(Self {
            count,
            torus,
            camel,
            floor: Arc::new(ground(half + 4.0, 0.0)),
            movers,
            half,
        })
    }

    fn label(&self) -> String {
        if self.count >= 1000 && self.count.is_multiple_of(1000) {
            format!("{}k", self.count / 1000)
        } else {
            self.count.to_string()
        }
    }
}

struct Run<'a>(&'a Hierarchical);

impl Animation for Run<'_> {
    fn setup(&mut self) -> Vec<Edit> {
        let h = self.0;
        let mut e = vec![
            Edit::AddObject {
                key: 0,
                motion: Motion::Static,
                mesh: h.floor.clone(),
            },
            Edit::AddObject {
                key: 1,
                motion: Motion::Static,
                mesh: h.torus.clone(),
            },
            Edit::AddObject {
                key: 2,
                motion: Motion::Static,
                mesh: h.camel.clone(),
            },
            Edit::Instantiate {
                key: 0,
                object: 0,
                transform: Affine3A::IDENTITY,
            },
        ];
        // Every fourth instance is a camel: the rest are tori.
        e.extend(h.movers.iter().enumerate().map(|(i, m)| Edit::Instantiate {
            key: i as u32 + 1,
            object: if i % 4 == 3 { 2 } else { 1 },
            transform: m.at(0.0),
        }));
        e
    }
    fn frame(&mut self, f: usize, frames: usize) -> Vec<Edit> {
        let t = f as f32 / frames as f32 * DURATION;
        self.0
            .movers
            .iter()
            .enumerate()
            .map(|(i, m)| Edit::SetTransform(i as u32 + 1, m.at(t)))
            .collect()
    }
}

impl Scenario for Hierarchical {
    fn name(&self) -> String {
        format!("hierarchical-{}", self.label())
    }
    fn describe(&self) -> String {
        let camels = self.count / 4;
        format!(
            "{} rigid instances ({} of a {}-triangle torus, {} of the {}-triangle camel; {} \
             instanced triangles) moved and turned every frame; two static objects, top level \
             rebuilt per frame",
            self.count,
            self.count - camels,
            self.torus.triangles.len(),
            camels,
            self.camel.triangles.len(),
            (self.count - camels) * self.torus.triangles.len()
                + camels * self.camel.triangles.len()
        )
    }
    fn motion(&self) -> MotionClass {
        MotionClass::Rigid
    }
    fn start(&self) -> Box<dyn Animation + '_> {
        Box::new(Run(self))
    }
    fn view(&self, f: usize, frames: usize) -> View {
        let d = self.half * 1.2 + 4.0;
        let center = Vec3::new(0.0, 0.5, 0.0);
        View {
            cam: orbit(center, d, d * 0.6, f, frames, 0.3),
            light: center + Vec3::new(0.5, 1.0, 0.3).normalize() * (2.0 * d),
            radius: d,
        }
    }
}
