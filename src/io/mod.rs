//! Mesh and animation file loaders (used by tests, examples, the demo and the benchmarks; the
//! engine itself takes arrays).
//!
//! One format per file: OFF, Wavefront OBJ, PLY, Quake II MD2 and glTF 2.0. OBJ, PLY and glTF
//! are behind the cargo features `obj`, `ply` and `gltf` (all three: `loaders`, which the
//! `rtanim` program enables), so that a user of the library alone builds none of their
//! dependencies; OFF and MD2 need none and are always there. Every loader
//! returns a [`LoadError`] naming the file, a [`Position`] and a reason for malformed input and
//! never panics: counts and offsets read from a file are checked against its length before
//! anything is allocated for them.

#[cfg(feature = "gltf")]
mod gltf;
mod md2;
#[cfg(feature = "obj")]
mod obj;
mod off;
#[cfg(feature = "ply")]
mod ply;

use std::fmt;
use std::ops::Range;
use std::path::Path;

#[cfg(feature = "gltf")]
pub use self::gltf::{load_gltf, parse_gltf};
pub use md2::{load_md2, parse_md2, Md2, Md2Clip, Md2Frame, MD2_FRAME_RATE};
#[cfg(feature = "obj")]
pub use obj::{load_obj, parse_obj};
pub use off::{load_off, parse_off};
#[cfg(feature = "ply")]
pub use ply::{load_ply, parse_ply};

/// What a loader returns: the geometry layer's plain mesh.
pub use crate::geometry::MeshData;

/// Where in a file a problem was found.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Position {
    /// Nothing more precise than the file (it could not be read, or its name is the problem).
    Unknown,
    /// A 1-based line of a text format.
    Line(usize),
    /// A byte offset from the start of a binary file.
    Byte(u64),
    /// A path inside a glTF JSON document, such as `accessors[2].count`.
    Json(String),
}

/// A malformed input: which file, where and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LoadError {
    pub file: String,
    pub position: Position,
    pub reason: String,
}

impl LoadError {
    pub fn new(file: impl Into<String>, position: Position, reason: impl Into<String>) -> Self {
        LoadError {
            file: file.into(),
            position,
            reason: reason.into(),
        }
    }

    /// The line, for errors in text formats.
    pub fn line(&self) -> Option<usize> {
        match self.position {
            Position::Line(l) => Some(l),
            _ => None,
        }
    }

    /// The byte offset, for errors in binary formats.
    pub fn byte(&self) -> Option<u64> {
        match self.position {
            Position::Byte(b) => Some(b),
            _ => None,
        }
    }
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.position {
            Position::Unknown => write!(f, "{}: {}", self.file, self.reason),
            Position::Line(n) => write!(f, "{}:line {n}: {}", self.file, self.reason),
            Position::Byte(n) => write!(f, "{}:byte {n}: {}", self.file, self.reason),
            Position::Json(p) => write!(f, "{}:json {p}: {}", self.file, self.reason),
        }
    }
}

impl std::error::Error for LoadError {}

/// Reads a whole file, naming it in the error.
pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>, LoadError> {
    std::fs::read(path).map_err(|e| {
        LoadError::new(
            path.display().to_string(),
            Position::Unknown,
            format!("cannot read: {e}"),
        )
    })
}

/// The bytes as UTF-8 text, or an error at the line of the first invalid byte.
pub(crate) fn utf8_text<'a>(bytes: &'a [u8], file: &str) -> Result<&'a str, LoadError> {
    std::str::from_utf8(bytes).map_err(|e| {
        let good = &bytes[..e.valid_up_to()];
        let line = 1 + good.iter().filter(|&&b| b == b'\n').count();
        LoadError::new(
            file,
            Position::Line(line),
            format!("invalid UTF-8 at byte {}", e.valid_up_to()),
        )
    })
}

/// The lower-cased extension that picks the loader.
fn extension(path: &Path) -> Result<String, LoadError> {
    path.extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .ok_or_else(|| {
            LoadError::new(
                path.display().to_string(),
                Position::Unknown,
                "no file extension to choose a loader by (expected off, obj, ply, md2, gltf or glb)",
            )
        })
}

