//! `rtanim render FILE|SCENARIO`: one image of a mesh file or of a bench scenario at a frame,
//! shaded with shadows by the demo's renderer.

use std::path::Path;
use std::sync::Arc;

use glam::{Affine3A, Vec3};
use rtanim::io::MeshData;
use rtanim::Motion;

use crate::bench::assets::{bounds, scenes_dir, Assets};
use crate::bench::options::{Options as BenchOptions, SCENARIOS};
use crate::bench::pipeline::{PipeError, Pipeline};
use crate::bench::scenario::{ground, Edit};
use crate::bench::RtanimPipe;
use crate::render::{render, Camera};

pub const USAGE: &str = "\
usage: rtanim render FILE|SCENARIO [--frame N] [--frames N] [--size WxH]
                     [--camera ex,ey,ez,tx,ty,tz] [--fov DEG] [--out FILE.png]
                     [--quick] [--scale TRIS] [--scenes DIR] [--no-ground]
  FILE       a mesh file (.off .obj .ply .md2 .gltf .glb), framed automatically, on a
             ground quad
  SCENARIO   a bench scenario (static, hierarchical, hierarchical-100k, deformable,
             incoherent, topology) at frame N of --frames (default 12, as the bench);
             --quick and --scale size it as in the bench";

pub struct Options {
    what: String,
    frame: usize,
    frames: usize,
    width: usize,
    height: usize,
    camera: Option<(Vec3, Vec3)>,
    fov: Option<f32>,
    out: String,
    ground: bool,
    bench: Vec<String>,
}

pub fn parse(args: &[String]) -> Result<Options, String> {
    let mut o = Options {
        what: String::new(),
        frame: 0,
        frames: 12,
        width: 640,
        height: 360,
        camera: None,
        fov: None,
        out: "out/render.png".into(),
        ground: true,
        bench: Vec::new(),
    };
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut val = || it.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--frame" => o.frame = val()?.parse().map_err(|_| "bad --frame")?,
            "--frames" => o.frames = val()?.parse().map_err(|_| "bad --frames")?,
            "--size" => {
                let v = val()?;
                let (w, h) = v.split_once('x').ok_or("--size is WxH")?;
                o.width = w.parse().map_err(|_| "bad width")?;
                o.height = h.parse().map_err(|_| "bad height")?;
            }
            "--camera" => {
                let v: Vec<f32> = val()?
                    .split(',')
                    .map(|s| s.trim().parse::<f32>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| "--camera is ex,ey,ez,tx,ty,tz")?;
                if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
                    return Err("--camera is six finite numbers: ex,ey,ez,tx,ty,tz".into());
                }
                o.camera = Some((Vec3::new(v[0], v[1], v[2]), Vec3::new(v[3], v[4], v[5])));
            }
            "--fov" => {
                let f: f32 = val()?.parse().map_err(|_| "bad --fov")?;
                if !(f > 0.0 && f < 180.0) {
                    return Err("--fov is in (0, 180) degrees".into());
                }
                o.fov = Some(f);
            }
            "--out" => o.out = val()?.clone(),
            "--no-ground" => o.ground = false,
            "-h" | "--help" => return Err(String::new()),
            "--quick" => o.bench.push(a.clone()),
            "--scale" | "--scenes" => {
                let v = val()?.clone();
                o.bench.extend([a.clone(), v]);
            }
            s if s.starts_with("--") => return Err(format!("unknown option {a}")),
            s if o.what.is_empty() => o.what = s.to_string(),
            s => return Err(format!("unexpected argument {s}")),
        }
    }
    if o.what.is_empty() {
        return Err("name a mesh file or a scenario".into());
    }
    if o.width == 0 || o.height == 0 || o.width * o.height > 16 << 20 || o.frames == 0 {
        return Err("size and frames must be positive (the image at most 16 Mpixels)".into());
    }
    if let Some((e, t)) = o.camera {
        if (t - e).length() < 1e-6 || (t - e).normalize().cross(Vec3::Y).length() < 1e-4 {
            return Err(
                "--camera: eye and target must differ and not lie on one vertical line".into(),
            );
        }
    }
    Ok(o)
}

/// Any format the library reads (OFF, OBJ, PLY, MD2's first frame, glTF at t = 0).
fn load(path: &Path) -> Result<MeshData, String> {
    rtanim::io::load_mesh(path).map_err(|e| e.to_string())
}

fn err(e: PipeError) -> String {
    e.to_string()
}

