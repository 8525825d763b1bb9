//! `rtanim render FILE|SCENARIO`: one image of a mesh file or of a bench scenario at a frame,
//! shaded with shadows by the demo's renderer.

use std::path::Path;
use std::sync::Arc;

use glam::{Affine3A, Vec3};
use rtanim::io::MeshData;
use rtanim::Motion;

use crate::args::{parse_positive, parse_size, ScenarioSizing, Size};
use crate::bench::assets::{bounds, scenes_dir, Assets};
use crate::bench::options::SCENARIOS;
use crate::bench::pipeline::{PipeError, Pipeline};
use crate::bench::progress::progress;
use crate::bench::scenario::{ground, Edit};
use crate::bench::RtanimPipe;
use crate::render::{render, Camera, TILE};

const AFTER: &str = "\
FILE|SCENARIO is a mesh file (.off .obj .ply .md2 .gltf .glb), framed automatically on a ground
quad, or a bench scenario (static, hierarchical, hierarchical-100k, deformable, incoherent,
topology) at frame N of --frames, sized by --quick and --scale as in the bench.

Examples:
  rtanim render ../shared/scenes/bunny.off --out bunny.png
  rtanim render deformable --frame 8 --out out/deformable.png";

/// `rtanim render`'s options.
#[derive(clap::Args, Debug)]
#[command(after_help = AFTER)]
pub struct Args {
    /// A mesh file or a bench scenario (see below)
    #[arg(value_name = "FILE|SCENARIO")]
    pub what: String,
    /// The scenario's frame to render (0: the set-up frame)
    #[arg(long, value_name = "N", default_value = "0")]
    pub frame: usize,
    /// The scenario's animation length, as in the bench
    #[arg(long, value_name = "N", default_value = "12", value_parser = parse_positive)]
    pub frames: usize,
    /// Image size
    #[arg(long, value_name = "WxH", default_value = "640x360", value_parser = parse_size)]
    pub size: Size,
    /// Camera eye and target [default: the scenario's camera, or framing the mesh]
    #[arg(long, value_name = "EX,EY,EZ,TX,TY,TZ", value_parser = parse_camera, allow_hyphen_values = true)]
    pub camera: Option<Pose>,
    /// Vertical field of view in degrees, in (0, 180)
    #[arg(long, value_name = "DEG", value_parser = parse_fov)]
    pub fov: Option<f32>,
    /// The PNG to write
    #[arg(long, value_name = "FILE.png", default_value = "out/render.png")]
    pub out: String,
    /// No ground quad under a mesh file
    #[arg(long)]
    pub no_ground: bool,
    #[command(flatten)]
    pub sizing: ScenarioSizing,
}

/// A camera's eye and target (`--camera`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub eye: Vec3,
    pub target: Vec3,
}

fn parse_camera(s: &str) -> Result<Pose, String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|_| "six numbers: ex,ey,ez,tx,ty,tz".to_string())?;
    if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
        return Err("six finite numbers: ex,ey,ez,tx,ty,tz".into());
    }
    let (eye, target) = (Vec3::new(v[0], v[1], v[2]), Vec3::new(v[3], v[4], v[5]));
    // The camera's right vector is the view direction crossed with +Y.
    if (target - eye).length() < 1e-6 || (target - eye).normalize().cross(Vec3::Y).length() < 1e-4 {
        return Err("eye and target must differ and not lie on one vertical line".into());
    }
    Ok(Pose { eye, target })
}

fn parse_fov(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(f) if f > 0.0 && f < 180.0 => Ok(f),
        _ => Err(format!("'{s}' is not in (0, 180) degrees")),
    }
}

/// Any format the library reads (OFF, OBJ, PLY, MD2's first frame, glTF at t = 0).
fn load(path: &Path) -> Result<MeshData, String> {
    rtanim::io::load_mesh(path).map_err(|e| e.to_string())
}

fn err(e: PipeError) -> String {
    e.to_string()
}

