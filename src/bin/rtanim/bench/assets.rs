//! The shared test meshes: where they are (as `scripts/scenes.sh` finds them) and loading them
//! once, normalised to a common size so scenarios can place them without knowing their units.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use glam::Vec3;
use rtanim::io::MeshData;

const FILES: [&str; 4] = ["bunny.off", "armadillo.off", "camel.off", "faerie.md2"];

fn complete(dir: &Path) -> bool {
    FILES
        .iter()
        .all(|f| dir.join(f).metadata().is_ok_and(|m| m.len() > 0))
}

/// `$RTANIM_SCENES` (which must be complete: no silent fallback), else `../shared/scenes`
/// beside the repository, else the cache that `scripts/scenes.sh` fills.
pub fn scenes_dir(explicit: Option<&Path>) -> Result<PathBuf, String> {
    if let Some(d) = explicit {
        return if complete(d) {
            Ok(d.to_path_buf())
        } else {
            Err(format!(
                "--scenes {} lacks one of {}",
                d.display(),
                FILES.join(", ")
            ))
        };
    }
    if let Some(v) = std::env::var_os("RTANIM_SCENES") {
        let d = PathBuf::from(v);
        return if complete(&d) {
            Ok(d)
        } else {
            Err(format!(
                "RTANIM_SCENES={} lacks one of {} (unset it to use ../shared/scenes)",
                d.display(),
                FILES.join(", ")
            ))
        };
    }
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut tried = vec![repo.join("../shared/scenes")];
    if let Ok(cwd) = std::env::current_dir() {
        tried.push(cwd.join("../shared/scenes"));
    }
    let cache = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")));
    if let Some(c) = cache {
        tried.push(c.join("rtanim/scenes"));
    }
    tried.iter().find(|d| complete(d)).cloned().ok_or_else(|| {
        format!(
            "scenes not found (tried {}); run scripts/scenes.sh or set RTANIM_SCENES",
            tried
                .iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )
    })
}

pub struct Assets {
    dir: PathBuf,
    cache: Mutex<HashMap<String, Arc<MeshData>>>,
}

impl Assets {
    pub fn new(dir: PathBuf) -> Self {
        Self {
            dir,
            cache: Mutex::new(HashMap::new()),
        }
    }

    pub fn path(&self, file: &str) -> PathBuf {
        self.dir.join(file)
    }

    /// An OFF mesh scaled to height `height`, centred on the y axis and standing on y = 0.
    pub fn mesh(&self, file: &str, height: f32) -> Result<Arc<MeshData>, String> {
        let key = format!("{file}@{height}");
        if let Some(m) = self.cache.lock().unwrap().get(&key) {
            return Ok(m.clone());
        }
        let mut m = rtanim::io::load_off(self.path(file)).map_err(|e| e.to_string())?;
        normalize(&mut m.vertices, height);
        let m = Arc::new(m);
        self.cache.lock().unwrap().insert(key, m.clone());
        Ok(m)
    }
}

/// Scales and moves `v` in place to height `height`, centred in x and z, standing on y = 0.
pub fn normalize(v: &mut [[f32; 3]], height: f32) {
    let (lo, hi) = bounds(v);
    let s = height / (hi.y - lo.y).max(1e-12);
    let c = (lo + hi) * 0.5;
    for p in v.iter_mut() {
        let q = (Vec3::from(*p) - Vec3::new(c.x, lo.y, c.z)) * s;
        *p = q.into();
    }
}

pub fn bounds(v: &[[f32; 3]]) -> (Vec3, Vec3) {
    v.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(Vec3::from(*p)), hi.max(Vec3::from(*p))),
    )
}
