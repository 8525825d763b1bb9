//! Test helpers every engine's tests share: a deterministic generator, random meshes, and
//! the brute-force reference.

use crate::geometry::{intersect_triangle, TriangleMesh};
use crate::math::{RayPre, Vec3};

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