pub fn run(o: Args) -> Result<(), String> {
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    let base = o.what.split('-').next().unwrap_or("");
    let mut pipe = RtanimPipe::new(crate::bench::default_config()).map_err(err)?;
    let (cam, light, what) = if SCENARIOS.contains(&base) && !Path::new(&o.what).exists() {
        let assets = Assets::new(scenes_dir(o.sizing.scenes.as_deref())?);
        let all = crate::bench::scenarios_named(base, &o.sizing, &assets)?;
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
        let pb = progress(o.frame as u64 + 1, "frames");
        pb.set_message(format!("{}: replaying the animation", sc.name()));
        pipe.apply(&anim.setup()).map_err(err)?;
        pipe.commit().map_err(err)?;
        pb.inc(1);
        for f in 1..=o.frame {
            pipe.apply(&anim.frame(f, o.frames)).map_err(err)?;
            pipe.commit().map_err(err)?;
            pb.inc(1);
        }
        pb.finish_and_clear();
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
        if !o.no_ground {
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
        Some(Pose { eye, target }) => Camera {
            eye,
            target,
            fov_deg: o.fov.unwrap_or(cam.fov_deg),
        },
        None => Camera {
            fov_deg: o.fov.unwrap_or(cam.fov_deg),
            ..cam
        },
    };
    let pb = progress(o.size.height.div_ceil(TILE) as u64, "tile rows");
    pb.set_message(format!("rendering {what}"));
    let start = std::time::Instant::now();
    let img = render(pipe.frame(), &cam, light, o.size, threads, &pb);
    let ms = start.elapsed().as_secs_f64() * 1e3;
    pb.finish_and_clear();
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
        o.size.width, o.size.height, img.rays, img.hits, cam.eye, cam.target, cam.fov_deg, o.out
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::error::ErrorKind;

    fn render(args: &[&str]) -> Result<Args, clap::Error> {
        crate::args::parse_only("rtanim render", args)
    }

    #[test]
    fn defaults() {
        let a = render(&["bunny.off"]).unwrap();
        assert_eq!((a.what.as_str(), a.frame, a.frames), ("bunny.off", 0, 12));
        assert_eq!((a.size.width, a.size.height), (640, 360));
        assert_eq!(a.out, "out/render.png");
        assert!(a.camera.is_none() && a.fov.is_none() && !a.no_ground);
        assert!(!a.sizing.quick && a.sizing.scale.is_none() && a.sizing.scenes.is_none());
    }

    #[test]
    fn both_value_syntaxes() {
        let a = render(&[
            "deformable",
            "--frame=8",
            "--frames",
            "30",
            "--size=320x200",
            "--camera=-4,2,5,0,1,0",
            "--fov",
            "55",
            "--out=/tmp/d.png",
            "--quick",
            "--scale=50k",
            "--scenes",
            "/tmp/scenes",
            "--no-ground",
        ])
        .unwrap();
        assert_eq!((a.frame, a.frames), (8, 30));
        assert_eq!((a.size.width, a.size.height), (320, 200));
        let cam = a.camera.unwrap();
        assert_eq!(
            (cam.eye, cam.target),
            (Vec3::new(-4.0, 2.0, 5.0), Vec3::new(0.0, 1.0, 0.0))
        );
        assert_eq!(a.fov, Some(55.0));
        assert_eq!(a.out, "/tmp/d.png");
        assert!(a.sizing.quick && a.no_ground);
        assert_eq!(a.sizing.scale, Some(50_000));
        // A negative first coordinate after a space is a value, not an option.
        let b = render(&["x.off", "--camera", "-1,0,0,0,0,0"]).unwrap();
        assert_eq!(b.camera.unwrap().eye, Vec3::new(-1.0, 0.0, 0.0));
    }

    #[test]
    fn bad_values() {
        for args in [
            &["x.off", "--fov", "180"][..],
            &["x.off", "--fov=0"],
            &["x.off", "--camera", "1,2,3"],
            &["x.off", "--camera=0,0,0,0,5,0"],
            &["x.off", "--camera=0,0,0,0,0,nan"],
            &["x.off", "--size", "10"],
            &["x.off", "--frames=0"],
            &["x.off", "--frame", "-1"],
        ] {
            let e = render(args).expect_err("a bad value");
            assert_eq!(e.exit_code(), 2, "{args:?}");
        }
        let e = render(&[]).expect_err("FILE|SCENARIO is required");
        assert_eq!(e.kind(), ErrorKind::MissingRequiredArgument);
        let e = render(&["a.off", "b.off"]).expect_err("one FILE|SCENARIO");
        assert_eq!(e.kind(), ErrorKind::UnknownArgument);
    }
}
