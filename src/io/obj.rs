//! Wavefront OBJ through the `tobj` crate: faces triangulated (fans), one index per vertex, all
//! objects and groups merged into one mesh. Materials, texture coordinates and normals are
//! ignored, as are points and lines.
//!
//! tobj reports errors without a line number and, for out-of-range or relative indices that
//! reach below zero, can overflow its index arithmetic; so every line is checked here first
//! (giving line-accurate errors) and tobj only ever sees input it accepts.

use std::path::Path;

use super::{LoadError, MeshData, Position};

pub fn load_obj(path: impl AsRef<Path>) -> Result<MeshData, LoadError> {
    let path = path.as_ref();
    parse_obj(&super::read_file(path)?, &path.display().to_string())
}

/// Parses OBJ text held in memory; `file` names it in errors. `mtllib` files are not read.
pub fn parse_obj(data: &[u8], file: &str) -> Result<MeshData, LoadError> {
    let text = super::utf8_text(data, file)?;
    let filtered = check(text, file)?;
    // `..Default::default()` keeps this compiling if another crate in the build enables tobj's
    // feature-gated options (merging, reordering), which stay off by default.
    #[allow(clippy::needless_update)]
    let options = tobj::LoadOptions {
        single_index: true,
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
        ..Default::default()
    };
    let mut reader = filtered.as_bytes();
    let (models, _materials) = tobj::load_obj_buf(&mut reader, &options, |_| {
        Err(tobj::LoadError::OpenFileFailed)
    })
    .map_err(|e| {
        LoadError::new(
            file,
            Position::Unknown,
            format!("OBJ loader (tobj) failed: {e}"),
        )
    })?;

    let mut mesh = MeshData::default();
    for m in &models {
        let m = &m.mesh;
        let base = mesh.vertices.len();
        let n = m.positions.len() / 3;
        if base + n > u32::MAX as usize {
            return Err(LoadError::new(
                file,
                Position::Unknown,
                "more than 2^32 vertices",
            ));
        }
        mesh.vertices
            .extend(m.positions.chunks_exact(3).map(|p| [p[0], p[1], p[2]]));
        for t in m.indices.chunks_exact(3) {
            // tobj builds these itself; checked anyway so a tobj quirk cannot index out of range.
            if t.iter().any(|&i| i as usize >= n) {
                return Err(LoadError::new(
                    file,
                    Position::Unknown,
                    "tobj produced an out-of-range index",
                ));
            }
            let b = base as u32;
            mesh.triangles.push([t[0] + b, t[1] + b, t[2] + b]);
        }
    }
    Ok(mesh)
}

/// Validates every statement tobj interprets, with the line of the first problem, and returns
/// the text to hand to tobj: line statements blanked (tobj would turn `l a b c` into a
/// triangle), line numbering kept.
fn check(text: &str, file: &str) -> Result<String, LoadError> {
    let (mut nv, mut nvt, mut nvn) = (0usize, 0usize, 0usize);
    let mut colours: Option<bool> = None;
    let mut filtered = String::with_capacity(text.len());
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let err = |reason: String| LoadError::new(file, Position::Line(line), reason);
        let mut words = raw.split_whitespace();
        let keep = match words.next() {
            Some("v") => {
                let vals: Vec<&str> = words.collect();
                let p = floats(&vals, 3, "vertex", &err)?;
                match vals.len() {
                    3 => {}
                    4 => {
                        let w = floats(&vals[3..], 1, "vertex w", &err)?[0];
                        if w == 0.0 || !p.iter().all(|c| (c / w).is_finite()) {
                            return Err(err(format!("vertex w = {w} gives no finite position")));
                        }
                    }
                    // x y z r g b: tobj keeps colours per vertex index, so they must parse and
                    // be on every vertex or none (checked below).
                    6 => {
                        floats(&vals[3..], 3, "vertex colour", &err)?;
                    }
                    n => {
                        return Err(err(format!(
                            "vertex has {n} values: expected x y z, x y z w or x y z r g b"
                        )))
                    }
                }
                let has = vals.len() == 6;
                if *colours.get_or_insert(has) != has {
                    return Err(err(format!(
                        "vertex {} {} a colour but the first vertex {}",
                        nv + 1,
                        if has { "has" } else { "lacks" },
                        if has { "does not" } else { "does" }
                    )));
                }
                nv += 1;
                true
            }
            Some("vt") => {
                let vals: Vec<&str> = words.collect();
                floats(&vals, 2, "texture coordinate", &err)?;
                nvt += 1;
                true
            }
            Some("vn") => {
                let vals: Vec<&str> = words.collect();
                floats(&vals, 3, "normal", &err)?;
                nvn += 1;
                true
            }
            Some(kind @ ("f" | "l")) => {
                let mut corners = 0;
                for w in words {
                    let parts: Vec<&str> = w.split('/').collect();
                    if parts.len() > 3 {
                        return Err(err(format!("bad face vertex '{w}': more than v/vt/vn")));
                    }
                    for (k, (s, total)) in parts.iter().zip([nv, nvt, nvn]).enumerate() {
                        if s.is_empty() && k > 0 {
                            continue;
                        }
                        index(
                            s,
                            total,
                            ["vertex", "texture coordinate", "normal"][k],
                            &err,
                        )?;
                    }
                    corners += 1;
                }
                if kind == "f" && corners < 3 {
                    return Err(err(format!("face with {corners} vertices")));
                }
                kind == "f"
            }
            Some("usemtl") => {
                // tobj requires a name after a space.
                let name = raw.split_once(' ').map_or("", |(_, n)| n.trim());
                if name.is_empty() {
                    return Err(err("usemtl without a material name".into()));
                }
                true
            }
            _ => true,
        };
        if keep {
            filtered.push_str(raw);
        }
        filtered.push('\n');
    }
    Ok(filtered)
}

