//! Command line of `rtanim bench`.

use std::path::PathBuf;

use rtanim::{BuildKind, UpdateKind};

pub const USAGE: &str = "\
usage: rtanim bench [--scenario NAME[,NAME]] [--all] [--quick] [--scale TRIS] [--frames N]
                    [--size WxH] [--passes N] [--csv DIR] [--plots DIR] [--engine LIST]
                    [--build LIST] [--update LIST] [--embree] [--scenes DIR]
       rtanim bench --table4 [--quick] [--size WxH] [--passes N] [--scenes DIR]
       rtanim bench --table2 [--quick] [--scenes DIR]
       rtanim bench --table3 [--quick] [--size WxH] [--passes N] [--scenes DIR]
  --scenario LIST  static, hierarchical, deformable, incoherent, topology (default: all five)
  --all            all scenarios, plus the static scenario swept over triangle counts
  --quick          small image, few frames, small scales: the whole --all in well under a minute
  --scale TRIS     target triangle count of the tiled scenarios (static, deformable,
                   incoherent, topology); hierarchical has fixed instance counts
  --frames N       animated frames per configuration (after the set-up frame)
  --size WxH       image size; one primary ray per pixel
  --passes N       trace passes per frame; the median pass is kept
  --csv DIR        per-frame and summary CSV files (default target/bench)
  --plots DIR      PNG plots (default target/bench/plots)
  --engine LIST    rtanim engines: bvh, kdtree, grid, grid-nomacro, grid-nomail (grids without
                   macrocells or mailboxing), auto (default: all; unavailable ones
                   are skipped and listed); `embree` in the list is the same as --embree
  --build LIST     only these builders: sweep, binned, median, morton (bvh), kd-exact,
                   kd-binned (kdtree), grid-bounds, grid-overlap (grid), default
  --update LIST    only these updates: refit, rebuild, refit-or-rebuild, async
  --embree         replay every scenario on Embree 3 too (needs the `embree` cargo feature)
  --scenes DIR     folder with bunny.off, armadillo.off, camel.off, faerie.md2
                   (default: $RTANIM_SCENES, else ../shared/scenes beside the repository)
  --table4         build time and render speed of the builders on the shared meshes
  --table2         DynBVH packet traversal: shares of early hits, frustum exits, last resorts
                   (the reference's Table 2), Markdown on stdout
  --table3         kd-tree single rays and packets vs BVH single rays and packets, rays/s,
                   with the reference's Table 3 (frames/s) beside them, Markdown on stdout";

#[derive(Clone)]
pub struct Options {
    pub scenarios: Vec<String>,
    pub sweep: bool,
    pub quick: bool,
    pub scale: Option<usize>,
    pub frames: usize,
    pub width: usize,
    pub height: usize,
    pub passes: usize,
    pub csv_dir: PathBuf,
    pub plot_dir: PathBuf,
    pub engines: Vec<String>,
    pub builds: Option<Vec<BuildKind>>,
    pub updates: Option<Vec<UpdateKind>>,
    pub embree: bool,
    pub scenes: Option<PathBuf>,
    pub table4: bool,
    pub table2: bool,
    pub table3: bool,
}

pub const SCENARIOS: [&str; 5] = [
    "static",
    "hierarchical",
    "deformable",
    "incoherent",
    "topology",
];
pub const ENGINE_NAMES: [&str; 6] = [
    "bvh",
    "kdtree",
    "grid",
    "grid-nomacro",
    "grid-nomail",
    "auto",
];

pub fn build_name(b: BuildKind) -> &'static str {
    match b {
        BuildKind::Default => "default",
        BuildKind::SweepSah => "sweep",
        BuildKind::BinnedSah => "binned",
        BuildKind::SpatialMedian => "median",
        BuildKind::Morton => "morton",
        BuildKind::KdExactSah => "kd-exact",
        BuildKind::KdBinnedSah => "kd-binned",
        BuildKind::GridBounds => "grid-bounds",
        BuildKind::GridOverlap => "grid-overlap",
    }
}

pub fn update_name(u: UpdateKind) -> &'static str {
    match u {
        UpdateKind::Default => "default",
        UpdateKind::Refit => "refit",
        UpdateKind::Rebuild => "rebuild",
        UpdateKind::RefitOrRebuild => "refit-or-rebuild",
        UpdateKind::AsyncRebuild => "async",
    }
}

fn parse_build(s: &str) -> Result<BuildKind, String> {
    [
        BuildKind::Default,
        BuildKind::SweepSah,
        BuildKind::BinnedSah,
        BuildKind::SpatialMedian,
        BuildKind::Morton,
        BuildKind::KdExactSah,
        BuildKind::KdBinnedSah,
        BuildKind::GridBounds,
        BuildKind::GridOverlap,
    ]
    .into_iter()
    .find(|&b| build_name(b) == s)
    .ok_or_else(|| format!("unknown builder '{s}'"))
}

fn parse_update(s: &str) -> Result<UpdateKind, String> {
    [
        UpdateKind::Default,
        UpdateKind::Refit,
        UpdateKind::Rebuild,
        UpdateKind::RefitOrRebuild,
        UpdateKind::AsyncRebuild,
    ]
    .into_iter()
    .find(|&u| update_name(u) == s)
    .ok_or_else(|| format!("unknown update '{s}'"))
}

