//! Command line of `rtanim bench`: the options as parsed (`Args`) and as the runs use them
//! (`Options`, with the defaults that depend on `--quick` filled in).

use std::path::PathBuf;

use rtanim::{BuildKind, UpdateKind};

use crate::args::{parse_list, parse_positive, parse_size, ScenarioSizing, Size};

const MODES: &str = "\
Modes (one at a time; without one, the animated scenarios run):
  --table4   build time and render speed of the BVH builders on the shared meshes, one build
             thread, render with 8x8 packets, the reference's Table 4 beside them (Markdown)
  --table2   DynBVH packet traversal: shares of early hits, frustum exits, last resorts, on the
             shared meshes and an enclosed room (the reference's Table 2), Markdown on stdout
  --table3   kd-tree single rays and packets vs BVH single rays and packets, rays/s, with the
             reference's Table 3 (frames/s) beside them, Markdown on stdout

Examples:
  rtanim bench --all --quick
  rtanim bench --scenario deformable --build binned --frames 30
  rtanim bench --table4 --quick";

/// `rtanim bench`'s options.
#[derive(clap::Args, Debug)]
#[command(
    after_help = MODES,
    group = clap::ArgGroup::new("mode").args(["table4", "table2", "table3"]).multiple(false)
)]
pub struct Args {
    /// Scenarios: static, hierarchical, deformable, incoherent, topology [default: all five]
    #[arg(long, alias = "scenarios", value_name = "LIST", value_parser = scenario_list)]
    pub scenario: Option<Names>,
    /// All scenarios, plus the static scenario swept over triangle counts
    #[arg(long)]
    pub all: bool,
    #[command(flatten)]
    pub sizing: ScenarioSizing,
    /// Animated frames per configuration, after the set-up frame [default: 12, --quick 3]
    #[arg(long, value_name = "N", value_parser = parse_positive)]
    pub frames: Option<usize>,
    /// Image size, one primary ray per pixel [default: 384x216, --quick 160x90; the tables
    /// pick square images unless given]
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub size: Option<Size>,
    /// Trace passes per frame, the median pass kept (1 to 64) [default: 2, --quick 1]
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u8).range(1..=64))]
    pub passes: Option<u8>,
    /// Folder of the per-frame and summary CSV files
    #[arg(
        long,
        visible_alias = "out",
        value_name = "DIR",
        default_value = "target/bench"
    )]
    pub csv: PathBuf,
    /// Folder of the PNG plots [default: the CSV folder's plots/]
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    /// rtanim engines: bvh, kdtree, grid, grid-nomacro, grid-nomail (grids without macrocells
    /// or mailboxing), auto [default: all; unavailable ones are skipped and listed]; `embree`
    /// in the list is the same as --embree
    #[arg(long, alias = "engines", value_name = "LIST", value_parser = engine_list)]
    pub engine: Option<Names>,
    /// Only these builders: sweep, binned, median, morton (bvh), kd-exact, kd-binned (kdtree),
    /// grid-bounds, grid-overlap (grid), default
    #[arg(long, alias = "builds", value_name = "LIST", value_parser = build_list)]
    pub build: Option<Builds>,
    /// Only these updates: refit, rebuild, refit-or-rebuild, async, default
    #[arg(long, alias = "updates", value_name = "LIST", value_parser = update_list)]
    pub update: Option<Updates>,
    /// Replay every scenario on Embree 3 too (needs the `embree` cargo feature)
    #[arg(long)]
    pub embree: bool,
    /// The reference's Table 4: BVH builders on the shared meshes (see Modes below)
    #[arg(long)]
    pub table4: bool,
    /// The reference's Table 2: DynBVH packet traversal decisions (see Modes below)
    #[arg(long)]
    pub table2: bool,
    /// The reference's Table 3: kd-tree vs BVH, single rays and packets (see Modes below)
    #[arg(long)]
    pub table3: bool,
}

// One value holds the whole list: a repeated option replaces it, as before.
#[derive(Clone, Debug)]
pub struct Names(pub Vec<String>);
#[derive(Clone, Debug)]
pub struct Builds(pub Vec<BuildKind>);
#[derive(Clone, Debug)]
pub struct Updates(pub Vec<UpdateKind>);

