//! Test helpers every engine's tests share: a deterministic generator, random meshes, and
//! the brute-force reference.

use crate::geometry::{intersect_triangle, TriangleMesh};
use crate::math::{RayPre, Vec3};
use glam::DVec3;

/// Small deterministic generator (xorshift) so tests need no dependency and repeat exactly.
pub(crate) struct Rng(pub(crate) u64);
impl Rng {
    pub fn next_f32(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
    pub fn vec(&mut self) -> Vec3 {
        Vec3::new(self.next_f32(), self.next_f32(), self.next_f32())
    }
}

pub(crate) fn random_mesh(n: usize, seed: u64) -> TriangleMesh {
    let mut rng = Rng(seed);
    let mut v = Vec::new();
    let mut t = Vec::new();
    for i in 0..n {
        let c = rng.vec() * 10.0;
        for _ in 0..3 {
            v.push(c + (rng.vec() - 0.5) * 0.8);
        }
        let b = 3 * i as u32;
        t.push([b, b + 1, b + 2]);
    }
    TriangleMesh::new(v, t.into())
}

pub(crate) fn pool() -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
}

/// The closest hit by testing every triangle: the independent reference.
pub(crate) fn brute(mesh: &TriangleMesh, r: &RayPre) -> Option<(f32, u32)> {
    let mut best: Option<(f32, u32)> = None;
    for p in 0..mesh.len() as u32 {
        let [a, b, c] = mesh.triangle(p);
        let tfar = best.map_or(f32::INFINITY, |b| b.0);
        if let Some(h) = intersect_triangle(r, a, b, c, 0.0, tfar) {
            best = Some((h.t, p));
        }
    }
    best
}

/// Floors and walls of a room, as a grid of axis-aligned quads at integer positions: planar
/// triangles lying exactly in split planes, and edges shared along them.
pub(crate) fn room_mesh(n: usize) -> TriangleMesh {
    let mut v = Vec::new();
    let mut t = Vec::new();
    let mut quad = |p: [Vec3; 4]| {
        let b = v.len() as u32;
        v.extend(p);
        t.push([b, b + 1, b + 2]);
        t.push([b, b + 2, b + 3]);
    };
    for i in 0..n {
        for j in 0..n {
            let (x, y) = (i as f32, j as f32);
            for z in [0.0, n as f32 / 2.0] {
                quad([
                    Vec3::new(x, y, z),
                    Vec3::new(x + 1.0, y, z),
                    Vec3::new(x + 1.0, y + 1.0, z),
                    Vec3::new(x, y + 1.0, z),
                ]);
            }
            quad([
                Vec3::new(0.0, x, y),
                Vec3::new(0.0, x + 1.0, y),
                Vec3::new(0.0, x + 1.0, y + 1.0),
                Vec3::new(0.0, x, y + 1.0),
            ]);
        }
    }
    TriangleMesh::new(v, t.into())
}

/// Whether a triangle overlaps a closed box: the separating-axis test (Akenine-Möller 2001)
/// in double precision, independent of the builder's clipping.
pub(crate) fn overlaps(tri: &[Vec3; 3], lo: DVec3, hi: DVec3) -> bool {
    let c = (lo + hi) * 0.5;
    let h = (hi - lo) * 0.5;
    let v = tri.map(|p| p.as_dvec3() - c);
    let separated = |a: DVec3| {
        let p = v.map(|q| q.dot(a));
        let r = h.dot(a.abs());
        p.iter().cloned().fold(f64::INFINITY, f64::min) > r
            || p.iter().cloned().fold(f64::NEG_INFINITY, f64::max) < -r
    };
    let e = [v[1] - v[0], v[2] - v[1], v[0] - v[2]];
    let axes = [DVec3::X, DVec3::Y, DVec3::Z];
    if axes.iter().any(|&a| separated(a)) || separated(e[0].cross(e[1])) {
        return false;
    }
    !e.iter()
        .any(|&ei| axes.iter().any(|&a| separated(a.cross(ei))))
}
