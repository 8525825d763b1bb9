//! PNG plots with plotters' bitmap backend. Text needs a font: plotters is built with
//! `ab_glyph` (no system font library to link), and a TTF found at run time is registered;
//! without one the plots are skipped with a warning.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use plotters::style::FontStyle;

use super::stats::{RayKind, RunRec};

const FONT_CANDIDATES: [&str; 5] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/liberation/LiberationSans-Regular.ttf",
];

/// Registers a sans-serif font once; the path used, or why none could be.
pub fn init_font() -> Result<String, String> {
    static FONT: std::sync::OnceLock<Result<String, String>> = std::sync::OnceLock::new();
    FONT.get_or_init(|| {
        let env = std::env::var("RTANIM_FONT").ok();
        for p in env.iter().map(String::as_str).chain(FONT_CANDIDATES) {
            if let Ok(bytes) = std::fs::read(p) {
                // plotters keeps font bytes for the whole process.
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return Ok(p.to_string());
                }
            }
        }
        Err(format!(
            "no TTF font found (tried $RTANIM_FONT and {}); install fonts-dejavu-core or set \
             RTANIM_FONT=/path/to/font.ttf",
            FONT_CANDIDATES.join(", ")
        ))
    })
    .clone()
}

#[derive(Clone, Copy)]
pub enum Marker {
    Circle,
    Triangle,
    Square,
    Cross,
}

pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub marker: Marker,
    /// Join the points with a line (else markers only).
    pub line: bool,
}

pub struct Panel<'a> {
    pub title: String,
    /// The x values are whole numbers (frames): label only those.
    pub int_x: bool,
    pub x_desc: &'a str,
    pub y_desc: &'a str,
    pub log_x: bool,
    pub log_y: bool,
    pub series: Vec<Series>,
}

pub fn color(i: usize) -> RGBColor {
    const C: [RGBColor; 10] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(90, 90, 90),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    C[i % C.len()]
}

fn axis_label(x: f64) -> String {
    let a = x.abs();
    if a >= 1e6 {
        format!("{}M", trim(x / 1e6))
    } else if a >= 1e4 {
        format!("{}k", trim(x / 1e3))
    } else if a >= 100.0 || x == x.round() {
        format!("{x:.0}")
    } else if a >= 1.0 {
        format!("{x:.1}")
    } else {
        format!("{x:.2}")
    }
}

