//! `incoherent`: the armadillo with unshared vertices (3 per triangle) blown apart, each
//! triangle flying along its own normal at its own speed and falling: Motion::Dynamic, so the
//! structure is rebuilt every frame, and every frame's tree has nothing in common with the
//! last. `--scale` adds more armadillos, each its own dynamic object, side by side.

use std::sync::Arc;

use glam::Vec3;
use rtanim::geometry::shapes;
use rtanim::io::MeshData;
use rtanim::Motion;

use super::assets::Assets;
use super::scenario::{ground, orbit, Animation, Edit, MotionClass, Rng, Scenario, View};

/// Seconds of explosion over the whole run.
const DURATION: f32 = 1.5;

pub struct Incoherent {
    mesh: Arc<MeshData>,
    /// Per triangle: unit normal and speed.
    fly: Vec<(Vec3, f32)>,
    floor: Arc<MeshData>,
    copies: usize,
}

impl Incoherent {
    pub fn new(assets: &Assets, target: usize) -> Result<Self, String> {
        let arm = assets.mesh("armadillo.off", 3.0)?;
        let mesh = shapes::unshared(&arm);
        let mut rng = Rng(0xB0B);
        let fly = mesh
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| Vec3::from(mesh.vertices[i as usize]));
                let n = (b - a).cross(c - a).normalize_or_zero();
                (n, rng.range(0.8, 2.5))
            })
            .collect();
        let copies = target.div_ceil(mesh.triangles.len()).max(1);
        Ok(Self {
            mesh: Arc::new(mesh),
            fly,
            floor: Arc::new(ground(copies as f32 * 3.0 + 8.0, 0.0)),
            copies,
        })
    }

    fn offset(&self, c: usize) -> Vec3 {
        Vec3::new((c as f32 - (self.copies - 1) as f32 * 0.5) * 4.0, 0.0, 0.0)
    }

    fn exploded(&self, t: f32, c: usize) -> Vec<[f32; 3]> {
        let off = self.offset(c);
        // Copies differ a little so they are not one tree moved: a per-copy speed factor.
        let k = 1.0 + 0.15 * c as f32;
        let mut v = Vec::with_capacity(self.mesh.vertices.len());
        for (tri, &(n, s)) in self.mesh.triangles.iter().zip(&self.fly) {
            let d = n * (s * k * t) - Vec3::Y * (1.0 * t * t) + off;
            for &i in tri {
                v.push((Vec3::from(self.mesh.vertices[i as usize]) + d).into());
            }
        }
        v
    }
}

struct Run<'a>(&'a Incoherent);

impl Animation for Run<'_> {
    fn setup(&mut self) -> Vec<Edit> {
        let s = self.0;
        let mut e = vec![
            Edit::AddObject {
                key: 0,
                motion: Motion::Static,
                mesh: s.floor.clone(),
            },
            Edit::Instantiate {
                key: 0,
                object: 0,
                transform: glam::Affine3A::IDENTITY,
            },
        ];
        for c in 0..s.copies {
            // Unshared vertices in triangle order, so `exploded` can write them in order.
            let mesh = MeshData {
                vertices: s.exploded(0.0, c),
                triangles: s.mesh.triangles.clone(),
            };
            e.push(Edit::AddObject {
                key: c as u32 + 1,
                motion: Motion::Dynamic,
                mesh: Arc::new(mesh),
            });
            e.push(Edit::Instantiate {
                key: c as u32 + 1,
                object: c as u32 + 1,
                transform: glam::Affine3A::IDENTITY,
            });
        }
        e
    }
    fn frame(&mut self, f: usize, frames: usize) -> Vec<Edit> {
        let t = f as f32 / frames as f32 * DURATION;
        (0..self.0.copies)
            .map(|c| Edit::UpdateVertices(c as u32 + 1, Arc::new(self.0.exploded(t, c))))
            .collect()
    }
}

impl Scenario for Incoherent {
    fn name(&self) -> String {
        "incoherent".into()
    }
    fn describe(&self) -> String {
        format!(
            "{} exploding armadillo(s), {} triangles with unshared vertices, each its own \
             Motion::Dynamic object rebuilt every frame",
            self.copies,
            self.copies * self.mesh.triangles.len()
        )
    }
    fn motion(&self) -> MotionClass {
        MotionClass::Dynamic
    }
    fn start(&self) -> Box<dyn Animation + '_> {
        Box::new(Run(self))
    }
    fn view(&self, f: usize, frames: usize) -> View {
        let d = 9.0 + self.copies as f32 * 2.5;
        let center = Vec3::new(0.0, 1.5, 0.0);
        View {
            cam: orbit(center, d, d * 0.35, f, frames, 0.25),
            light: center + Vec3::new(-0.4, 1.0, 0.6).normalize() * (2.5 * d),
            radius: d,
        }
    }
}
