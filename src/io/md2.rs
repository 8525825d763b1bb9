//! Quake II MD2 keyframe models, parsed by hand. Little-endian: a header of 17 `i32`
//! (`IDP2`, version 8, skin size, frame size, counts of skins, vertices, texture coordinates,
//! triangles, GL commands and frames, then the offsets of those sections and of the end of the
//! file); each frame is `scale[3] f32, translate[3] f32, name[16]` followed by 4 bytes per
//! vertex (3 packed coordinates and a normal index, position = byte * scale + translate);
//! each triangle is 3 `u16` vertex indices and 3 `u16` texture-coordinate indices.
//!
//! Only geometry is read: skins, texture coordinates, normals and GL commands are skipped.
//! Coordinates and winding are kept as in the file (Quake's z-up frame).

use std::ops::Range;
use std::path::Path;

use super::{Animation, LoadError, MeshData, Position};

/// Quake II animates models at 10 frames per second.
pub const MD2_FRAME_RATE: f32 = 10.0;

const HEADER_LEN: usize = 17 * 4;
const FRAME_HEADER_LEN: usize = 40;

/// A decoded MD2 model: every frame has the same vertex count, which the triangles index.
#[derive(Clone, Debug, PartialEq)]
pub struct Md2 {
    pub triangles: Vec<[u32; 3]>,
    pub frames: Vec<Md2Frame>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Md2Frame {
    pub name: String,
    pub vertices: Vec<[f32; 3]>,
}

/// A run of consecutive frames forming one named animation.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Md2Clip {
    pub name: String,
    pub frames: Range<usize>,
}

impl Md2 {
    /// Frame `i` (clamped to the last frame) as a mesh.
    pub fn frame_mesh(&self, i: usize) -> MeshData {
        let vertices = self
            .frames
            .get(i.min(self.frames.len().saturating_sub(1)))
            .map(|f| f.vertices.clone())
            .unwrap_or_default();
        MeshData {
            vertices,
            triangles: self.triangles.clone(),
        }
    }

    /// The named animations, from the frame names: the name without its trailing digits
    /// ("stand01" -> "stand") groups consecutive frames. Quake II numbers some animations
    /// `<name><variant><2-digit frame>` ("pain101".."pain104", "pain201"..): where such a
    /// group's numbering jumps to another hundred or restarts, it is split and each part keeps
    /// its variant digit ("pain1", "pain2").
    pub fn clips(&self) -> Vec<Md2Clip> {
        clips_from_names(self.frames.iter().map(|f| f.name.as_str()))
    }
}

impl From<Md2> for Animation {
    fn from(md2: Md2) -> Self {
        let clips = md2
            .clips()
            .into_iter()
            .map(|c| (c.name, c.frames))
            .collect();
        let frames = md2.frames.into_iter().map(|f| f.vertices).collect();
        Animation::keyframes(md2.triangles, frames, MD2_FRAME_RATE, clips)
    }
}

fn split_digits(name: &str) -> (&str, &str) {
    let base = name.trim_end_matches(|c: char| c.is_ascii_digit());
    (base, &name[base.len()..])
}