fn scenario_list(s: &str) -> Result<Names, String> {
    parse_list(s, |x| {
        if SCENARIOS.contains(&x) {
            Ok(x.to_string())
        } else {
            Err(format!(
                "unknown scenario '{x}' (known: {})",
                SCENARIOS.join(", ")
            ))
        }
    })
    .map(Names)
}

fn engine_list(s: &str) -> Result<Names, String> {
    parse_list(s, |x| {
        if ENGINE_NAMES.contains(&x) || x == "embree" {
            Ok(x.to_string())
        } else {
            Err(format!(
                "unknown engine '{x}' (known: {}, embree)",
                ENGINE_NAMES.join(", ")
            ))
        }
    })
    .map(Names)
}

fn build_list(s: &str) -> Result<Builds, String> {
    parse_list(s, parse_build).map(Builds)
}

fn update_list(s: &str) -> Result<Updates, String> {
    parse_list(s, parse_update).map(Updates)
}

#[derive(Clone, Debug)]
pub struct Options {
    pub scenarios: Vec<String>,
    pub sweep: bool,
    pub quick: bool,
    pub scale: Option<usize>,
    pub frames: usize,
    pub width: usize,
    pub height: usize,
    /// `--size` was given (the tables pick their own square images otherwise).
    pub size_given: bool,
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
    .ok_or_else(|| {
        format!(
            "unknown builder '{s}' (known: sweep, binned, median, morton, kd-exact, kd-binned, \
             grid-bounds, grid-overlap, default)"
        )
    })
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
    .ok_or_else(|| {
        format!("unknown update '{s}' (known: refit, rebuild, refit-or-rebuild, async, default)")
    })
}

impl Options {
    /// How the scenarios are sized, as `rtanim render` gives it too.
    pub fn sizing(&self) -> ScenarioSizing {
        ScenarioSizing {
            quick: self.quick,
            scale: self.scale,
            scenes: self.scenes.clone(),
        }
    }
}

