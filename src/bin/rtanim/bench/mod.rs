//! `rtanim bench`: animated scenarios (modelled on BART) replayed in every engine x builder x
//! update configuration, and optionally on Embree 3, with per-frame update and trace times,
//! ray rates, SAH cost, memory and hit agreement; a terminal table, CSV files and PNG plots.

pub mod assets;
mod csv;
mod deformable;
mod engines;
mod hierarchical;
mod incoherent;
pub mod options;
pub mod pipeline;
mod plots;
pub mod progress;
mod rays;
mod room;
mod rtanim_pipe;
mod run;
pub mod scenario;
mod static_tiles;
mod stats;
mod table;
mod table2;
mod table3;
mod table4;
mod topology;

use indicatif::ProgressBar;
pub use progress::{cpu_model, note, progress};

use crate::args::ScenarioSizing;
use assets::{scenes_dir, Assets};
use options::Options;
use pipeline::{PipeError, Pipeline, TileSet};
use rays::Tiles;
use scenario::Scenario;
use stats::RunRec;

pub use rtanim_pipe::RtanimPipe;

/// The library's default path: BVH, binned SAH, each motion's default update.
pub fn default_config() -> engines::Config {
    engines::Config {
        engine: &engines::ENGINES[0],
        build: rtanim::BuildKind::BinnedSah,
        update: Some(rtanim::UpdateKind::Default),
    }
}

/// The scenarios of one name, sized by `--quick` and `--scale` (`hierarchical` is two sizes).
pub fn scenarios_named(
    name: &str,
    sizing: &ScenarioSizing,
    assets: &Assets,
) -> Result<Vec<Box<dyn Scenario>>, String> {
    let q = sizing.quick;
    Ok(match name {
        "static" => {
            let t = sizing.scale.unwrap_or(if q { 100_000 } else { 1_000_000 });
            vec![Box::new(static_tiles::StaticTiles::new(assets, t)?)]
        }
        "hierarchical" => {
            let counts: &[usize] = &[1_000, 100_000];
            counts
                .iter()
                .map(|&n| {
                    hierarchical::Hierarchical::new(assets, n)
                        .map(|s| Box::new(s) as Box<dyn Scenario>)
                })
                .collect::<Result<_, _>>()?
        }
        "deformable" => {
            // The armadillo plus 40 (quick) or 300 faeries.
            let t = sizing
                .scale
                .unwrap_or(52_000 + 654 * if q { 40 } else { 300 });
            vec![Box::new(deformable::Deformable::new(assets, t)?)]
        }
        "incoherent" => {
            let t = sizing.scale.unwrap_or(if q { 52_000 } else { 104_000 });
            vec![Box::new(incoherent::Incoherent::new(assets, t)?)]
        }
        "topology" => {
            let t = sizing.scale.unwrap_or(if q { 20_000 } else { 100_000 });
            vec![Box::new(topology::Topology::new(t))]
        }
        _ => return Err(format!("unknown scenario '{name}'")),
    })
}

/// Triangle counts of the `--all` sweep of the static scenario.
fn sweep_scales(o: &Options) -> Vec<usize> {
    if o.quick {
        vec![50_000, 130_000, 260_000]
    } else {
        vec![100_000, 300_000, 1_000_000, 3_000_000, 10_000_000]
    }
}

struct Outcome {
    runs: Vec<RunRec>,
    skipped: Vec<(String, String)>,
    failed: Vec<(String, String)>,
}

fn make_pipe(cfg: &engines::Config) -> Result<Box<dyn Pipeline>, PipeError> {
    Ok(Box::new(RtanimPipe::new(*cfg)?))
}