fn trim(v: f64) -> String {
    let s = format!("{v:.1}");
    s.strip_suffix(".0").map(str::to_string).unwrap_or(s)
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// Draws one panel on `area`; log axes use plotters' logarithmic coordinates.
fn draw_panel(area: &Area, p: &Panel) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Debug| format!("plot: {e:?}");
    let ok = |v: f64, log: bool| v.is_finite() && (!log || v > 0.0);
    let pts: Vec<(f64, f64)> = p
        .series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .filter(|&(x, y)| ok(x, p.log_x) && ok(y, p.log_y))
        .collect();
    if pts.is_empty() {
        return Ok(());
    }
    let (mut x0, mut x1, mut y0, mut y1) = pts.iter().fold(
        (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ),
        |(a, b, c, d), &(x, y)| (a.min(x), b.max(x), c.min(y), d.max(y)),
    );
    // Room around the data, and above it for the legend box (one line per series).
    let legend = 1.0 + (0.08 * p.series.len() as f64).min(1.2);
    let pad = |lo: &mut f64, hi: &mut f64, log: bool, zero: bool, top: f64| {
        if log {
            *lo /= 1.4;
            *hi *= 1.4 * top.powf(3.0);
        } else {
            let span = (*hi - *lo).max((hi.abs() * 0.1).max(1e-6));
            *lo -= span * 0.08;
            *hi += span * (0.1 + (top - 1.0));
            if zero && *lo > 0.0 && *lo < span {
                *lo = 0.0;
            }
        }
    };
    pad(&mut x0, &mut x1, p.log_x, false, 1.0);
    pad(&mut y0, &mut y1, p.log_y, true, legend);
    let ix = p.int_x;
    let xfmt = move |v: &f64| {
        if ix && (v - v.round()).abs() > 1e-6 {
            String::new()
        } else {
            axis_label(*v)
        }
    };
    let xn = if ix {
        ((x1 - x0).ceil() as usize + 1).min(13)
    } else {
        10
    };
    let builder = || {
        let mut b = ChartBuilder::on(area);
        b.caption(&p.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(64);
        b
    };
    // One body for the four axis kinds (their coordinate types differ).
    macro_rules! draw {
        ($xr:expr, $yr:expr) => {{
            let mut chart = builder()
                .build_cartesian_2d($xr, $yr)
                .map_err(|e| err(&e))?;
            chart
                .configure_mesh()
                .x_desc(p.x_desc)
                .y_desc(p.y_desc)
                .x_labels(xn)
                .x_label_formatter(&xfmt)
                .y_label_formatter(&|v| axis_label(*v))
                .label_style(("sans-serif", 14))
                .axis_desc_style(("sans-serif", 15))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(|e| err(&e))?;
            let (lx, ly) = (p.log_x, p.log_y);
            for s in &p.series {
                let c = s.color;
                let data: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .filter(|&&(x, y)| ok(x, lx) && ok(y, ly))
                    .copied()
                    .collect();
                if s.line {
                    chart
                        .draw_series(LineSeries::new(data.iter().copied(), c.stroke_width(2)))
                        .map_err(|e| err(&e))?;
                }
                let big = if s.line { 4 } else { 6 };
                let line = s.line;
                // The legend shows the marker, on a short line when the series has one.
                let seg = move |x: i32, y: i32| {
                    let pts = if line {
                        vec![(0, 0), (20, 0)]
                    } else {
                        vec![(10, 0)]
                    };
                    EmptyElement::at((x, y)) + PathElement::new(pts, c.stroke_width(2))
                };
                match s.marker {
                    Marker::Circle => {
                        chart
                            .draw_series(data.iter().map(|&pt| Circle::new(pt, big, c.filled())))
                            .map_err(|e| err(&e))?
                            .label(&s.label)
                            .legend(move |(x, y)| seg(x, y) + Circle::new((10, 0), 4, c.filled()));
                    }
                    Marker::Triangle => {
                        chart
                            .draw_series(
                                data.iter()
                                    .map(|&pt| TriangleMarker::new(pt, big + 2, c.filled())),
                            )
                            .map_err(|e| err(&e))?
                            .label(&s.label)
                            .legend(move |(x, y)| {
                                seg(x, y) + TriangleMarker::new((10, 0), 6, c.filled())
                            });
                    }
                    Marker::Square => {
                        chart
                            .draw_series(data.iter().map(|&pt| {
                                EmptyElement::at(pt)
                                    + Rectangle::new([(-big, -big), (big, big)], c.filled())
                            }))
                            .map_err(|e| err(&e))?
                            .label(&s.label)
                            .legend(move |(x, y)| {
                                seg(x, y) + Rectangle::new([(6, -4), (14, 4)], c.filled())
                            });
                    }
                    Marker::Cross => {
                        chart
                            .draw_series(
                                data.iter()
                                    .map(|&pt| Cross::new(pt, big + 1, c.stroke_width(3))),
                            )
                            .map_err(|e| err(&e))?
                            .label(&s.label)
                            .legend(move |(x, y)| {
                                seg(x, y) + Cross::new((10, 0), 5, c.stroke_width(3))
                            });
                    }
                }
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()
                .map_err(|e| err(&e))?;
        }};
    }
    match (p.log_x, p.log_y) {
        (false, false) => draw!(x0..x1, y0..y1),
        (true, false) => draw!((x0..x1).log_scale(), y0..y1),
        (false, true) => draw!(x0..x1, (y0..y1).log_scale()),
        (true, true) => draw!((x0..x1).log_scale(), (y0..y1).log_scale()),
    }
    Ok(())
}

/// The commit the plots are made at, asked of git at run time (the program may run in a
/// checkout that moved on since it was built, or outside one: then "unknown"); `+dirty` when
/// tracked files differ from it.
pub fn commit_stamp() -> String {
    let repo = env!("CARGO_MANIFEST_DIR");
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .arg("-C")
            .arg(repo)
            .args(args)
            .stderr(std::process::Stdio::null())
            .output()
            .ok()
    };
    let head = git(&["rev-parse", "--short", "HEAD"])
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .filter(|s| !s.is_empty());
    let Some(head) = head else {
        return "unknown".into();
    };
    // `diff --quiet` exits 1 when tracked files differ from HEAD.
    let dirty = git(&["diff", "--quiet", "HEAD"]).is_some_and(|o| o.status.code() == Some(1));
    if dirty {
        format!("{head}+dirty")
    } else {
        head
    }
}

/// Panels side by side (`cols`) or stacked, into one PNG, with `stamp` (what made it) in the
/// bottom right corner.
pub fn save(
    path: &Path,
    panels: &[Panel],
    cols: usize,
    size: (u32, u32),
    stamp: &str,
) -> Result<(), String> {
    let (w, h) = size;
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let err = |e: &dyn std::fmt::Debug| format!("plot: {e:?}");
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let rows = panels.len().div_ceil(cols);
        let areas = root.split_evenly((rows, cols));
        for (a, p) in areas.iter().zip(panels) {
            draw_panel(a, p)?;
        }
        let style = ("sans-serif", 13)
            .into_font()
            .color(&RGBColor(110, 110, 110));
        let (tw, th) = root
            .estimate_text_size(stamp, &style)
            .map_err(|e| err(&e))?;
        let at = ((w - tw.min(w)) as i32 - 6, (h - th.min(h)) as i32 - 4);
        root.draw(&Text::new(stamp, at, style))
            .map_err(|e| err(&e))?;
        root.present().map_err(|e| err(&e))?;
    }
    image::save_buffer(path, &buf, w, h, image::ColorType::Rgb8)
        .map_err(|e| format!("{}: {e}", path.display()))
}

