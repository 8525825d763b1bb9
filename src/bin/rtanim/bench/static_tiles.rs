//! `static`: copies of the bunny and the armadillo on a square grid, each turned at random,
//! merged into ONE static object (one build over everything, as in bench/embree_vs_rtanim.c),
//! on a ground quad. Nothing moves but the camera, which orbits the field.

use std::sync::Arc;

use glam::{Quat, Vec3};
use rtanim::io::MeshData;
use rtanim::Motion;

use super::assets::{bounds, Assets};
use super::scenario::{ground, orbit, Animation, Edit, MotionClass, Rng, Scenario, View};

pub struct StaticTiles {
    label: String,
    merged: Arc<MeshData>,
    floor: Arc<MeshData>,
    copies: usize,
    half: f32,
}

impl StaticTiles {
    /// Enough copies (alternately bunny, armadillo) to reach `target` triangles, at least one.
    pub fn new(assets: &Assets, target: usize) -> Result<Self, String> {
        let parts = [
            assets.mesh("bunny.off", 2.0)?,
            assets.mesh("armadillo.off", 2.0)?,
        ];
        let mut copies = 0;
        let mut tris = 0;
        while copies == 0 || tris < target {
            tris += parts[copies % 2].triangles.len();
            copies += 1;
        }
        let foot = parts
            .iter()
            .map(|m| {
                let (lo, hi) = bounds(&m.vertices);
                (hi - lo).x.max((hi - lo).z)
            })
            .fold(0.0f32, f32::max);
        let spacing = foot * 1.1;
        let nx = (copies as f64).sqrt().ceil() as usize;
        let nz = copies.div_ceil(nx);
        let mut merged = MeshData::default();
        merged.vertices.reserve(tris / 2 + 16);
        merged.triangles.reserve(tris);
        let mut rng = Rng(0x57A71C);
        for c in 0..copies {
            let m = &parts[c % 2];
            let off = Vec3::new(
                (c % nx) as f32 - (nx - 1) as f32 * 0.5,
                0.0,
                (c / nx) as f32 - (nz - 1) as f32 * 0.5,
            ) * spacing;
            let rot = Quat::from_rotation_y(rng.range(0.0, std::f32::consts::TAU));
            let base = merged.vertices.len() as u32;
            merged.vertices.extend(
                m.vertices
                    .iter()
                    .map(|&p| <[f32; 3]>::from(rot * Vec3::from(p) + off)),
            );
            merged
                .triangles
                .extend(m.triangles.iter().map(|t| t.map(|i| i + base)));
        }
        let half = nx.max(nz) as f32 * spacing * 0.5 + 1.0;
        Ok(Self {
            label: "static".into(),
            merged: Arc::new(merged),
            floor: Arc::new(ground(half * 1.5, 0.0)),
            copies,
            half,
        })
    }

    /// The same scene under another name: `<prefix>-<triangles>`.
    pub fn labelled(mut self, prefix: &str) -> Self {
        let t = self.triangles();
        self.label = if t >= 1_000_000 {
            format!("{prefix}-{:.1}M", t as f64 / 1e6)
        } else {
            format!("{prefix}-{}k", t / 1000)
        };
        self
    }

    pub fn triangles(&self) -> usize {
        self.merged.triangles.len()
    }
}

struct Run<'a>(&'a StaticTiles);

impl Animation for Run<'_> {
    fn setup(&mut self) -> Vec<Edit> {
        vec![
            Edit::AddObject {
                key: 0,
                motion: Motion::Static,
                mesh: self.0.floor.clone(),
            },
            Edit::AddObject {
                key: 1,
                motion: Motion::Static,
                mesh: self.0.merged.clone(),
            },
            Edit::Instantiate {
                key: 0,
                object: 0,
                transform: glam::Affine3A::IDENTITY,
            },
            Edit::Instantiate {
                key: 1,
                object: 1,
                transform: glam::Affine3A::IDENTITY,
            },
        ]
    }
    fn frame(&mut self, _f: usize, _frames: usize) -> Vec<Edit> {
        Vec::new()
    }
}

impl Scenario for StaticTiles {
    fn name(&self) -> String {
        self.label.clone()
    }
    fn describe(&self) -> String {
        format!(
            "{} copies of bunny/armadillo ({} triangles) merged into one static object on a \
             ground quad; the camera orbits",
            self.copies,
            self.triangles()
        )
    }
    fn motion(&self) -> MotionClass {
        MotionClass::Rigid
    }
    fn start(&self) -> Box<dyn Animation + '_> {
        Box::new(Run(self))
    }
    fn view(&self, f: usize, frames: usize) -> View {
        let d = self.half * 1.6 + 3.0;
        let center = Vec3::new(0.0, 0.8, 0.0);
        View {
            cam: orbit(center, d, d * 0.55, f, frames, 0.1),
            light: center + Vec3::new(-0.6, 1.0, 0.5).normalize() * (3.0 * d),
            radius: d,
        }
    }
}