/// Every configuration of one scenario (the reference first, then Embree, then the rest).
fn bench_scenario(
    sc: &dyn Scenario,
    o: &Options,
    cfgs: &[engines::Config],
    tiles: &TileSet,
    pb: &ProgressBar,
    out: &mut Outcome,
) {
    let mut refs = Vec::new();
    let mut embree_done = !o.embree;
    let steps = o.frames as u64 + 1;
    let mut done: Vec<(usize, RunRec)> = Vec::new();
    let mut do_run = |pipe: Result<Box<dyn Pipeline>, PipeError>,
                      label: String,
                      out: &mut Outcome| {
        pb.set_message(format!("{} {label}", sc.name()));
        let before = pb.position();
        let res = pipe.and_then(|mut p| run::run_config(sc, p.as_mut(), o, tiles, &mut refs, pb));
        pb.set_position(before + steps);
        match res {
            Ok(r) => {
                if pb.is_hidden() {
                    note(
                        pb,
                        format!(
                            "{} {label}: update {:.2} ms, trace {:.1} ms",
                            sc.name(),
                            r.update_ms(),
                            r.trace_ms()
                        ),
                    );
                }
                Some(r)
            }
            Err(PipeError::Unsupported(m)) => {
                out.skipped.push((format!("{} {label}", sc.name()), m));
                None
            }
            Err(PipeError::Failed(m)) => {
                note(pb, format!("{} {label} FAILED: {m}", sc.name()));
                out.failed.push((format!("{} {label}", sc.name()), m));
                None
            }
        }
    };
    for i in engines::run_order(cfgs) {
        let c = &cfgs[i];
        if let Some(r) = do_run(make_pipe(c), c.label(), out) {
            done.push((i, r));
            if !embree_done {
                embree_done = true;
                done.extend(do_run(embree_pipe(sc), "embree".into(), out).map(|r| (usize::MAX, r)));
            }
        }
    }
    if !embree_done {
        done.extend(do_run(embree_pipe(sc), "embree".into(), out).map(|r| (usize::MAX, r)));
    }
    // Rows in the configuration order (builders together), Embree last.
    done.sort_by_key(|(i, _)| *i);
    out.runs.extend(done.into_iter().map(|(_, r)| r));
}

#[cfg(feature = "embree")]
mod embree;

#[cfg(feature = "embree")]
fn embree_pipe(sc: &dyn Scenario) -> Result<Box<dyn Pipeline>, PipeError> {
    Ok(Box::new(embree::EmbreePipe::new(sc.motion())?))
}

#[cfg(not(feature = "embree"))]
fn embree_pipe(_sc: &dyn Scenario) -> Result<Box<dyn Pipeline>, PipeError> {
    Err(PipeError::Unsupported(
        "built without the `embree` feature".into(),
    ))
}

#[cfg(feature = "embree")]
fn embree_info() -> String {
    embree::info()
}

#[cfg(not(feature = "embree"))]
fn embree_info() -> String {
    String::new()
}

