//! A small renderer over a committed frame: a pinhole camera, primary rays in 8x8 packets,
//! Lambert shading and a shadow ray per hit, spread over threads of the caller's choosing.

use glam::Vec3;
use indicatif::ProgressBar;
use rtanim::{Frame, Hit, Ray};

use crate::args::Size;

pub struct Camera {
    pub eye: Vec3,
    pub target: Vec3,
    pub fov_deg: f32,
}

pub struct Image {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<[u8; 3]>,
    pub hits: usize,
    pub rays: usize,
}

pub const TILE: usize = 8;

fn palette(object: u32) -> Vec3 {
    const P: [[f32; 3]; 6] = [
        [0.85, 0.85, 0.8],
        [0.9, 0.45, 0.3],
        [0.35, 0.6, 0.9],
        [0.95, 0.8, 0.3],
        [0.5, 0.85, 0.45],
        [0.8, 0.4, 0.8],
    ];
    Vec3::from(P[object as usize % P.len()])
}

/// Renders `frame` with a point light; rows of tiles are shared among `threads` threads, and
/// `pb` advances by one per finished row of tiles.
pub fn render(
    frame: &Frame,
    cam: &Camera,
    light: Vec3,
    size: Size,
    threads: usize,
    pb: &ProgressBar,
) -> Image {
    let Size { width, height } = size;
    let fwd = (cam.target - cam.eye).normalize();
    let right = fwd.cross(Vec3::Y).normalize();
    let up = right.cross(fwd);
    let scale = (cam.fov_deg.to_radians() * 0.5).tan();
    let aspect = width as f32 / height as f32;
    let mut rgb = vec![[0u8; 3]; width * height];
    let tiles_y = height.div_ceil(TILE);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let counts = std::sync::Mutex::new((0usize, 0usize));
    let rows: Vec<std::sync::Mutex<&mut [[u8; 3]]>> = rgb
        .chunks_mut(width * TILE)
        .map(std::sync::Mutex::new)
        .collect();
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| loop {
                let ty = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if ty >= tiles_y {
                    break;
                }
                let mut row = rows[ty].lock().unwrap();
                let (mut hits, mut rays) = (0, 0);
                for tx in 0..width.div_ceil(TILE) {
                    let mut primary = Vec::with_capacity(TILE * TILE);
                    let mut pix = Vec::with_capacity(TILE * TILE);
                    for y in ty * TILE..((ty + 1) * TILE).min(height) {
                        for x in tx * TILE..((tx + 1) * TILE).min(width) {
                            let sx = ((x as f32 + 0.5) / width as f32 * 2.0 - 1.0) * scale * aspect;
                            let sy = (1.0 - (y as f32 + 0.5) / height as f32 * 2.0) * scale;
                            primary.push(Ray::new(cam.eye, fwd + sx * right + sy * up));
                            pix.push((x, y - ty * TILE));
                        }
                    }
                    let mut ph = vec![Hit::MISS; primary.len()];
                    frame
                        .intersect_packet(&primary, &mut ph)
                        .expect("tile fits a packet");
                    // Shadow rays toward the light from every hit point.
                    let shadow: Vec<Ray> = primary
                        .iter()
                        .zip(&ph)
                        .map(|(r, h)| {
                            let p = r.org + r.dir * h.t;
                            let to_light = light - p;
                            let mut s = Ray::new(p, to_light);
                            s.tnear = 1e-4;
                            s.tfar = if h.is_hit() { 1.0 - 1e-4 } else { -1.0 };
                            s
                        })
                        .collect();
                    let mut occ = vec![false; shadow.len()];
                    frame
                        .occluded_packet(&shadow, &mut occ)
                        .expect("tile fits a packet");
                    rays += primary.len() + ph.iter().filter(|h| h.is_hit()).count();
                    for (i, &(x, y)) in pix.iter().enumerate() {
                        let h = &ph[i];
                        let c = if h.is_hit() {
                            hits += 1;
                            let n = if h.normal.dot(primary[i].dir) > 0.0 {
                                -h.normal
                            } else {
                                h.normal
                            };
                            let l = shadow[i].dir.normalize();
                            let diffuse = if occ[i] { 0.0 } else { n.dot(l).max(0.0) };
                            palette(h.object_id) * (0.15 + 0.85 * diffuse)
                        } else {
                            let t = 0.5 * (primary[i].dir.normalize().y + 1.0);
                            Vec3::new(0.55, 0.65, 0.8).lerp(Vec3::new(0.2, 0.3, 0.55), t)
                        };
                        let c = c.clamp(Vec3::ZERO, Vec3::ONE) * 255.0;
                        row[y * width + x] = [c.x as u8, c.y as u8, c.z as u8];
                    }
                }
                let mut c = counts.lock().unwrap();
                c.0 += hits;
                c.1 += rays;
                pb.inc(1);
            });
        }
    });
    drop(rows);
    let (hits, rays) = *counts.lock().unwrap();
    Image {
        width,
        height,
        rgb,
        hits,
        rays,
    }
}