pub fn run(o: Options) -> Result<(), String> {
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    let base = o.what.split('-').next().unwrap_or("");
    let mut pipe = RtanimPipe::new(crate::bench::default_config()).map_err(err)?;
    let (cam, light, what) = if SCENARIOS.contains(&base) && !Path::new(&o.what).exists() {
        let mut bargs = o.bench.clone();
        bargs.extend(["--frames".to_string(), o.frames.to_string()]);
        let bo = BenchOptions::parse(&bargs)?;
        let assets = Assets::new(scenes_dir(bo.scenes.as_deref())?);
        let all = crate::bench::scenarios_named(base, &bo, &assets)?;
        let names: Vec<String> = all.iter().map(|s| s.name()).collect();
        let sc = all
            .iter()
            .find(|s| s.name() == o.what)
            .or_else(|| all.first().filter(|_| o.what == base))
            .ok_or_else(|| format!("no scenario '{}' (there are: {})", o.what, names.join(", ")))?;
        if o.frame > o.frames {
            return Err(format!("--frame {} is past --frames {}", o.frame, o.frames));
        }
        let mut anim = sc.start();
        pipe.apply(&anim.setup()).map_err(err)?;
        pipe.commit().map_err(err)?;
        for f in 1..=o.frame {
            pipe.apply(&anim.frame(f, o.frames)).map_err(err)?;
            pipe.commit().map_err(err)?;
        }
        let v = sc.view(o.frame, o.frames);
        (
            v.cam,
            v.light,
            format!("{} frame {} of {}", sc.name(), o.frame, o.frames),
        )
    } else {
        let mesh = load(Path::new(&o.what))?;
        if mesh.triangles.is_empty() {
            return Err(format!("{}: no triangles", o.what));
        }
        let (lo, hi) = bounds(&mesh.vertices);
        let center = (lo + hi) * 0.5;
        let radius = ((hi - lo).length() * 0.5).max(1e-6);
        let mut edits = vec![
            Edit::AddObject {
                key: 0,
                motion: Motion::Static,
                mesh: Arc::new(mesh),
            },
            Edit::Instantiate {
                key: 0,
                object: 0,
                transform: Affine3A::IDENTITY,
            },
        ];
        if o.ground {
            let mut g = ground(radius * 4.0, 0.0);
            for v in &mut g.vertices {
                *v = (Vec3::from(*v) + Vec3::new(center.x, lo.y - radius * 1e-3, center.z)).into();
            }
            edits.push(Edit::AddObject {
                key: 1,
                motion: Motion::Static,
                mesh: Arc::new(g),
            });
            edits.push(Edit::Instantiate {
                key: 1,
                object: 1,
                transform: Affine3A::IDENTITY,
            });
        }
        pipe.apply(&edits).map_err(err)?;
        pipe.commit().map_err(err)?;
        let dir = Vec3::new(-0.35, -0.45, -1.0).normalize();
        let half = 20f32.to_radians();
        let cam = Camera {
            eye: center - dir * (radius / half.sin() * 0.85),
            target: center,
            fov_deg: 40.0,
        };
        let light = center + Vec3::new(-0.6, 1.0, 0.5).normalize() * (3.0 * radius);
        (cam, light, o.what.clone())
    };
    let cam = match o.camera {
        Some((eye, target)) => Camera {
            eye,
            target,
            fov_deg: o.fov.unwrap_or(cam.fov_deg),
        },
        None => Camera {
            fov_deg: o.fov.unwrap_or(cam.fov_deg),
            ..cam
        },
    };
    let start = std::time::Instant::now();
    let img = render(pipe.frame(), &cam, light, o.width, o.height, threads);
    let ms = start.elapsed().as_secs_f64() * 1e3;
    if let Some(dir) = Path::new(&o.out)
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
    {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    let buf: Vec<u8> = img.rgb.iter().flatten().copied().collect();
    image::save_buffer(
        &o.out,
        &buf,
        img.width as u32,
        img.height as u32,
        image::ColorType::Rgb8,
    )
    .map_err(|e| format!("{}: {e}", o.out))?;
    println!(
        "rtanim render: {what}: {}x{} in {ms:.1} ms on {threads} threads ({} rays, {} hits); \
         camera {:?} -> {:?}, fov {}; wrote {}",
        o.width, o.height, img.rays, img.hits, cam.eye, cam.target, cam.fov_deg, o.out
    );
    Ok(())
}