fn clips_from_names<'a>(names: impl Iterator<Item = &'a str>) -> Vec<Md2Clip> {
    // A frame's index, trailing number and count of trailing digits.
    struct Numbered(usize, u64, usize);
    // Runs of frames with equal base names, then each run split where its numbering breaks.
    let mut runs: Vec<(String, Vec<Numbered>)> = Vec::new();
    for (i, name) in names.enumerate() {
        let (base, digits) = split_digits(name);
        // Numbers too long for u64 cannot be frame numbers that matter: treat them as 0.
        let num = digits.parse::<u64>().unwrap_or(0);
        match runs.last_mut() {
            Some((b, frames)) if b == base => frames.push(Numbered(i, num, digits.len())),
            _ => runs.push((base.to_string(), vec![Numbered(i, num, digits.len())])),
        }
    }
    let mut clips = Vec::new();
    for (base, frames) in runs {
        let mut parts: Vec<Range<usize>> = Vec::new();
        let mut start = 0;
        for k in 1..frames.len() {
            let (prev, cur) = (&frames[k - 1], &frames[k]);
            // Unnumbered frames ("frame", "frame", ...) stay together.
            let restart = cur.2 > 0 && prev.2 > 0 && cur.1 <= prev.1;
            let new_hundred = cur.2 >= 3 && prev.2 >= 3 && cur.1 / 100 != prev.1 / 100;
            if restart || new_hundred {
                parts.push(start..k);
                start = k;
            }
        }
        parts.push(start..frames.len());
        let split = parts.len() > 1;
        for p in parts {
            let Numbered(first, num, ndigits) = frames[p.start];
            let name = if split && ndigits >= 3 {
                format!("{base}{}", num / 100)
            } else {
                base.clone()
            };
            clips.push(Md2Clip {
                name,
                frames: first..frames[p.end - 1].0 + 1,
            });
        }
    }
    clips
}

pub fn load_md2(path: impl AsRef<Path>) -> Result<Md2, LoadError> {
    let path = path.as_ref();
    parse_md2(&super::read_file(path)?, &path.display().to_string())
}

