//! The built-in animated scene: a static ground, rigid tori orbiting (instances moved with
//! `set_transform`, top level rebuilt per frame), a waving flag (deformable: refit) and an
//! exploding sphere (dynamic: rebuilt every frame). Renders with shadows, writes an animated
//! GIF and prints the per-frame table.

use std::time::Instant;

use glam::{Affine3A, Quat, Vec3};
use indicatif::ProgressBar;
use rtanim::geometry::shapes;
use rtanim::io::MeshData;
use rtanim::{AccelKind, Motion, ObjectId, Scene};

use crate::args::{parse_positive, parse_size, Size};
use crate::render::{render, Camera, Image};

/// `rtanim demo`'s options.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Animated frames
    #[arg(long, value_name = "N", default_value = "36", value_parser = parse_positive)]
    pub frames: usize,
    /// Image size
    #[arg(long, value_name = "WxH", default_value = "480x270", value_parser = parse_size)]
    pub size: Size,
    /// The animated GIF
    #[arg(long, value_name = "FILE.gif", default_value = "out/demo.gif")]
    pub out: String,
    /// Also write each frame as a PNG in DIR
    #[arg(long, value_name = "DIR")]
    pub png: Option<String>,
}

fn add(scene: &mut Scene, motion: Motion, mesh: &MeshData) -> Result<ObjectId, rtanim::Error> {
    let id = scene.begin_object(AccelKind::Bvh, motion)?;
    scene.push_triangles(&mesh.vertices, &mesh.triangles)?;
    scene.end_object()?;
    Ok(id)
}

/// Flag vertices at time `t`: a travelling wave whose amplitude grows away from the pole.
fn wave(flag: &MeshData, t: f32) -> Vec<[f32; 3]> {
    flag.vertices
        .iter()
        .map(|p| {
            [
                p[0],
                p[1],
                0.35 * (p[0] / 6.0) * (p[0] * 1.6 - 5.0 * t).sin(),
            ]
        })
        .collect()
}

/// Exploded sphere at time `t`: each triangle flies along its normal and falls.
fn explode(sphere: &MeshData, t: f32) -> Vec<[f32; 3]> {
    let mut v = sphere.vertices.clone();
    for tri in &sphere.triangles {
        let [a, b, c] = tri.map(|i| Vec3::from(sphere.vertices[i as usize]));
        let n = (a + b + c).normalize_or_zero();
        let speed = 1.5 + (n.x * 7.0).sin().abs();
        let d = n * speed * t - Vec3::Y * 2.0 * t * t;
        for &i in tri {
            v[i as usize] = (Vec3::from(v[i as usize]) + d).into();
        }
    }
    v
}