/// The first `n` of `vals` as finite floats.
fn floats(
    vals: &[&str],
    n: usize,
    what: &str,
    err: &dyn Fn(String) -> LoadError,
) -> Result<Vec<f32>, LoadError> {
    if vals.len() < n {
        return Err(err(format!("{what} needs {n} numbers, has {}", vals.len())));
    }
    vals[..n]
        .iter()
        .map(|s| match s.parse::<f32>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(err(format!("non-finite {what} value '{s}'"))),
            Err(_) => Err(err(format!("bad {what} value '{s}'"))),
        })
        .collect()
}

/// Checks a 1-based (or negative, relative) index against the `total` defined so far.
fn index(
    s: &str,
    total: usize,
    what: &str,
    err: &dyn Fn(String) -> LoadError,
) -> Result<(), LoadError> {
    let i: i64 = s
        .parse()
        .map_err(|_| err(format!("bad {what} index '{s}'")))?;
    let ok = match i {
        0 => false,
        i if i > 0 => i as u64 <= total as u64,
        i => i.unsigned_abs() <= total as u64,
    };
    if ok {
        Ok(())
    } else {
        Err(err(format!(
            "{what} index {i} out of range: {total} defined so far"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loads_merges_and_triangulates() {
        let text = "# two objects\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\no a\nf 1 2 3 4\n\
                    o b\nvn 0 0 1\nf -4//1 -3//1 -1//1\nl 1 2 3\n";
        let m = parse_obj(text.as_bytes(), "t.obj").unwrap();
        assert_eq!(m.triangles.len(), 3);
        // The quad is fanned from its first corner.
        let tri = |t: [u32; 3]| t.map(|i| m.vertices[i as usize]);
        assert_eq!(
            tri(m.triangles[1]),
            [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]]
        );
        assert_eq!(
            tri(m.triangles[2]),
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
        );
    }

    #[test]
    fn reports_line_and_reason() {
        let cases = [
            ("v 0 0 0\nv 1 0\n", 2, "needs 3"),
            ("v 0 0 0\nv nan 0 0\n", 2, "non-finite"),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n",
                4,
                "index 4 out of range",
            ),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n",
                4,
                "index -4 out of range",
            ),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", 4, "index 0"),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1 2 3\n",
                4,
                "texture coordinate index 1",
            ),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/-9223372036854775808 2 3\n",
                4,
                "out of range",
            ),
            ("v 0 0 0\nv 1 0 0\nf 1 2\n", 3, "face with 2"),
            ("v 0 0 0\nf 1/1/1/1 1 1\n", 2, "more than"),
            ("v 0 0 0 0\n", 1, "w = 0"),
            ("v 0 0 0 1 1 1\nv 1 0 0\n", 2, "lacks a colour"),
            ("v 0 0 0\nv 1 0 0 1 1 1\n", 2, "has a colour"),
            ("v 0 0 0 1 x 1\n", 1, "bad vertex colour"),
            ("\n\nusemtl\n", 3, "usemtl"),
        ];
        for (text, line, reason) in cases {
            let e = parse_obj(text.as_bytes(), "m.obj").unwrap_err();
            assert_eq!(e.position, Position::Line(line), "{text:?}: {e}");
            assert!(e.reason.contains(reason), "{text:?}: {e}");
            assert_eq!(e.file, "m.obj");
        }
        let mut bad = b"v 1 2 3\n".to_vec();
        bad.push(0xff);
        assert_eq!(parse_obj(&bad, "m").unwrap_err().line(), Some(2));
    }
}