const BLACK_ISH: RGBColor = RGBColor(20, 20, 20);

/// Colour of a configuration: by builder, shifted per engine; Embree in black.
fn config_color(r: &RunRec) -> RGBColor {
    if r.is_embree() {
        return BLACK_ISH;
    }
    let b = ["sweep", "binned", "median", "morton", "default"]
        .iter()
        .position(|b| *b == r.build)
        .unwrap_or(4);
    let e = super::options::ENGINE_NAMES
        .iter()
        .position(|e| *e == r.engine)
        .unwrap_or(0);
    color(e * 5 + b)
}

fn update_marker(u: &str) -> Marker {
    match u {
        "rebuild" => Marker::Triangle,
        "refit-or-rebuild" => Marker::Square,
        "async" => Marker::Cross,
        _ => Marker::Circle,
    }
}

fn update_color(r: &RunRec) -> RGBColor {
    if r.is_embree() {
        return BLACK_ISH;
    }
    let i = ["refit", "rebuild", "refit-or-rebuild", "async"]
        .iter()
        .position(|u| *u == r.update)
        .unwrap_or(4);
    color(i)
}

fn fname(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Every plot the runs allow; returns the files written.
pub fn write_all(
    dir: &Path,
    runs: &[RunRec],
    sweep: &[RunRec],
    info: &str,
    stamp: &str,
) -> Result<Vec<PathBuf>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut out = Vec::new();
    let mut scenarios: Vec<&str> = runs.iter().map(|r| r.scenario.as_str()).collect();
    scenarios.dedup();
    for sc in &scenarios {
        let rs: Vec<&RunRec> = runs.iter().filter(|r| r.scenario == *sc).collect();
        // Frame time over the animation per update strategy (one builder: the reference's).
        let updates: Vec<&RunRec> = {
            let b = rs
                .iter()
                .find(|r| r.reference)
                .map(|r| r.build.clone())
                .unwrap_or_default();
            rs.iter()
                .filter(|r| (r.engine == "bvh" && r.build == b && r.update != "-") || r.is_embree())
                .copied()
                .collect()
        };
        if updates.iter().filter(|r| !r.is_embree()).count() > 1 {
            let label = |r: &RunRec| {
                if r.is_embree() {
                    format!("Embree ({})", r.build)
                } else {
                    format!("{} ({} build)", r.update, r.build)
                }
            };
            let frame_series = |f: &dyn Fn(&super::stats::FrameRec) -> Option<f64>| -> Vec<Series> {
                updates
                    .iter()
                    .map(|r| Series {
                        label: label(r),
                        points: r
                            .frames
                            .iter()
                            .filter_map(|fr| Some((fr.frame as f64, f(fr)?)))
                            .collect(),
                        color: update_color(r),
                        marker: if r.is_embree() {
                            Marker::Circle
                        } else {
                            update_marker(&r.update)
                        },
                        line: true,
                    })
                    .filter(|s| !s.points.is_empty())
                    .collect()
            };
            let panels = [
                Panel {
                    int_x: true,
                    title: format!("{sc}: frame time (update + trace) per update strategy"),
                    x_desc: "frame",
                    y_desc: "frame time (ms)",
                    log_x: false,
                    log_y: false,
                    series: frame_series(&|f| Some(f.update_ms + f.trace_ms())),
                },
                Panel {
                    int_x: true,
                    title: format!("{sc}: update time (edits + end_frame)"),
                    x_desc: "frame",
                    y_desc: "update (ms)",
                    log_x: false,
                    log_y: false,
                    series: frame_series(&|f| Some(f.update_ms)),
                },
                Panel {
                    int_x: true,
                    title: format!("{sc}: SAH cost summed over objects (refit drift)"),
                    x_desc: "frame",
                    y_desc: "SAH cost",
                    log_x: false,
                    log_y: false,
                    series: frame_series(&|f| f.sah),
                },
            ];
            let p = dir.join(format!("frame_time_{}.png", fname(sc)));
            save(&p, &panels, 1, (1100, 1300), stamp)?;
            out.push(p);
        }
        // Build (or per-frame update) time against trace time, one point per configuration.
        // Where frames change next to nothing (static), the set-up build is the cost to show;
        // elsewhere the per-frame update (refits, rebuilds, the top level, new objects).
        let rigid = rs
            .iter()
            .all(|r| r.update == "-" && r.update_ms() < 0.05 * r.setup_ms);
        let series: Vec<Series> = rs
            .iter()
            .map(|r| Series {
                label: if r.is_embree() {
                    format!("embree/{}", r.build)
                } else if r.update == "-" {
                    format!("{}/{}", r.engine, r.build)
                } else {
                    r.config()
                },
                points: vec![(if rigid { r.setup_ms } else { r.update_ms() }, r.trace_ms())],
                color: config_color(r),
                marker: update_marker(&r.update),
                line: false,
            })
            .collect();
        let panel = Panel {
            int_x: false,
            title: format!(
                "{sc}: {} vs trace time ({info})",
                if rigid { "build" } else { "update" }
            ),
            x_desc: if rigid {
                "set-up build time, all objects (ms)"
            } else {
                "update time per frame, median (ms)"
            },
            y_desc: "trace time per frame, median (ms)",
            log_x: false,
            log_y: false,
            series,
        };
        let p = dir.join(format!("build_vs_trace_{}.png", fname(sc)));
        save(&p, &[panel], 1, (1100, 700), stamp)?;
        out.push(p);
    }
    if !sweep.is_empty() {
        let mut labels: Vec<String> = sweep
            .iter()
            .map(|r| format!("{}/{}", r.engine, r.build))
            .collect();
        labels.sort();
        labels.dedup();
        let by = |f: &dyn Fn(&RunRec) -> f64| -> Vec<Series> {
            labels
                .iter()
                .map(|l| Series {
                    label: l.clone(),
                    points: sweep
                        .iter()
                        .filter(|r| format!("{}/{}", r.engine, r.build) == *l)
                        .map(|r| (r.triangles() as f64, f(r)))
                        .collect(),
                    color: sweep
                        .iter()
                        .find(|r| format!("{}/{}", r.engine, r.build) == *l)
                        .map_or(BLACK_ISH, config_color),
                    marker: Marker::Circle,
                    line: true,
                })
                .collect()
        };
        let panels = [
            Panel {
                int_x: false,
                title: "static: build time vs triangles".into(),
                x_desc: "triangles (log)",
                y_desc: "build time (ms, log)",
                log_x: true,
                log_y: true,
                series: by(&|r| r.setup_ms),
            },
            Panel {
                int_x: false,
                title: "static: primary rays vs triangles".into(),
                x_desc: "triangles (log)",
                y_desc: "primary Mrays/s (1 thread)",
                log_x: true,
                log_y: false,
                series: by(&|r| r.mrays(RayKind::Primary)),
            },
        ];
        let p = dir.join("scaling.png");
        save(&p, &panels, 2, (1500, 650), stamp)?;
        out.push(p);
    }
    Ok(out)
}