pub fn run(o: Options) -> Result<(), String> {
    let assets = Assets::new(scenes_dir(o.scenes.as_deref())?);
    if o.table4 {
        return table4::run(&o, &assets);
    }
    if o.table2 {
        return table2::run(&o, &assets);
    }
    if o.table3 {
        return table3::run(&o, &assets);
    }
    let mut scenarios: Vec<Box<dyn Scenario>> = Vec::new();
    let mut missing = Vec::new();
    for n in &o.scenarios {
        match scenarios_named(n, &o.sizing(), &assets) {
            Ok(v) => scenarios.extend(v),
            Err(e) => missing.push(format!("{n}: {e}")),
        }
    }
    let mut sweep: Vec<Box<dyn Scenario>> = Vec::new();
    if o.sweep {
        for t in sweep_scales(&o) {
            sweep.push(Box::new(
                static_tiles::StaticTiles::new(&assets, t)?.labelled("sweep"),
            ));
        }
    }
    let tiles = TileSet {
        t8: Tiles::new(o.width, o.height, 8),
        t4: Tiles::new(o.width, o.height, 4),
    };
    println!(
        "rtanim bench: {} ({} logical cores), {}x{} image, {} frames per configuration, {} trace \
         pass(es) per frame (median kept), build threads {} per engine, tracing single-threaded{}",
        cpu_model(),
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        o.width,
        o.height,
        o.frames,
        o.passes,
        rtanim_pipe::BUILD_THREADS,
        if o.embree {
            format!("; {}", embree_info())
        } else {
            String::new()
        },
    );
    println!("load average at start: {:.2}", stats::load_average());
    for s in scenarios.iter().chain(&sweep) {
        println!("  {}: {}", s.name(), s.describe());
    }
    for m in &missing {
        println!("  not run: {m}");
    }
    // The sweep measures builds and ray rates: few frames, and no AUTO (today the same as bvh).
    let sweep_opts = Options {
        frames: o.frames.min(3),
        passes: o.passes.min(2),
        engines: o.engines.iter().filter(|e| *e != "auto").cloned().collect(),
        ..o.clone()
    };
    let plan: Vec<(&dyn Scenario, Vec<engines::Config>, &Options)> = scenarios
        .iter()
        .map(|s| (s.as_ref(), engines::configs(&o, s.motion()), &o))
        .chain(sweep.iter().map(|s| {
            (
                s.as_ref(),
                engines::configs(&sweep_opts, s.motion()),
                &sweep_opts,
            )
        }))
        .collect();
    let total: u64 = plan
        .iter()
        .map(|(_, c, so)| (c.len() as u64 + so.embree as u64) * (so.frames as u64 + 1))
        .sum();
    let pb = progress(total, "frames");
    let mut out = Outcome {
        runs: Vec::new(),
        skipped: Vec::new(),
        failed: Vec::new(),
    };
    let mut sweep_runs = Outcome {
        runs: Vec::new(),
        skipped: Vec::new(),
        failed: Vec::new(),
    };
    for (i, (sc, cfgs, so)) in plan.iter().enumerate() {
        let dest = if i < scenarios.len() {
            &mut out
        } else {
            &mut sweep_runs
        };
        bench_scenario(*sc, so, cfgs, &tiles, &pb, dest);
    }
    pb.finish_and_clear();
    println!();
    table::print(&out.runs);
    if !sweep_runs.runs.is_empty() {
        println!(
            "\nstatic scenario swept over triangle counts ({} frames, {} pass(es)):",
            sweep_opts.frames, sweep_opts.passes
        );
        table::print(&sweep_runs.runs);
    }
    println!(
        "\nmedians over frames. setup: building every object (frame 0); update: a frame's edits \
         + end_frame; trace: primary + shadow + diffuse rays, one at a time (intersect_many / \
         occluded_many); pkt: primary rays as 8x8 packets (Embree: rtcIntersect16 on 4x4 tiles). \
         SAH and MB summed over objects. hits: primary + shadow (occluded) + diffuse hits over \
         all frames. diffs: rays whose result differs from the reference run (`ref`, which made \
         the secondary rays every run traces): a hit/miss flip or another triangle at another \
         depth; ties: another triangle at the same depth (a shared edge, within rounding)."
    );
    if o.embree {
        println!(
            "xE: speed relative to Embree in the same scenario (Embree time / rtanim time; > 1: \
             rtanim faster)."
        );
    }
    println!("load average at end: {:.2}", stats::load_average());
    let mut skipped = out.skipped.clone();
    skipped.extend(sweep_runs.skipped.iter().cloned());
    if !skipped.is_empty() {
        // One line per reason: today that is one line per engine that does not exist yet.
        let mut reasons: Vec<(String, Vec<String>)> = Vec::new();
        for (what, why) in &skipped {
            match reasons.iter_mut().find(|(r, _)| r == why) {
                Some((_, v)) => v.push(what.clone()),
                None => reasons.push((why.clone(), vec![what.clone()])),
            }
        }
        println!("\nskipped (the library refused the configuration):");
        for (why, whats) in reasons {
            let shown: Vec<&str> = whats.iter().take(4).map(String::as_str).collect();
            let more = if whats.len() > 4 {
                format!(", ... ({} in all)", whats.len())
            } else {
                String::new()
            };
            println!("  {why}: {}{more}", shown.join(", "));
        }
    }
    let failed: Vec<_> = out.failed.iter().chain(&sweep_runs.failed).collect();
    for (what, why) in &failed {
        println!("FAILED {what}: {why}");
    }
    match plots::init_font() {
        Ok(_) => {
            let info = format!("{}x{}, 1 thread", o.width, o.height);
            let stamp = format!(
                "rtanim {} at commit {}, {}",
                env!("CARGO_PKG_VERSION"),
                plots::commit_stamp(),
                cpu_model()
            );
            match plots::write_all(&o.plot_dir, &out.runs, &sweep_runs.runs, &info, &stamp) {
                Ok(files) => println!("\nplots: {}", join_paths(&files)),
                Err(e) => eprintln!("rtanim bench: warning: plots not written: {e}"),
            }
        }
        Err(e) => eprintln!("rtanim bench: warning: plots skipped: {e}"),
    }
    let failed = failed.len();
    let mut all = out.runs;
    all.extend(sweep_runs.runs);
    match csv::write(&o.csv_dir, &all) {
        Ok(files) => println!("CSV: {}", join_paths(&files)),
        Err(e) => eprintln!(
            "rtanim bench: warning: cannot write CSV to {}: {e}",
            o.csv_dir.display()
        ),
    }
    if failed == 0 && missing.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{failed} configuration(s) failed, {} scenario(s) could not be set up",
            missing.len()
        ))
    }
}

fn join_paths(files: &[std::path::PathBuf]) -> String {
    files
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}
