//! CSV output: `<scenario>.csv` with one row per frame x configuration, and `summary.csv`
//! with one row per scenario x configuration (the table's medians).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::stats::{RayKind, RunRec};
use super::table::ratio;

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

pub fn write(dir: &Path, runs: &[RunRec]) -> std::io::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let mut written = Vec::new();
    let mut scenarios: Vec<&str> = runs.iter().map(|r| r.scenario.as_str()).collect();
    scenarios.dedup();
    for sc in scenarios {
        let mut s = String::from(
            "scenario,engine,build,update,frame,objects,instances,triangles,update_ms,primary_ms,\
             packet_ms,shadow_ms,diffuse_ms,primary_rays,shadow_rays,diffuse_rays,primary_hits,\
             packet_hits,shadow_occluded,diffuse_hits,primary_diff,packet_diff,shadow_diff,\
             diffuse_diff,ties,sah,memory_bytes\n",
        );
        for r in runs.iter().filter(|r| r.scenario == sc) {
            for f in &r.frames {
                let _ = writeln!(
                    s,
                    "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                    r.scenario,
                    r.engine,
                    r.build,
                    r.update,
                    f.frame,
                    f.objects,
                    f.instances,
                    f.triangles,
                    num(f.update_ms),
                    num(f.primary_ms),
                    num(f.packet_ms),
                    num(f.shadow_ms),
                    num(f.diffuse_ms),
                    f.primary_rays,
                    f.shadow_rays,
                    f.diffuse_rays,
                    f.primary_hits,
                    f.packet_hits,
                    f.shadow_hits,
                    f.diffuse_hits,
                    f.primary_diff,
                    f.packet_diff,
                    f.shadow_diff,
                    f.diffuse_diff,
                    f.ties,
                    opt(f.sah.map(num)),
                    opt(f.memory_bytes),
                );
            }
        }
        let p = dir.join(format!("{sc}.csv"));
        std::fs::write(&p, s)?;
        written.push(p);
    }
    let mut s = String::from(
        "scenario,engine,build,update,frames,triangles,setup_ms,update_ms,trace_ms,frame_ms,\
         primary_mrays,shadow_mrays,diffuse_mrays,packet_mrays,sah,memory_mb,rays,hits,diffs,ties,\
         reference,speed_vs_embree_update,speed_vs_embree_trace,speed_vs_embree_packet,\
         load_before,load_after\n",
    );
    for r in runs {
        let em = runs
            .iter()
            .find(|e| e.is_embree() && e.scenario == r.scenario && !r.is_embree());
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.scenario,
            r.engine,
            r.build,
            r.update,
            r.frames.len(),
            r.triangles(),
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
            r.rays(),
            r.hits(),
            r.diffs(),
            r.ties(),
            r.reference,
            opt(em.map(|e| num(ratio(r.update_ms(), e.update_ms())))),
            opt(em.map(|e| num(ratio(r.trace_ms(), e.trace_ms())))),
            opt(em.map(|e| num(r.mrays(RayKind::Packet) / e.mrays(RayKind::Packet)))),
            num(r.load.0),
            num(r.load.1),
        );
    }
    let p = dir.join("summary.csv");
    std::fs::write(&p, s)?;
    written.push(p);
    Ok(written)
}