/// A format this build left out (its cargo feature is off).
#[allow(dead_code)] // unused when every format's feature is on
fn not_built(path: &Path, feature: &str) -> LoadError {
    LoadError::new(
        path.display().to_string(),
        Position::Unknown,
        format!("this build of rtanim has no {feature} loader (enable the cargo feature `{feature}` or `loaders`)"),
    )
}

fn unknown_extension(path: &Path, ext: &str) -> LoadError {
    LoadError::new(
        path.display().to_string(),
        Position::Unknown,
        format!("unknown extension '.{ext}' (expected off, obj, ply, md2, gltf or glb)"),
    )
}

/// Loads a static mesh, choosing the format by extension (case-insensitive): `off`, `obj`,
/// `ply`, `md2` (its first frame) or `gltf`/`glb` (the default scene at t = 0).
pub fn load_mesh(path: impl AsRef<Path>) -> Result<MeshData, LoadError> {
    let path = path.as_ref();
    match extension(path)?.as_str() {
        "off" => load_off(path),
        #[cfg(feature = "obj")]
        "obj" => load_obj(path),
        #[cfg(feature = "ply")]
        "ply" => load_ply(path),
        "md2" => Ok(load_md2(path)?.frame_mesh(0)),
        #[cfg(feature = "gltf")]
        "gltf" | "glb" => Ok(load_gltf(path)?.mesh_at(0.0)),
        #[cfg(not(feature = "obj"))]
        "obj" => Err(not_built(path, "obj")),
        #[cfg(not(feature = "ply"))]
        "ply" => Err(not_built(path, "ply")),
        #[cfg(not(feature = "gltf"))]
        "gltf" | "glb" => Err(not_built(path, "gltf")),
        ext => Err(unknown_extension(path, ext)),
    }
}

/// Loads an animated mesh, choosing the format by extension like [`load_mesh`]. MD2 keyframes
/// play at [`MD2_FRAME_RATE`]; glTF plays all of its animations together; the static formats
/// give a one-pose animation of duration 0.
pub fn load_animation(path: impl AsRef<Path>) -> Result<Animation, LoadError> {
    let path = path.as_ref();
    match extension(path)?.as_str() {
        "off" => Ok(load_off(path)?.into()),
        #[cfg(feature = "obj")]
        "obj" => Ok(load_obj(path)?.into()),
        #[cfg(feature = "ply")]
        "ply" => Ok(load_ply(path)?.into()),
        "md2" => Ok(load_md2(path)?.into()),
        #[cfg(feature = "gltf")]
        "gltf" | "glb" => load_gltf(path),
        #[cfg(not(feature = "obj"))]
        "obj" => Err(not_built(path, "obj")),
        #[cfg(not(feature = "ply"))]
        "ply" => Err(not_built(path, "ply")),
        #[cfg(not(feature = "gltf"))]
        "gltf" | "glb" => Err(not_built(path, "gltf")),
        ext => Err(unknown_extension(path, ext)),
    }
}

/// A named part of an animation's timeline, in seconds: `[start, end)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Clip {
    pub name: String,
    pub start: f32,
    pub end: f32,
}

/// A triangle mesh whose vertices move over time: fixed topology, positions evaluated at any
/// time `t` in seconds. The timeline loops: `t` is taken modulo [`Animation::duration`].
#[derive(Clone, Debug)]
pub struct Animation {
    pub triangles: Vec<[u32; 3]>,
    motion: Motion,
    clips: Vec<Clip>,
    duration: f32,
    vertex_count: usize,
}

#[derive(Clone, Debug)]
enum Motion {
    Static(Vec<[f32; 3]>),
    /// Vertex keyframes at a fixed rate; each clip owns a range of frames.
    Keyframes {
        frames: Vec<Vec<[f32; 3]>>,
        rate: f32,
        clip_frames: Vec<Range<usize>>,
    },
    #[cfg(feature = "gltf")]
    Gltf(Box<gltf::Rig>),
}

