//! CSV output: `<scenario>.csv` with one row per frame x configuration, and `summary.csv`
//! with one row per scenario x configuration (the table's medians).

use std::path::{Path, PathBuf};

use super::stats::{RayKind, RunRec};
use super::table::ratio;

/// Four decimals; an empty field for a value that is not a number (nothing measured).
fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.4}")
    } else {
        String::new()
    }
}

fn opt<T: ToString>(v: Option<T>) -> String {
    v.map_or(String::new(), |v| v.to_string())
}

const FRAME_COLUMNS: [&str; 27] = [
    "scenario",
    "engine",
    "build",
    "update",
    "frame",
    "objects",
    "instances",
    "triangles",
    "update_ms",
    "primary_ms",
    "packet_ms",
    "shadow_ms",
    "diffuse_ms",
    "primary_rays",
    "shadow_rays",
    "diffuse_rays",
    "primary_hits",
    "packet_hits",
    "shadow_occluded",
    "diffuse_hits",
    "primary_diff",
    "packet_diff",
    "shadow_diff",
    "diffuse_diff",
    "ties",
    "sah",
    "memory_bytes",
];

const SUMMARY_COLUMNS: [&str; 26] = [
    "scenario",
    "engine",
    "build",
    "update",
    "frames",
    "triangles",
    "setup_ms",
    "update_ms",
    "trace_ms",
    "frame_ms",
    "primary_mrays",
    "shadow_mrays",
    "diffuse_mrays",
    "packet_mrays",
    "sah",
    "memory_mb",
    "rays",
    "hits",
    "diffs",
    "ties",
    "reference",
    "speed_vs_embree_update",
    "speed_vs_embree_trace",
    "speed_vs_embree_packet",
    "load_before",
    "load_after",
];

fn io(e: csv::Error) -> std::io::Error {
    std::io::Error::other(e)
}

pub fn write(dir: &Path, runs: &[RunRec]) -> std::io::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let mut written = Vec::new();
    let mut scenarios: Vec<&str> = runs.iter().map(|r| r.scenario.as_str()).collect();
    scenarios.dedup();
    for sc in scenarios {
        let p = dir.join(format!("{sc}.csv"));
        let mut w = csv::Writer::from_path(&p).map_err(io)?;
        w.write_record(FRAME_COLUMNS).map_err(io)?;
        for r in runs.iter().filter(|r| r.scenario == sc) {
            for f in &r.frames {
                let row: [String; FRAME_COLUMNS.len()] = [
                    r.scenario.clone(),
                    r.engine.clone(),
                    r.build.clone(),
                    r.update.clone(),
                    f.frame.to_string(),
                    f.objects.to_string(),
                    f.instances.to_string(),
                    f.triangles.to_string(),
                    num(f.update_ms),
                    num(f.primary_ms),
                    num(f.packet_ms),
                    num(f.shadow_ms),
                    num(f.diffuse_ms),
                    f.primary_rays.to_string(),
                    f.shadow_rays.to_string(),
                    f.diffuse_rays.to_string(),
                    f.primary_hits.to_string(),
                    f.packet_hits.to_string(),
                    f.shadow_hits.to_string(),
                    f.diffuse_hits.to_string(),
                    f.primary_diff.to_string(),
                    f.packet_diff.to_string(),
                    f.shadow_diff.to_string(),
                    f.diffuse_diff.to_string(),
                    f.ties.to_string(),
                    opt(f.sah.map(num)),
                    opt(f.memory_bytes),
                ];
                w.write_record(&row).map_err(io)?;
            }
        }
        w.flush()?;
        written.push(p);
    }
    let p = dir.join("summary.csv");
    let mut w = csv::Writer::from_path(&p).map_err(io)?;
    w.write_record(SUMMARY_COLUMNS).map_err(io)?;
    for r in runs {
        let em = runs
            .iter()
            .find(|e| e.is_embree() && e.scenario == r.scenario && !r.is_embree());
        let row: [String; SUMMARY_COLUMNS.len()] = [
            r.scenario.clone(),
            r.engine.clone(),
            r.build.clone(),
            r.update.clone(),
            r.frames.len().to_string(),
            r.triangles().to_string(),
            num(r.setup_ms),
            num(r.update_ms()),
            num(r.trace_ms()),
            num(r.frame_ms()),
            num(r.mrays(RayKind::Primary)),
            num(r.mrays(RayKind::Shadow)),
            num(r.mrays(RayKind::Diffuse)),
            num(r.mrays(RayKind::Packet)),
            opt(r.sah().map(num)),
            opt(r.memory_mb().map(num)),
            r.rays().to_string(),
            r.hits().to_string(),
            r.diffs().to_string(),
            r.ties().to_string(),
            r.reference.to_string(),
            opt(em.map(|e| num(ratio(r.update_ms(), e.update_ms())))),
            opt(em.map(|e| num(ratio(r.trace_ms(), e.trace_ms())))),
            opt(em.map(|e| num(r.mrays(RayKind::Packet) / e.mrays(RayKind::Packet)))),
            num(r.load.0),
            num(r.load.1),
        ];
        w.write_record(&row).map_err(io)?;
    }
    w.flush()?;
    written.push(p);
    Ok(written)
}
