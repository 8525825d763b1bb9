//! The rays every engine traces: one primary ray per pixel from the scenario's camera, their
//! tile orders for packets, and the secondary rays made from one engine's primary hits (a
//! shadow ray to the light and one cosine-weighted diffuse bounce per hit, with a per-pixel
//! seed so a ray never depends on how many hits came before it).

use glam::Vec3;
use rtanim::Ray;

use super::scenario::View;

/// An engine-neutral hit: the scenario's instance key (MISS on a miss) and the triangle.
#[derive(Clone, Copy, Debug)]
pub struct HitRec {
    pub t: f32,
    pub inst: u32,
    pub prim: u32,
    /// World-space geometric normal (only rtanim fills it; it seeds the secondary rays).
    pub normal: Vec3,
}

pub const MISS: u32 = u32::MAX;

impl HitRec {
    pub const NONE: HitRec = HitRec {
        t: f32::INFINITY,
        inst: MISS,
        prim: MISS,
        normal: Vec3::ZERO,
    };
    pub fn is_hit(&self) -> bool {
        self.inst != MISS
    }
    /// Instance and triangle in one word, for comparing engines.
    pub fn id(&self) -> u64 {
        if self.is_hit() {
            ((self.inst as u64) << 32) | self.prim as u64
        } else {
            u64::MAX
        }
    }
}

/// Pixel indices grouped into square tiles (row-major tiles, row-major within a tile).
pub struct Tiles {
    pub order: Vec<u32>,
    /// Start of each tile in `order`, plus the end.
    pub starts: Vec<usize>,
}

impl Tiles {
    pub fn new(w: usize, h: usize, t: usize) -> Self {
        let mut order = Vec::with_capacity(w * h);
        let mut starts = vec![0];
        for ty in (0..h).step_by(t) {
            for tx in (0..w).step_by(t) {
                for y in ty..(ty + t).min(h) {
                    for x in tx..(tx + t).min(w) {
                        order.push((y * w + x) as u32);
                    }
                }
                starts.push(order.len());
            }
        }
        Self { order, starts }
    }
    pub fn iter(&self) -> impl Iterator<Item = &[u32]> {
        self.starts.windows(2).map(|s| &self.order[s[0]..s[1]])
    }
}

/// One ray per pixel, row by row; unit directions.
pub fn primary(view: &View, w: usize, h: usize) -> Vec<Ray> {
    let cam = &view.cam;
    let fwd = (cam.target - cam.eye).normalize();
    let right = fwd.cross(Vec3::Y).normalize();
    let up = right.cross(fwd);
    let scale = (cam.fov_deg.to_radians() * 0.5).tan();
    let aspect = w as f32 / h as f32;
    let mut rays = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let sx = ((x as f32 + 0.5) / w as f32 * 2.0 - 1.0) * scale * aspect;
            let sy = (1.0 - (y as f32 + 0.5) / h as f32 * 2.0) * scale;
            rays.push(Ray::new(cam.eye, (fwd + sx * right + sy * up).normalize()));
        }
    }
    rays
}

fn hash(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Shadow and diffuse rays from every primary hit, in pixel order. Offsets are relative to the
/// scene size so that rays do not find the surface they start on.
pub fn secondary(view: &View, prim: &[Ray], hits: &[HitRec], frame: usize) -> (Vec<Ray>, Vec<Ray>) {
    let eps = 1e-4 * view.radius;
    let mut shadow = Vec::new();
    let mut diffuse = Vec::new();
    for (i, (r, h)) in prim.iter().zip(hits).enumerate() {
        if !h.is_hit() {
            continue;
        }
        let p = r.org + r.dir * h.t;
        let mut n = h.normal;
        if n.dot(r.dir) > 0.0 {
            n = -n;
        }
        let to_light = view.light - p;
        let dist = to_light.length();
        let mut s = Ray::new(p, to_light / dist);
        s.tnear = eps;
        s.tfar = dist;
        shadow.push(s);
        let z = hash(((frame as u64) << 40) ^ i as u64 ^ 0xD1FF_05E5);
        let u1 = (z >> 40) as f32 / 16_777_216.0;
        let u2 = ((z >> 16) & 0xFF_FFFF) as f32 / 16_777_216.0;
        let (rr, phi) = (u1.sqrt(), std::f32::consts::TAU * u2);
        let t1 = if n.x.abs() > 0.5 { Vec3::Y } else { Vec3::X };
        let bx = t1.cross(n).normalize();
        let by = n.cross(bx);
        let d = (bx * (rr * phi.cos()) + by * (rr * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt())
            .normalize();
        let mut q = Ray::new(p, d);
        q.tnear = eps;
        diffuse.push(q);
    }
    (shadow, diffuse)
}
