//! Per-frame records of a run and their medians.

/// One animated frame of one configuration.
#[derive(Clone, Default)]
pub struct FrameRec {
    pub frame: usize,
    pub objects: usize,
    pub instances: usize,
    pub triangles: usize,
    pub update_ms: f64,
    pub primary_ms: f64,
    pub packet_ms: f64,
    pub shadow_ms: f64,
    pub diffuse_ms: f64,
    pub primary_rays: usize,
    pub shadow_rays: usize,
    pub diffuse_rays: usize,
    pub primary_hits: usize,
    pub packet_hits: usize,
    pub shadow_hits: usize,
    pub diffuse_hits: usize,
    /// Rays whose result differs from the reference run's: a hit/miss flip, or another
    /// triangle at another depth (ties are counted apart).
    pub primary_diff: usize,
    pub packet_diff: usize,
    pub shadow_diff: usize,
    pub diffuse_diff: usize,
    /// Rays that found another triangle at the same depth (shared edges), all kinds.
    pub ties: usize,
    pub sah: Option<f64>,
    pub memory_bytes: Option<u64>,
}

impl FrameRec {
    pub fn trace_ms(&self) -> f64 {
        self.primary_ms + self.shadow_ms + self.diffuse_ms
    }
}

/// One configuration replaying one scenario.
#[derive(Clone)]
pub struct RunRec {
    pub scenario: String,
    pub engine: String,
    pub build: String,
    pub update: String,
    pub setup_ms: f64,
    pub frames: Vec<FrameRec>,
    /// Load average before and after (the machine is shared).
    pub load: (f64, f64),
    /// This run made the secondary rays and results the others are compared with.
    pub reference: bool,
}

impl RunRec {
    pub fn config(&self) -> String {
        format!("{}/{}/{}", self.engine, self.build, self.update)
    }
    pub fn is_embree(&self) -> bool {
        self.engine == "embree"
    }
    fn med(&self, f: impl Fn(&FrameRec) -> f64) -> f64 {
        median(&self.frames.iter().map(f).collect::<Vec<_>>())
    }
    pub fn update_ms(&self) -> f64 {
        self.med(|r| r.update_ms)
    }
    pub fn trace_ms(&self) -> f64 {
        self.med(FrameRec::trace_ms)
    }
    pub fn frame_ms(&self) -> f64 {
        self.med(|r| r.update_ms + r.trace_ms())
    }
    /// Median over frames of the per-frame rates.
    pub fn mrays(&self, kind: RayKind) -> f64 {
        self.med(|r| {
            let (n, ms) = match kind {
                RayKind::Primary => (r.primary_rays, r.primary_ms),
                RayKind::Packet => (r.primary_rays, r.packet_ms),
                RayKind::Shadow => (r.shadow_rays, r.shadow_ms),
                RayKind::Diffuse => (r.diffuse_rays, r.diffuse_ms),
            };
            if ms > 0.0 {
                n as f64 / ms / 1e3
            } else {
                f64::NAN
            }
        })
    }
    pub fn sah(&self) -> Option<f64> {
        let v: Vec<f64> = self.frames.iter().filter_map(|r| r.sah).collect();
        (!v.is_empty()).then(|| median(&v))
    }
    pub fn memory_mb(&self) -> Option<f64> {
        let v: Vec<f64> = self
            .frames
            .iter()
            .filter_map(|r| r.memory_bytes)
            .map(|b| b as f64 / 1048576.0)
            .collect();
        (!v.is_empty()).then(|| median(&v))
    }
    pub fn triangles(&self) -> usize {
        self.med(|r| r.triangles as f64) as usize
    }
    pub fn hits(&self) -> usize {
        self.frames
            .iter()
            .map(|r| r.primary_hits + r.shadow_hits + r.diffuse_hits)
            .sum()
    }
    pub fn rays(&self) -> usize {
        self.frames
            .iter()
            .map(|r| r.primary_rays + r.shadow_rays + r.diffuse_rays)
            .sum()
    }
    pub fn ties(&self) -> usize {
        self.frames.iter().map(|r| r.ties).sum()
    }
    pub fn diffs(&self) -> usize {
        self.frames
            .iter()
            .map(|r| r.primary_diff + r.packet_diff + r.shadow_diff + r.diffuse_diff)
            .sum()
    }
}

#[derive(Clone, Copy)]
pub enum RayKind {
    Primary,
    Packet,
    Shadow,
    Diffuse,
}

/// Median (mean of the middle two for an even count); NaN for no values. NaNs sort last.
pub fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

pub fn load_average() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(f64::NAN)
}
