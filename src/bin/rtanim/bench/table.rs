//! The terminal table: one row per scenario x configuration, medians over frames.

use super::stats::{RayKind, RunRec};

fn f(v: f64, prec: usize) -> String {
    if v.is_finite() {
        format!("{v:.prec$}")
    } else {
        "-".into()
    }
}

/// Speed ratio rtanim / Embree from two times (Embree time over rtanim time).
pub fn ratio(rt_ms: f64, em_ms: f64) -> f64 {
    em_ms / rt_ms
}

pub fn print(runs: &[RunRec]) {
    let embree = runs.iter().any(RunRec::is_embree);
    let mut head = vec![
        "scenario",
        "engine",
        "build",
        "update",
        "setup ms",
        "update ms",
        "trace ms",
        "prim Mr/s",
        "shad Mr/s",
        "diff Mr/s",
        "pkt Mr/s",
        "SAH",
        "MB",
        "hits",
        "diffs",
        "ties",
    ];
    if embree {
        head.extend(["xE upd", "xE trace", "xE pkt"]);
    }
    let mut rows: Vec<Vec<String>> = Vec::new();
    for r in runs {
        let em = runs
            .iter()
            .find(|e| e.is_embree() && e.scenario == r.scenario);
        let mut row = vec![
            r.scenario.clone(),
            r.engine.clone(),
            r.build.clone(),
            r.update.clone(),
            f(r.setup_ms, 1),
            f(r.update_ms(), 2),
            f(r.trace_ms(), 1),
            f(r.mrays(RayKind::Primary), 2),
            f(r.mrays(RayKind::Shadow), 2),
            f(r.mrays(RayKind::Diffuse), 2),
            f(r.mrays(RayKind::Packet), 2),
            r.sah().map_or("-".into(), |v| f(v, 1)),
            r.memory_mb().map_or("-".into(), |v| f(v, 1)),
            r.hits().to_string(),
            if r.reference {
                "ref".into()
            } else {
                r.diffs().to_string()
            },
            if r.reference {
                "-".into()
            } else {
                r.ties().to_string()
            },
        ];
        if embree {
            match em.filter(|_| !r.is_embree()) {
                Some(e) => {
                    row.push(f(ratio(r.update_ms(), e.update_ms()), 2));
                    row.push(f(ratio(r.trace_ms(), e.trace_ms()), 2));
                    row.push(f(r.mrays(RayKind::Packet) / e.mrays(RayKind::Packet), 2));
                }
                None => row.extend(["-".into(), "-".into(), "-".into()]),
            }
        }
        rows.push(row);
    }
    let widths: Vec<usize> = (0..head.len())
        .map(|c| {
            rows.iter()
                .map(|r| r[c].len())
                .chain([head[c].len()])
                .max()
                .unwrap_or(0)
        })
        .collect();
    let line = |cells: Vec<String>| {
        let s: Vec<String> = cells
            .iter()
            .enumerate()
            .map(|(c, v)| {
                if c < 4 {
                    format!("{v:<w$}", w = widths[c])
                } else {
                    format!("{v:>w$}", w = widths[c])
                }
            })
            .collect();
        println!("{}", s.join("  ").trim_end());
    };
    line(head.iter().map(|s| s.to_string()).collect());
    println!(
        "{}",
        "-".repeat(widths.iter().sum::<usize>() + 2 * (widths.len() - 1))
    );
    let mut last = String::new();
    for (r, row) in runs.iter().zip(rows) {
        if !last.is_empty() && last != r.scenario {
            println!();
        }
        last.clone_from(&r.scenario);
        line(row);
    }
}