impl From<MeshData> for Animation {
    fn from(mesh: MeshData) -> Self {
        Animation {
            vertex_count: mesh.vertices.len(),
            triangles: mesh.triangles,
            motion: Motion::Static(mesh.vertices),
            clips: Vec::new(),
            duration: 0.0,
        }
    }
}

impl Animation {
    /// Keyframe animation: every frame has the same vertex count (checked by the caller), frame
    /// `i` is shown at `i / rate` seconds and the last frame blends back into the first.
    pub(crate) fn keyframes(
        triangles: Vec<[u32; 3]>,
        frames: Vec<Vec<[f32; 3]>>,
        rate: f32,
        clips: Vec<(String, Range<usize>)>,
    ) -> Self {
        debug_assert!(!frames.is_empty() && rate > 0.0);
        let vertex_count = frames.first().map_or(0, Vec::len);
        let duration = frames.len() as f32 / rate;
        let (clips, clip_frames) = clips
            .into_iter()
            .map(|(name, r)| {
                let clip = Clip {
                    name,
                    start: r.start as f32 / rate,
                    end: r.end as f32 / rate,
                };
                (clip, r)
            })
            .unzip();
        Animation {
            triangles,
            motion: Motion::Keyframes {
                frames,
                rate,
                clip_frames,
            },
            clips,
            duration,
            vertex_count,
        }
    }

    #[cfg(feature = "gltf")]
    pub(crate) fn rigged(
        triangles: Vec<[u32; 3]>,
        rig: gltf::Rig,
        clips: Vec<Clip>,
        duration: f32,
    ) -> Self {
        Animation {
            vertex_count: rig.vertex_count(),
            triangles,
            motion: Motion::Gltf(Box::new(rig)),
            clips,
            duration,
        }
    }

    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }

    /// Length of the looping timeline in seconds; 0 for a static mesh.
    pub fn duration(&self) -> f32 {
        self.duration
    }

    /// Named parts of the timeline: MD2 frame-name groups, glTF animations.
    pub fn clips(&self) -> &[Clip] {
        &self.clips
    }

    /// The vertex positions at time `t` (wrapped into `[0, duration)`), replacing `out`'s
    /// contents. A non-finite `t` is taken as 0.
    pub fn vertices_at(&self, t: f32, out: &mut Vec<[f32; 3]>) {
        let t = wrap(t, self.duration);
        match &self.motion {
            Motion::Static(v) => {
                out.clear();
                out.extend_from_slice(v);
            }
            Motion::Keyframes { frames, rate, .. } => {
                blend_frames(frames, 0..frames.len(), t * rate, out)
            }
            #[cfg(feature = "gltf")]
            Motion::Gltf(rig) => rig.evaluate(None, t, out),
        }
    }

    /// The vertex positions at time `t` of clip `clip` played on its own and looping within
    /// itself (`t` is measured from the clip's start). A glTF clip applies only that animation's
    /// channels; an MD2 clip blends its last frame back into its own first frame. An index out
    /// of range gives the same as [`Animation::vertices_at`].
    pub fn clip_vertices_at(&self, clip: usize, t: f32, out: &mut Vec<[f32; 3]>) {
        let Some(c) = self.clips.get(clip) else {
            return self.vertices_at(t, out);
        };
        let t = wrap(t, c.end - c.start);
        match &self.motion {
            Motion::Static(v) => {
                out.clear();
                out.extend_from_slice(v);
            }
            Motion::Keyframes {
                frames,
                rate,
                clip_frames,
            } => blend_frames(frames, clip_frames[clip].clone(), t * rate, out),
            #[cfg(feature = "gltf")]
            Motion::Gltf(rig) => rig.evaluate(Some(clip), t, out),
        }
    }

    /// The mesh at time `t`.
    pub fn mesh_at(&self, t: f32) -> MeshData {
        let mut vertices = Vec::with_capacity(self.vertex_count);
        self.vertices_at(t, &mut vertices);
        MeshData {
            vertices,
            triangles: self.triangles.clone(),
        }
    }
}

