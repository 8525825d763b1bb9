//! OFF (Object File Format) meshes: `OFF`, then `vertices faces edges`, then one `x y z` line per
//! vertex and one `n i0 .. in-1` line per face (0-based). Polygons are fan-triangulated;
//! `#` starts a comment.

use std::path::Path;

use super::{LoadError, MeshData, Position};

pub fn load_off(path: impl AsRef<Path>) -> Result<MeshData, LoadError> {
    let path = path.as_ref();
    let name = path.display().to_string();
    let bytes = super::read_file(path)?;
    parse_off(super::utf8_text(&bytes, &name)?, &name)
}

/// Parses OFF text; `file` names it in errors.
pub fn parse_off(text: &str, file: &str) -> Result<MeshData, LoadError> {
    let err = |line: usize, reason: String| LoadError::new(file, Position::Line(line), reason);
    // Meaningful lines with their 1-based numbers.
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.split('#').next().unwrap_or("").trim()))
        .filter(|(_, l)| !l.is_empty());
    let last_line = text.lines().count();

    let (n0, head) = lines
        .next()
        .ok_or_else(|| err(1, "empty file, expected 'OFF'".into()))?;
    let rest = head
        .strip_prefix("OFF")
        .ok_or_else(|| err(n0, format!("expected 'OFF', found '{head}'")))?;
    let (nc, counts) = if rest.trim().is_empty() {
        lines
            .next()
            .ok_or_else(|| err(last_line, "missing vertex/face counts".into()))?
    } else {
        (n0, rest.trim())
    };
    let nums: Vec<&str> = counts.split_whitespace().collect();
    if nums.len() < 2 {
        return Err(err(
            nc,
            format!("expected 'vertices faces edges', found '{counts}'"),
        ));
    }
    let parse_count = |s: &str| {
        s.parse::<u32>()
            .map_err(|_| err(nc, format!("bad count '{s}'")))
    };
    let (nv, nf) = (
        parse_count(nums[0])? as usize,
        parse_count(nums[1])? as usize,
    );

    let mut mesh = MeshData::default();
    // Counts come from the file: cap the up-front reservation so a lying header cannot
    // allocate gigabytes before the data runs out.
    mesh.vertices.reserve(nv.min(1 << 20));
    for k in 0..nv {
        let (ln, l) = lines
            .next()
            .ok_or_else(|| err(last_line, format!("file ends after {k} of {nv} vertices")))?;
        let mut it = l.split_whitespace();
        let mut p = [0f32; 3];
        for c in &mut p {
            let s = it
                .next()
                .ok_or_else(|| err(ln, "vertex needs 3 coordinates".into()))?;
            *c = s
                .parse()
                .map_err(|_| err(ln, format!("bad coordinate '{s}'")))?;
            if !c.is_finite() {
                return Err(err(ln, format!("non-finite coordinate '{s}'")));
            }
        }
        mesh.vertices.push(p);
    }
    mesh.triangles.reserve(nf.min(1 << 20));
    for k in 0..nf {
        let (ln, l) = lines
            .next()
            .ok_or_else(|| err(last_line, format!("file ends after {k} of {nf} faces")))?;
        let mut it = l.split_whitespace().map(|s| {
            s.parse::<u64>()
                .map_err(|_| err(ln, format!("bad index '{s}'")))
        });
        let n = it.next().ok_or_else(|| err(ln, "empty face".into()))??;
        if n < 3 {
            return Err(err(ln, format!("face with {n} vertices")));
        }
        let mut idx = Vec::with_capacity(n.min(64) as usize);
        for _ in 0..n {
            let i = it
                .next()
                .ok_or_else(|| err(ln, format!("face declares {n} vertices but lists fewer")))??;
            if i >= nv as u64 {
                return Err(err(ln, format!("index {i} out of range for {nv} vertices")));
            }
            idx.push(i as u32);
        }
        for j in 1..idx.len() - 1 {
            mesh.triangles.push([idx[0], idx[j], idx[j + 1]]);
        }
    }
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_triangles_quads_and_comments() {
        let m = parse_off(
            "OFF\n# c\n4 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n4 0 1 2 3 # quad\n",
            "t",
        )
        .unwrap();
        assert_eq!(m.vertices.len(), 4);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 1, 2], [0, 2, 3]]);
        let m = parse_off("OFF 3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "t").unwrap();
        assert_eq!(m.triangles.len(), 1);
    }

    #[test]
    fn reports_position_and_reason() {
        let e = parse_off("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n", "m.off").unwrap_err();
        assert_eq!((e.line(), e.file.as_str()), (Some(6), "m.off"));
        assert!(e.reason.contains("out of range"), "{e}");
        let e = parse_off("OFF\n3 1 0\n0 0 0\n1 0\n", "m.off").unwrap_err();
        assert_eq!(e.position, Position::Line(4));
        let e = parse_off("OFF\n3 1 0\n0 0 0\n", "m.off").unwrap_err();
        assert!(e.reason.contains("ends after 1 of 3"), "{e}");
        assert!(parse_off("PLY\n", "m").is_err());
        assert!(parse_off("", "m").is_err());
        assert!(parse_off("OFF\n1 0 0\nnan 0 0\n", "m").is_err());
    }
}
