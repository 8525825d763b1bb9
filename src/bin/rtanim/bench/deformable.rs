//! `deformable`: hundreds of copies of the keyframe-animated `faerie.md2`, each at its own
//! phase of the animation, around the armadillo waving (a per-vertex sine sway growing with
//! height). Each faerie has its own vertices, so each is its own Motion::Deformable object
//! with one instance (hundreds of small refits or rebuilds per frame, run in parallel across
//! objects by end_frame); the armadillo is one more deformable object. The strategy under test
//! applies to all of them.

use std::f32::consts::{FRAC_PI_2, TAU};
use std::sync::Arc;

use glam::{Affine3A, Quat, Vec3};
use rtanim::io::MeshData;
use rtanim::Motion;

use super::assets::{bounds, Assets};
use super::scenario::{ground, orbit, Animation, Edit, MotionClass, Rng, Scenario, View};

/// Seconds of animation over the whole run: the faeries play 20 keyframes (MD2 at 10 fps).
const DURATION: f32 = 2.0;
const FAERIE_HEIGHT: f32 = 1.0;

pub struct Deformable {
    faerie: rtanim::io::Animation,
    /// Object-space z-up faerie to world: scale, z-up to y-up, feet on the ground.
    faerie_fit: (f32, f32),
    places: Vec<(Vec3, f32, f32)>,
    armadillo: Arc<MeshData>,
    floor: Arc<MeshData>,
    half: f32,
}

impl Deformable {
    /// `target` triangles in all (the armadillo and as many faeries as fit, at least 1).
    pub fn new(assets: &Assets, target: usize) -> Result<Self, String> {
        let faerie =
            rtanim::io::load_animation(assets.path("faerie.md2")).map_err(|e| e.to_string())?;
        let armadillo = assets.mesh("armadillo.off", 3.0)?;
        let mut v = Vec::new();
        faerie.vertices_at(0.0, &mut v);
        let (lo, hi) = bounds(&v);
        let scale = FAERIE_HEIGHT / (hi.z - lo.z).max(1e-6);
        let count = (target.saturating_sub(armadillo.triangles.len())
            / faerie.triangles.len().max(1))
        .max(1);
        let mut rng = Rng(0xFAE);
        // A sunflower spiral around the armadillo: even spacing at any count.
        let places: Vec<(Vec3, f32, f32)> = (0..count)
            .map(|i| {
                let r = 2.0 + 0.75 * (i as f32).sqrt();
                let a = i as f32 * 2.399_963;
                let phase = (i as f32 * 0.618_034).fract() * faerie.duration();
                (
                    Vec3::new(r * a.cos(), 0.0, r * a.sin()),
                    rng.range(0.0, TAU),
                    phase,
                )
            })
            .collect();
        let half = 2.0 + 0.75 * (count as f32).sqrt() + 1.0;
        Ok(Self {
            faerie_fit: (scale, -lo.z * scale),
            faerie,
            places,
            armadillo,
            floor: Arc::new(ground(half + 4.0, 0.0)),
            half,
        })
    }

    fn faerie_at(&self, i: usize, t: f32) -> Arc<Vec<[f32; 3]>> {
        let mut v = Vec::with_capacity(self.faerie.vertex_count());
        self.faerie.vertices_at(t + self.places[i].2, &mut v);
        Arc::new(v)
    }

    fn wave(&self, t: f32) -> Arc<Vec<[f32; 3]>> {
        Arc::new(
            self.armadillo
                .vertices
                .iter()
                .map(|p| {
                    let h = p[1] / 3.0;
                    let s = 0.35 * h * h * (2.5 * p[1] - 5.0 * t).sin();
                    [
                        p[0] + s,
                        p[1],
                        p[2] + 0.4 * s * (1.7 * p[1] - 3.0 * t).cos(),
                    ]
                })
                .collect(),
        )
    }
}

struct Run<'a>(&'a Deformable);

impl Animation for Run<'_> {
    fn setup(&mut self) -> Vec<Edit> {
        let s = self.0;
        let arm = MeshData {
            vertices: s.wave(0.0).to_vec(),
            triangles: s.armadillo.triangles.clone(),
        };
        let mut e = vec![
            Edit::AddObject {
                key: 0,
                motion: Motion::Static,
                mesh: s.floor.clone(),
            },
            Edit::Instantiate {
                key: 0,
                object: 0,
                transform: Affine3A::IDENTITY,
            },
            Edit::AddObject {
                key: 1,
                motion: Motion::Deformable,
                mesh: Arc::new(arm),
            },
            Edit::Instantiate {
                key: 1,
                object: 1,
                transform: Affine3A::IDENTITY,
            },
        ];
        let (scale, lift) = s.faerie_fit;
        for (i, &(pos, yaw, _)) in s.places.iter().enumerate() {
            let key = i as u32 + 2;
            let mesh = MeshData {
                vertices: s.faerie_at(i, 0.0).to_vec(),
                triangles: s.faerie.triangles.clone(),
            };
            e.push(Edit::AddObject {
                key,
                motion: Motion::Deformable,
                mesh: Arc::new(mesh),
            });
            let rot = Quat::from_rotation_y(yaw) * Quat::from_rotation_x(-FRAC_PI_2);
            e.push(Edit::Instantiate {
                key,
                object: key,
                transform: Affine3A::from_scale_rotation_translation(
                    Vec3::splat(scale),
                    rot,
                    pos + Vec3::Y * lift,
                ),
            });
        }
        e
    }

    fn frame(&mut self, f: usize, frames: usize) -> Vec<Edit> {
        let s = self.0;
        let t = f as f32 / frames as f32 * DURATION;
        let mut e = vec![Edit::UpdateVertices(1, s.wave(t))];
        e.extend(
            (0..s.places.len()).map(|i| Edit::UpdateVertices(i as u32 + 2, s.faerie_at(i, t))),
        );
        e
    }
}

impl Scenario for Deformable {
    fn name(&self) -> String {
        "deformable".into()
    }
    fn describe(&self) -> String {
        format!(
            "{} faerie.md2 copies ({} triangles each, each its own deformable object at its own \
             keyframe phase) around a waving armadillo ({} triangles, deformable): {} triangles",
            self.places.len(),
            self.faerie.triangles.len(),
            self.armadillo.triangles.len(),
            self.places.len() * self.faerie.triangles.len() + self.armadillo.triangles.len()
        )
    }
    fn motion(&self) -> MotionClass {
        MotionClass::Deformable
    }
    fn start(&self) -> Box<dyn Animation + '_> {
        Box::new(Run(self))
    }
    fn view(&self, f: usize, frames: usize) -> View {
        let d = self.half * 1.3 + 3.0;
        let center = Vec3::new(0.0, 1.0, 0.0);
        View {
            cam: orbit(center, d, d * 0.45, f, frames, 0.15),
            light: center + Vec3::new(-0.5, 1.0, 0.4).normalize() * (2.5 * d),
            radius: d,
        }
    }
}