/// `t` modulo `d` in `[0, d)`; 0 when there is no timeline or `t` is not finite.
fn wrap(t: f32, d: f32) -> f32 {
    if !(d > 0.0 && d.is_finite() && t.is_finite()) {
        return 0.0;
    }
    let r = t.rem_euclid(d);
    // rem_euclid of a tiny negative t rounds up to d itself.
    if r < d {
        r
    } else {
        0.0
    }
}

/// Linear blend at fractional frame `f` (from the start of `range`) between consecutive frames
/// of `range`, the last one blending into the first.
fn blend_frames(frames: &[Vec<[f32; 3]>], range: Range<usize>, f: f32, out: &mut Vec<[f32; 3]>) {
    out.clear();
    let n = range.len();
    if n == 0 {
        return;
    }
    let i = (f.max(0.0).floor() as usize).min(n - 1);
    let s = (f - i as f32).clamp(0.0, 1.0);
    let a = &frames[range.start + i];
    let b = &frames[range.start + (i + 1) % n];
    out.extend(a.iter().zip(b).map(|(p, q)| {
        [
            p[0] + (q[0] - p[0]) * s,
            p[1] + (q[1] - p[1]) * s,
            p[2] + (q[2] - p[2]) * s,
        ]
    }));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_names_file_position_and_reason() {
        let e = LoadError::new("a.off", Position::Line(3), "bad");
        assert_eq!(e.to_string(), "a.off:line 3: bad");
        assert_eq!(e.line(), Some(3));
        let e = LoadError::new("a.md2", Position::Byte(12), "bad");
        assert_eq!(e.to_string(), "a.md2:byte 12: bad");
        assert_eq!(e.byte(), Some(12));
        let e = LoadError::new("a.gltf", Position::Json("nodes[1]".into()), "bad");
        assert_eq!(e.to_string(), "a.gltf:json nodes[1]: bad");
        assert_eq!(
            LoadError::new("x", Position::Unknown, "r").to_string(),
            "x: r"
        );
    }

    #[test]
    fn wraps_time() {
        assert_eq!(wrap(2.5, 2.0), 0.5);
        assert_eq!(wrap(-0.5, 2.0), 1.5);
        assert_eq!(wrap(1.0, 0.0), 0.0);
        assert_eq!(wrap(f32::NAN, 2.0), 0.0);
        assert!(wrap(-1e-9, 2.0) < 2.0);
    }

    #[test]
    fn keyframes_blend_and_loop() {
        let frames = vec![
            vec![[0.0, 0.0, 0.0]],
            vec![[2.0, 0.0, 0.0]],
            vec![[4.0, 4.0, 0.0]],
        ];
        let clips = vec![("a".to_string(), 0..2), ("b".to_string(), 2..3)];
        let a = Animation::keyframes(vec![], frames, 2.0, clips);
        assert_eq!(a.duration(), 1.5);
        let mut v = Vec::new();
        a.vertices_at(0.25, &mut v);
        assert_eq!(v, vec![[1.0, 0.0, 0.0]]);
        // Last frame blends back into the first.
        a.vertices_at(1.25, &mut v);
        assert_eq!(v, vec![[2.0, 2.0, 0.0]]);
        a.vertices_at(1.5 + 0.25, &mut v);
        assert_eq!(v, vec![[1.0, 0.0, 0.0]]);
        assert_eq!(a.clips()[1].start, 1.0);
        // Clip "a" loops within its own two frames.
        a.clip_vertices_at(0, 0.75, &mut v);
        assert_eq!(v, vec![[1.0, 0.0, 0.0]]);
        a.clip_vertices_at(1, 0.3, &mut v);
        assert_eq!(v, vec![[4.0, 4.0, 0.0]]);
    }

    #[test]
    fn dispatch_rejects_unknown_extensions() {
        let e = load_mesh("x.stl").unwrap_err();
        assert!(e.reason.contains("unknown extension '.stl'"), "{e}");
        let e = load_animation("noext").unwrap_err();
        assert!(e.reason.contains("no file extension"), "{e}");
        let e = load_mesh("/nonexistent/a.OFF").unwrap_err();
        assert!(e.reason.contains("cannot read"), "{e}");
    }
}