pub fn run(o: &Args) -> Result<(), Box<dyn std::error::Error>> {
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    let mut scene = Scene::new(0)?;
    let ground = shapes::grid(1, 1, 40.0, 40.0);
    let torus = shapes::torus(64, 24, 0.8, 0.3);
    let flag = shapes::grid(48, 24, 6.0, 3.0);
    let sphere = shapes::unshared(&shapes::sphere(48, 1.0));

    let g = add(&mut scene, Motion::Static, &ground)?;
    let tor = add(&mut scene, Motion::Static, &torus)?;
    let fl = add(&mut scene, Motion::Deformable, &flag)?;
    let sp = add(&mut scene, Motion::Dynamic, &sphere)?;

    let m = scene.matrices();
    m.load_identity();
    m.translate(Vec3::new(-20.0, 0.0, 20.0))?;
    m.rotate(-90.0, Vec3::X)?;
    scene.instantiate(g)?;
    let tori: Vec<_> = (0..6)
        .map(|_| scene.instantiate(tor))
        .collect::<Result<_, _>>()?;
    let m = scene.matrices();
    m.load_identity();
    m.translate(Vec3::new(-5.0, 0.4, -3.0))?;
    scene.instantiate(fl)?;
    m_reset_and(&mut scene, Vec3::new(3.5, 2.0, -2.0))?;
    scene.instantiate(sp)?;

    let cam = Camera {
        eye: Vec3::new(0.0, 5.5, 13.0),
        target: Vec3::new(0.0, 1.2, 0.0),
        fov_deg: 50.0,
    };
    let light = Vec3::new(6.0, 14.0, 9.0);
    println!(
        "rtanim demo: {} frames at {}x{}, {} tracing threads",
        o.frames, o.size.width, o.size.height, threads
    );
    println!(
        "  ground: static BVH | 6 orbiting tori: one static BVH, instances moved per frame | \
         flag: deformable, refit | exploding sphere: dynamic, rebuilt"
    );
    println!(
        "{:>5} {:>10} {:>10} {:>9} {:>8} {:>10}",
        "frame", "update ms", "trace ms", "Mrays/s", "hits", "triangles"
    );
    let mut images: Vec<Image> = Vec::new();
    let mut totals = (0.0f64, 0.0f64, 0usize);
    for f in 0..o.frames {
        let t = f as f32 / o.frames as f32 * 2.0;
        let start = Instant::now();
        for (i, &inst) in tori.iter().enumerate() {
            let a = t * 1.3 + i as f32 * std::f32::consts::TAU / 6.0;
            let place = Affine3A::from_rotation_translation(
                Quat::from_rotation_x(a * 2.0) * Quat::from_rotation_z(0.5),
                Vec3::new(4.0 * a.cos(), 1.2 + 0.4 * (a * 3.0).sin(), 4.0 * a.sin()),
            );
            scene.set_transform(inst, place)?;
        }
        scene.update_vertices(fl, &wave(&flag, t))?;
        scene.update_vertices(sp, &explode(&sphere, (t - 0.3).max(0.0)))?;
        let frame = scene.end_frame()?;
        let update = start.elapsed().as_secs_f64() * 1e3;
        let start = Instant::now();
        let img = render(&frame, &cam, light, o.size, threads, &ProgressBar::hidden());
        let trace = start.elapsed().as_secs_f64() * 1e3;
        let tris = ground.triangles.len()
            + 6 * torus.triangles.len()
            + flag.triangles.len()
            + sphere.triangles.len();
        println!(
            "{:>5} {:>10.2} {:>10.2} {:>9.2} {:>8} {:>10}",
            f,
            update,
            trace,
            img.rays as f64 / trace / 1e3,
            img.hits,
            tris
        );
        totals = (totals.0 + update, totals.1 + trace, totals.2 + img.rays);
        images.push(img);
    }
    println!(
        "total: update {:.1} ms, trace {:.1} ms, {:.2} Mrays/s (primary + shadow rays)",
        totals.0,
        totals.1,
        totals.2 as f64 / totals.1 / 1e3
    );
    write_gif(&o.out, &images)?;
    println!("wrote {}", o.out);
    if let Some(dir) = &o.png {
        std::fs::create_dir_all(dir)?;
        for (i, img) in images.iter().enumerate() {
            let buf: Vec<u8> = img.rgb.iter().flatten().copied().collect();
            let path = format!("{dir}/frame_{i:03}.png");
            image::save_buffer(
                &path,
                &buf,
                img.width as u32,
                img.height as u32,
                image::ColorType::Rgb8,
            )?;
        }
        println!("wrote {} PNG frames to {dir}", images.len());
    }
    Ok(())
}

fn m_reset_and(scene: &mut Scene, t: Vec3) -> Result<(), rtanim::Error> {
    let m = scene.matrices();
    m.load_identity();
    m.translate(t)
}

fn write_gif(path: &str, images: &[Image]) -> Result<(), Box<dyn std::error::Error>> {
    use image::codecs::gif::{GifEncoder, Repeat};
    use image::{Delay, Frame, RgbaImage};
    if let Some(dir) = std::path::Path::new(path)
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
    {
        std::fs::create_dir_all(dir)?;
    }
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut enc = GifEncoder::new_with_speed(file, 10);
    enc.set_repeat(Repeat::Infinite)?;
    for img in images {
        let mut rgba = RgbaImage::new(img.width as u32, img.height as u32);
        for (p, c) in rgba.pixels_mut().zip(&img.rgb) {
            *p = image::Rgba([c[0], c[1], c[2], 255]);
        }
        enc.encode_frame(Frame::from_parts(
            rgba,
            0,
            0,
            Delay::from_numer_denom_ms(60, 1),
        ))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn demo(args: &[&str]) -> Result<Args, clap::Error> {
        crate::args::parse_only("rtanim demo", args)
    }

    #[test]
    fn options() {
        let a = demo(&[]).unwrap();
        assert_eq!((a.frames, a.size.width, a.size.height), (36, 480, 270));
        assert_eq!((a.out.as_str(), a.png.as_deref()), ("out/demo.gif", None));
        let b = demo(&[
            "--frames=6",
            "--size",
            "64x48",
            "--out=/tmp/d.gif",
            "--png",
            "/tmp/p",
        ])
        .unwrap();
        assert_eq!((b.frames, b.size.width, b.size.height), (6, 64, 48));
        assert_eq!(
            (b.out.as_str(), b.png.as_deref()),
            ("/tmp/d.gif", Some("/tmp/p"))
        );
        for bad in [
            &["--frames", "0"][..],
            &["--size=4096x8192"],
            &["--gif", "x"],
        ] {
            assert_eq!(demo(bad).expect_err("bad usage").exit_code(), 2, "{bad:?}");
        }
    }
}