/// Parses an MD2 file held in memory; `file` names it in errors.
pub fn parse_md2(data: &[u8], file: &str) -> Result<Md2, LoadError> {
    let err = |at: usize, reason: String| LoadError::new(file, Position::Byte(at as u64), reason);
    if data.len() < HEADER_LEN {
        return Err(err(
            data.len(),
            format!(
                "file ends inside the {HEADER_LEN}-byte header ({} bytes)",
                data.len()
            ),
        ));
    }
    if &data[..4] != b"IDP2" {
        return Err(err(
            0,
            format!(
                "not an MD2 file: magic is {:?}, expected \"IDP2\"",
                &data[..4]
            ),
        ));
    }
    let field = |k: usize| i32::from_le_bytes(data[4 * k..4 * k + 4].try_into().unwrap());
    let version = field(1);
    if version != 8 {
        return Err(err(
            4,
            format!("unsupported MD2 version {version}, expected 8"),
        ));
    }
    // Header fields that must be non-negative, as byte offset of the field and value.
    let count = |k: usize, what: &str| -> Result<usize, LoadError> {
        usize::try_from(field(k)).map_err(|_| err(4 * k, format!("negative {what} {}", field(k))))
    };
    let frame_size = count(4, "frame size")?;
    let num_vertices = count(6, "vertex count")?;
    let num_tris = count(8, "triangle count")?;
    let num_frames = count(10, "frame count")?;
    let ofs_tris = count(13, "triangle offset")?;
    let ofs_frames = count(14, "frame offset")?;
    let ofs_end = count(16, "end offset")?;

    if ofs_end > data.len() {
        return Err(err(
            data.len(),
            format!(
                "file truncated: header says it is {ofs_end} bytes long, it has {}",
                data.len()
            ),
        ));
    }
    if num_frames == 0 {
        return Err(err(40, "model has no frames".into()));
    }
    let vertex_bytes = num_vertices
        .checked_mul(4)
        .and_then(|v| v.checked_add(FRAME_HEADER_LEN));
    match vertex_bytes {
        Some(need) if need <= frame_size => {}
        _ => {
            return Err(err(
                16,
                format!("frame size {frame_size} is too small for {num_vertices} vertices"),
            ))
        }
    }
    // A section must lie within the file; checked before anything is allocated for it.
    let section = |ofs: usize, n: usize, size: usize, what: &str, field_at: usize| match n
        .checked_mul(size)
        .and_then(|len| len.checked_add(ofs))
    {
        Some(end) if end <= data.len() => Ok(ofs..end),
        _ => Err(err(
            field_at,
            format!(
                "{n} {what} of {size} bytes at offset {ofs} run past the end of the {}-byte file",
                data.len()
            ),
        )),
    };
    let tris = section(ofs_tris, num_tris, 12, "triangles", 52)?;
    let frames = section(ofs_frames, num_frames, frame_size, "frames", 56)?;

    let u16_at = |at: usize| u16::from_le_bytes([data[at], data[at + 1]]);
    let f32_at = |at: usize| f32::from_le_bytes(data[at..at + 4].try_into().unwrap());

    let mut triangles = Vec::with_capacity(num_tris);
    for at in tris.step_by(12) {
        let mut t = [0u32; 3];
        for (k, v) in t.iter_mut().enumerate() {
            let i = u16_at(at + 2 * k);
            if usize::from(i) >= num_vertices {
                return Err(err(
                    at + 2 * k,
                    format!("vertex index {i} out of range for {num_vertices} vertices"),
                ));
            }
            *v = u32::from(i);
        }
        triangles.push(t);
    }

    let mut out = Vec::with_capacity(num_frames);
    for at in frames.step_by(frame_size) {
        let mut scale = [0f32; 3];
        let mut translate = [0f32; 3];
        for k in 0..3 {
            scale[k] = f32_at(at + 4 * k);
            translate[k] = f32_at(at + 12 + 4 * k);
        }
        if let Some(k) = (0..6).find(|&k| !f32_at(at + 4 * k).is_finite()) {
            return Err(err(
                at + 4 * k,
                format!(
                    "non-finite frame {} {}",
                    if k < 3 { "scale" } else { "translation" },
                    f32_at(at + 4 * k)
                ),
            ));
        }
        let raw_name = &data[at + 24..at + 40];
        let len = raw_name.iter().position(|&b| b == 0).unwrap_or(16);
        let name = String::from_utf8_lossy(&raw_name[..len]).into_owned();
        let verts = &data[at + FRAME_HEADER_LEN..at + FRAME_HEADER_LEN + 4 * num_vertices];
        let mut vertices = Vec::with_capacity(num_vertices);
        for (j, v) in verts.chunks_exact(4).enumerate() {
            let p = [
                f32::from(v[0]) * scale[0] + translate[0],
                f32::from(v[1]) * scale[1] + translate[1],
                f32::from(v[2]) * scale[2] + translate[2],
            ];
            // Finite scale and translation can still overflow.
            if !p.iter().all(|c| c.is_finite()) {
                return Err(err(
                    at + FRAME_HEADER_LEN + 4 * j,
                    format!("vertex {j} of frame '{name}' overflows to a non-finite position"),
                ));
            }
            vertices.push(p);
        }
        out.push(Md2Frame { name, vertices });
    }
    Ok(Md2 {
        triangles,
        frames: out,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A model with `frames` frames of 3 vertices and one triangle.
    fn tiny(frames: &[(&str, f32)]) -> Vec<u8> {
        let nv = 3;
        let frame_size = 40 + 4 * nv;
        let ofs_tris = HEADER_LEN;
        let ofs_frames = ofs_tris + 12;
        let end = ofs_frames + frames.len() * frame_size;
        let header = [
            8,
            1,
            1,
            frame_size as i32,
            0,
            nv as i32,
            0,
            1,
            0,
            frames.len() as i32,
            HEADER_LEN as i32,
            HEADER_LEN as i32,
            ofs_tris as i32,
            ofs_frames as i32,
            end as i32,
            end as i32,
        ];
        let mut d = b"IDP2".to_vec();
        for h in header {
            d.extend_from_slice(&i32::to_le_bytes(h));
        }
        for i in [0u16, 1, 2, 0, 0, 0] {
            d.extend_from_slice(&i.to_le_bytes());
        }
        for (name, x) in frames {
            for f in [1.0f32, 2.0, 0.5, *x, 0.0, -1.0] {
                d.extend_from_slice(&f.to_le_bytes());
            }
            let mut n = [0u8; 16];
            n[..name.len()].copy_from_slice(name.as_bytes());
            d.extend_from_slice(&n);
            for v in [[0u8, 0, 0, 0], [10, 0, 0, 0], [0, 10, 4, 0]] {
                d.extend_from_slice(&v);
            }
        }
        assert_eq!(d.len(), end);
        d
    }

    #[test]
    fn decodes_frames_and_triangles() {
        let m = parse_md2(&tiny(&[("walk1", 0.0), ("walk2", 5.0)]), "t.md2").unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2]]);
        assert_eq!(m.frames.len(), 2);
        assert_eq!(m.frames[1].name, "walk2");
        assert_eq!(
            m.frames[1].vertices,
            vec![[5.0, 0.0, -1.0], [15.0, 0.0, -1.0], [5.0, 20.0, 1.0]]
        );
        let a: Animation = m.into();
        assert_eq!(a.duration(), 0.2);
        let mut v = Vec::new();
        a.vertices_at(0.05, &mut v);
        assert_eq!(v[0], [2.5, 0.0, -1.0]);
    }

    #[test]
    fn groups_frame_names() {
        let names = [
            "stand01", "stand02", "run1", "run2", "run3", "pain101", "pain102", "pain201",
            "pain202", "pain301", "run1", "x", "y",
        ];
        let c = clips_from_names(names.into_iter());
        let got: Vec<(&str, Range<usize>)> = c
            .iter()
            .map(|c| (c.name.as_str(), c.frames.clone()))
            .collect();
        assert_eq!(
            got,
            vec![
                ("stand", 0..2),
                ("run", 2..5),
                ("pain1", 5..7),
                ("pain2", 7..9),
                ("pain3", 9..10),
                ("run", 10..11),
                ("x", 11..12),
                ("y", 12..13)
            ]
        );
        // A plain numbering restart splits without renaming.
        let c = clips_from_names(["a1", "a2", "a1"].into_iter());
        assert_eq!(c.len(), 2);
        assert_eq!(c[1].name, "a");
        let c = clips_from_names(["f", "f", "f", ""].into_iter());
        assert_eq!(c.len(), 2);
        assert_eq!((c[0].frames.clone(), c[1].name.as_str()), (0..3, ""));
    }

    #[test]
    fn rejects_malformed_headers() {
        let good = tiny(&[("a1", 0.0)]);
        let e = parse_md2(&good[..10], "t.md2").unwrap_err();
        assert!(e.reason.contains("header"), "{e}");
        let mut bad = good.clone();
        bad[0] = b'X';
        assert!(parse_md2(&bad, "t").unwrap_err().reason.contains("magic"));
        let mut bad = good.clone();
        bad[4] = 7;
        assert!(parse_md2(&bad, "t")
            .unwrap_err()
            .reason
            .contains("version 7"));
        // 2^31 - 1 vertices in a small file.
        let mut bad = good.clone();
        bad[24..28].copy_from_slice(&i32::MAX.to_le_bytes());
        let e = parse_md2(&bad, "t").unwrap_err();
        assert_eq!(e.position, Position::Byte(16), "{e}");
        // Huge frame count.
        let mut bad = good.clone();
        bad[40..44].copy_from_slice(&i32::MAX.to_le_bytes());
        let e = parse_md2(&bad, "t").unwrap_err();
        assert!(e.reason.contains("past the end"), "{e}");
        // Out-of-range vertex index in the triangle.
        let mut bad = good.clone();
        bad[HEADER_LEN + 2..HEADER_LEN + 4].copy_from_slice(&7u16.to_le_bytes());
        let e = parse_md2(&bad, "t").unwrap_err();
        assert_eq!(e.position, Position::Byte(HEADER_LEN as u64 + 2));
        assert!(e.reason.contains("index 7 out of range"), "{e}");
        // NaN scale.
        let mut bad = good.clone();
        let f = HEADER_LEN + 12;
        bad[f + 4..f + 8].copy_from_slice(&f32::NAN.to_le_bytes());
        let e = parse_md2(&bad, "t").unwrap_err();
        assert!(e.reason.contains("non-finite frame scale"), "{e}");
        assert_eq!(e.position, Position::Byte(f as u64 + 4));
        // Truncated body.
        let e = parse_md2(&good[..good.len() - 1], "t").unwrap_err();
        assert!(e.reason.contains("truncated"), "{e}");
    }
}