fn list(v: &str) -> Vec<String> {
    v.split(',')
        .map(|s| s.trim().to_ascii_lowercase())
        .filter(|s| !s.is_empty())
        .collect()
}

impl Options {
    pub fn parse(args: &[String]) -> Result<Self, String> {
        let mut scenarios: Option<Vec<String>> = None;
        let (mut all, mut quick, mut embree, mut table4) = (false, false, false, false);
        let (mut table2, mut table3) = (false, false);
        let (mut scale, mut frames, mut size, mut passes) = (None, None, None, None);
        let mut csv_dir = PathBuf::from("target/bench");
        let mut plot_dir = None;
        let mut engines: Vec<String> = ENGINE_NAMES.iter().map(|s| s.to_string()).collect();
        let (mut builds, mut updates, mut scenes) = (None, None, None);
        let mut it = args.iter();
        while let Some(a) = it.next() {
            let mut val = || it.next().ok_or(format!("{a} needs a value"));
            match a.as_str() {
                "--scenario" | "--scenarios" => scenarios = Some(list(val()?)),
                "--all" => all = true,
                "--quick" => quick = true,
                "--embree" => embree = true,
                "--table4" => table4 = true,
                "--table2" => table2 = true,
                "--table3" => table3 = true,
                "--scale" => {
                    let v = val()?.replace('_', "");
                    let n = parse_count(&v).ok_or(format!("bad --scale '{v}'"))?;
                    scale = Some(n);
                }
                "--frames" => frames = Some(val()?.parse().map_err(|_| "bad --frames")?),
                "--passes" => passes = Some(val()?.parse().map_err(|_| "bad --passes")?),
                "--size" => {
                    let v = val()?;
                    let (w, h) = v.split_once('x').ok_or("--size is WxH")?;
                    let w: usize = w.parse().map_err(|_| "bad width")?;
                    let h: usize = h.parse().map_err(|_| "bad height")?;
                    size = Some((w, h));
                }
                "--csv" => csv_dir = PathBuf::from(val()?),
                "--plots" => plot_dir = Some(PathBuf::from(val()?)),
                "--engine" | "--engines" => {
                    engines = list(val()?);
                    if let Some(i) = engines.iter().position(|e| e == "embree") {
                        engines.remove(i);
                        embree = true;
                    }
                }
                "--build" | "--builds" => {
                    builds = Some(
                        list(val()?)
                            .iter()
                            .map(|s| parse_build(s))
                            .collect::<Result<_, _>>()?,
                    )
                }
                "--update" | "--updates" => {
                    updates = Some(
                        list(val()?)
                            .iter()
                            .map(|s| parse_update(s))
                            .collect::<Result<_, _>>()?,
                    )
                }
                "--scenes" => scenes = Some(PathBuf::from(val()?)),
                "-h" | "--help" => return Err(String::new()),
                _ => return Err(format!("unknown option {a}")),
            }
        }
        let scenarios =
            scenarios.unwrap_or_else(|| SCENARIOS.iter().map(|s| s.to_string()).collect());
        for s in &scenarios {
            if !SCENARIOS.contains(&s.as_str()) {
                return Err(format!(
                    "unknown scenario '{s}' (known: {})",
                    SCENARIOS.join(", ")
                ));
            }
        }
        for e in &engines {
            if !ENGINE_NAMES.contains(&e.as_str()) {
                return Err(format!(
                    "unknown engine '{e}' (known: {}, embree)",
                    ENGINE_NAMES.join(", ")
                ));
            }
        }
        if embree && !cfg!(feature = "embree") {
            return Err("--embree needs a build with the `embree` feature: \
                 cargo build --release --features embree (and libembree-dev installed)"
                .into());
        }
        let (w, h) = size.unwrap_or(if quick { (160, 90) } else { (384, 216) });
        let frames = frames.unwrap_or(if quick { 3 } else { 12 });
        let passes = passes.unwrap_or(if quick { 1 } else { 2 });
        if w == 0 || h == 0 || w * h > 16 << 20 || frames == 0 || passes == 0 || passes > 64 {
            return Err(
                "size, frames and passes must be positive (at most 16 Mpixels, 64 passes)".into(),
            );
        }
        if scale == Some(0) {
            return Err("--scale must be positive".into());
        }
        let plot_dir = plot_dir.unwrap_or_else(|| csv_dir.join("plots"));
        Ok(Options {
            scenarios: if all {
                SCENARIOS.iter().map(|s| s.to_string()).collect()
            } else {
                scenarios
            },
            sweep: all,
            quick,
            scale,
            frames,
            width: w,
            height: h,
            passes,
            csv_dir,
            plot_dir,
            engines,
            builds,
            updates,
            embree,
            scenes,
            table4,
            table2,
            table3,
        })
    }
}

/// `250000`, `250k`, `2.5M`.
fn parse_count(s: &str) -> Option<usize> {
    let s = s.to_ascii_lowercase();
    let (num, mul) = match s.chars().last()? {
        'k' => (&s[..s.len() - 1], 1e3),
        'm' => (&s[..s.len() - 1], 1e6),
        _ => (&s[..], 1.0),
    };
    let v: f64 = num.parse().ok()?;
    (v.is_finite() && v > 0.0 && v * mul < 1e10).then(|| (v * mul).round() as usize)
}