impl Args {
    /// The options the runs use: the defaults that depend on `--quick`, `embree` in the
    /// engine list, and a check that `--embree` can be honoured.
    pub fn into_options(self) -> Result<Options, String> {
        let quick = self.sizing.quick;
        let mut embree = self.embree;
        let mut engines: Vec<String> = match self.engine {
            Some(Names(v)) => v,
            None => ENGINE_NAMES.iter().map(|s| s.to_string()).collect(),
        };
        if let Some(i) = engines.iter().position(|e| e == "embree") {
            engines.remove(i);
            embree = true;
        }
        if embree && !cfg!(feature = "embree") {
            return Err("--embree needs a build with the `embree` feature: \
                 cargo build --release --features embree (and libembree-dev installed)"
                .into());
        }
        let all: Vec<String> = SCENARIOS.iter().map(|s| s.to_string()).collect();
        let scenarios = match (self.all, self.scenario) {
            (false, Some(Names(v))) => v,
            _ => all,
        };
        let size = self.size.unwrap_or(if quick {
            Size {
                width: 160,
                height: 90,
            }
        } else {
            Size {
                width: 384,
                height: 216,
            }
        });
        let plot_dir = self.plots.unwrap_or_else(|| self.csv.join("plots"));
        Ok(Options {
            scenarios,
            sweep: self.all,
            quick,
            scale: self.sizing.scale,
            frames: self.frames.unwrap_or(if quick { 3 } else { 12 }),
            width: size.width,
            height: size.height,
            size_given: self.size.is_some(),
            passes: self.passes.map_or(if quick { 1 } else { 2 }, usize::from),
            csv_dir: self.csv,
            plot_dir,
            engines,
            builds: self.build.map(|b| b.0),
            updates: self.update.map(|u| u.0),
            embree,
            scenes: self.sizing.scenes,
            table4: self.table4,
            table2: self.table2,
            table3: self.table3,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::error::ErrorKind;

    fn bench(args: &[&str]) -> Result<Options, String> {
        let a: Args = crate::args::parse_only("rtanim bench", args).map_err(|e| e.to_string())?;
        a.into_options()
    }

    fn kind(args: &[&str]) -> ErrorKind {
        crate::args::parse_only::<Args>("rtanim bench", args)
            .expect_err("a bad value")
            .kind()
    }

    #[test]
    fn defaults_follow_quick() {
        let o = bench(&[]).unwrap();
        assert_eq!((o.width, o.height, o.frames, o.passes), (384, 216, 12, 2));
        assert!(!o.size_given && !o.quick && !o.sweep);
        assert_eq!(o.scenarios.len(), SCENARIOS.len());
        assert_eq!(o.engines.len(), ENGINE_NAMES.len());
        assert_eq!(o.csv_dir, PathBuf::from("target/bench"));
        assert_eq!(o.plot_dir, PathBuf::from("target/bench/plots"));
        let q = bench(&["--quick"]).unwrap();
        assert_eq!((q.width, q.height, q.frames, q.passes), (160, 90, 3, 1));
    }

    #[test]
    fn both_value_syntaxes() {
        let a = bench(&[
            "--size=64x32",
            "--frames=5",
            "--passes",
            "3",
            "--csv=/tmp/x",
        ])
        .unwrap();
        let b = bench(&[
            "--size",
            "64x32",
            "--frames",
            "5",
            "--passes=3",
            "--out",
            "/tmp/x",
        ])
        .unwrap();
        for o in [a, b] {
            assert_eq!((o.width, o.height, o.frames, o.passes), (64, 32, 5, 3));
            assert!(o.size_given);
            assert_eq!(o.plot_dir, PathBuf::from("/tmp/x/plots"));
        }
    }

    #[test]
    fn lists_and_aliases() {
        let o = bench(&[
            "--scenarios=Static, deformable",
            "--engines",
            "bvh,kdtree",
            "--builds=binned,kd-exact",
            "--update",
            "refit,async",
            "--scale=250k",
        ])
        .unwrap();
        assert_eq!(o.scenarios, ["static", "deformable"]);
        assert_eq!(o.engines, ["bvh", "kdtree"]);
        assert_eq!(
            o.builds,
            Some(vec![BuildKind::BinnedSah, BuildKind::KdExactSah])
        );
        assert_eq!(
            o.updates,
            Some(vec![UpdateKind::Refit, UpdateKind::AsyncRebuild])
        );
        assert_eq!(o.scale, Some(250_000));
        // --all runs every scenario whatever --scenario says, and sweeps.
        let all = bench(&["--all", "--scenario", "static"]).unwrap();
        assert!(all.sweep && all.scenarios.len() == SCENARIOS.len());
        // The last of a repeated option wins.
        assert_eq!(
            bench(&["--frames", "4", "--frames", "6"]).unwrap().frames,
            6
        );
    }

    #[test]
    fn bad_values_are_usage_errors() {
        for args in [
            &["--frames", "0"][..],
            &["--frames=many"],
            &["--size", "100"],
            &["--size=0x10"],
            &["--passes", "65"],
            &["--scale", "0"],
            &["--scenario", "moving"],
            &["--engine=bvh,optix"],
            &["--build", "sah"],
            &["--update", "sometimes"],
        ] {
            assert_eq!(kind(args), ErrorKind::ValueValidation, "{args:?}");
        }
        assert_eq!(kind(&["--frobnicate"]), ErrorKind::UnknownArgument);
        assert_eq!(kind(&["--frames"]), ErrorKind::InvalidValue);
        assert_eq!(kind(&["--table2", "--table4"]), ErrorKind::ArgumentConflict);
        let e = bench(&["--build", "sah"]).unwrap_err();
        assert!(e.contains("unknown builder 'sah'"), "{e}");
    }

    #[test]
    fn embree_in_the_engine_list() {
        let r = bench(&["--engine", "bvh,embree"]);
        if cfg!(feature = "embree") {
            let o = r.unwrap();
            assert!(o.embree);
            assert_eq!(o.engines, ["bvh"]);
        } else {
            assert!(r.unwrap_err().contains("`embree` feature"));
        }
    }
}
