//! The frame loop of one configuration: set-up, then per frame the edits (computed untimed),
//! `apply + commit` timed as the update, and the trace passes. The first configuration of a
//! scenario to reach a frame records that frame's secondary rays and all its results; every
//! later one (other rtanim configurations, Embree) traces exactly those rays and counts the
//! rays whose results differ.

use std::time::Instant;

use indicatif::ProgressBar;
use rtanim::Ray;

use super::options::Options;
use super::pipeline::{PipeError, Pipeline, TileSet};
use super::rays::{self, HitRec};
use super::scenario::{Census, Scenario};
use super::stats::{load_average, median, FrameRec, RunRec};

/// What the reference run saw at one frame.
pub struct FrameRef {
    shadow: Vec<Ray>,
    diffuse: Vec<Ray>,
    primary: Vec<(u64, f32)>,
    occluded: Vec<bool>,
    bounced: Vec<(u64, f32)>,
}

/// Times `passes` runs of `f` and keeps the median, in milliseconds.
fn timed(passes: usize, mut f: impl FnMut()) -> f64 {
    let mut t = Vec::with_capacity(passes);
    for _ in 0..passes {
        let s = Instant::now();
        f();
        t.push(s.elapsed().as_secs_f64() * 1e3);
    }
    median(&t)
}

/// Rays whose result differs from the reference: (real differences, ties). A tie is the same
/// depth on another triangle (a shared edge or vertex, within float rounding); anything else
/// (a hit/miss flip, or another triangle at another depth) is a real difference.
fn differ(a: &[HitRec], b: &[(u64, f32)]) -> (usize, usize) {
    let (mut real, mut ties) = (0, 0);
    for (h, &(id, t)) in a.iter().zip(b) {
        if h.id() == id {
            continue;
        }
        if h.is_hit() && id != u64::MAX && (h.t - t).abs() <= 1e-4 * t.abs().max(1e-6) {
            ties += 1;
        } else {
            real += 1;
        }
    }
    (real, ties)
}

fn key(h: &HitRec) -> (u64, f32) {
    (h.id(), h.t)
}

pub fn run_config(
    sc: &dyn Scenario,
    pipe: &mut dyn Pipeline,
    o: &Options,
    tiles: &TileSet,
    refs: &mut Vec<Option<FrameRef>>,
    pb: &ProgressBar,
) -> Result<RunRec, PipeError> {
    let load0 = load_average();
    let (w, h) = (o.width, o.height);
    let mut anim = sc.start();
    let mut census = Census::default();
    let edits = anim.setup();
    census.apply(&edits);
    let start = Instant::now();
    pipe.apply(&edits)?;
    pipe.commit()?;
    let setup_ms = start.elapsed().as_secs_f64() * 1e3;
    drop(edits);
    pb.inc(1);
    refs.resize_with(refs.len().max(o.frames + 1), || None);
    let mut made_ref = false;
    let mut frames = Vec::with_capacity(o.frames);
    let mut hits = vec![HitRec::NONE; w * h];
    let mut phits = vec![HitRec::NONE; w * h];
    for (f, slot) in refs.iter_mut().enumerate().take(o.frames + 1).skip(1) {
        let edits = anim.frame(f, o.frames);
        census.apply(&edits);
        let start = Instant::now();
        pipe.apply(&edits)?;
        pipe.commit()?;
        let update_ms = start.elapsed().as_secs_f64() * 1e3;
        drop(edits);

        let view = sc.view(f, o.frames);
        let prim = rays::primary(&view, w, h);
        let primary_ms = timed(o.passes, || pipe.intersect(&prim, &mut hits));
        let packet_ms = timed(o.passes, || pipe.intersect_tiles(&prim, tiles, &mut phits));

        let first = slot.is_none();
        if first {
            pipe.finish_normals(&mut hits);
            let (shadow, diffuse) = rays::secondary(&view, &prim, &hits, f);
            *slot = Some(FrameRef {
                occluded: vec![false; shadow.len()],
                bounced: vec![(u64::MAX, f32::INFINITY); diffuse.len()],
                shadow,
                diffuse,
                primary: hits.iter().map(key).collect(),
            });
            made_ref = true;
        }
        let r = slot.as_mut().expect("set above");
        let mut occ = vec![false; r.shadow.len()];
        let mut bounce = vec![HitRec::NONE; r.diffuse.len()];
        let shadow_ms = timed(o.passes, || pipe.occluded(&r.shadow, &mut occ));
        let diffuse_ms = timed(o.passes, || pipe.intersect(&r.diffuse, &mut bounce));
        if first {
            r.occluded.clone_from(&occ);
            r.bounced = bounce.iter().map(key).collect();
        }
        let st = pipe.stats();
        let (pd, pt) = differ(&hits, &r.primary);
        let (kd, kt) = differ(&phits, &r.primary);
        let (dd, dt) = differ(&bounce, &r.bounced);
        frames.push(FrameRec {
            frame: f,
            objects: census.live_objects,
            instances: census.live_instances,
            triangles: census.instanced_triangles(),
            update_ms,
            primary_ms,
            packet_ms,
            shadow_ms,
            diffuse_ms,
            primary_rays: prim.len(),
            shadow_rays: r.shadow.len(),
            diffuse_rays: r.diffuse.len(),
            primary_hits: hits.iter().filter(|h| h.is_hit()).count(),
            packet_hits: phits.iter().filter(|h| h.is_hit()).count(),
            shadow_hits: occ.iter().filter(|&&x| x).count(),
            diffuse_hits: bounce.iter().filter(|h| h.is_hit()).count(),
            primary_diff: pd,
            packet_diff: kd,
            shadow_diff: occ.iter().zip(&r.occluded).filter(|(a, b)| a != b).count(),
            diffuse_diff: dd,
            ties: pt + kt + dt,
            sah: st.map(|s| s.sah),
            memory_bytes: st.map(|s| s.memory_bytes),
        });
        pb.inc(1);
    }
    let (engine, build, update) = pipe.labels();
    Ok(RunRec {
        scenario: sc.name(),
        engine,
        build,
        update,
        setup_ms,
        frames,
        load: (load0, load_average()),
        reference: made_ref,
    })
}
