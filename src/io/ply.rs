//! PLY meshes (ascii, binary little and big endian) through the `ply-rs-bw` crate, which parses
//! the header and decodes one element at a time; this file drives it element by element so that
//! every error carries the line (ascii) or byte offset (binary) of the element at fault.
//!
//! Read: `vertex` properties `x`, `y`, `z` of any scalar type and the `face` list
//! `vertex_indices` (or `vertex_index`) of any count and integer item type; polygons are
//! fan-triangulated. Other properties and elements are parsed and skipped.

use std::path::Path;

use ply_rs_bw::parser::{ParseError, Parser, Reader};
use ply_rs_bw::ply::{Encoding, PropertyAccess, PropertyAccessResult, PropertyType};
use ply_rs_bw::ply::{Header, ScalarType};

use super::{LoadError, MeshData, Position};

pub fn load_ply(path: impl AsRef<Path>) -> Result<MeshData, LoadError> {
    let path = path.as_ref();
    parse_ply(&super::read_file(path)?, &path.display().to_string())
}

/// One decoded element: only what a mesh needs is kept.
#[derive(Default)]
struct Record {
    xyz: [f64; 3],
    indices: Vec<i64>,
}

fn is_index_list(name: &str) -> bool {
    name == "vertex_indices" || name == "vertex_index"
}

impl Record {
    fn scalar(&mut self, name: &str, v: f64) -> PropertyAccessResult {
        match name {
            "x" => self.xyz[0] = v,
            "y" => self.xyz[1] = v,
            "z" => self.xyz[2] = v,
            _ => return PropertyAccessResult::Ignored,
        }
        PropertyAccessResult::Set
    }

    fn list<T: Copy + Into<i64>>(&mut self, name: &str, v: &[T]) -> PropertyAccessResult {
        if !is_index_list(name) {
            return PropertyAccessResult::Ignored;
        }
        self.indices.clear();
        self.indices.extend(v.iter().map(|&i| i.into()));
        PropertyAccessResult::Set
    }
}

impl PropertyAccess for Record {
    fn new() -> Self {
        Record::default()
    }
    fn set_char(&mut self, name: &str, v: i8) -> PropertyAccessResult {
        self.scalar(name, v.into())
    }
    fn set_uchar(&mut self, name: &str, v: u8) -> PropertyAccessResult {
        self.scalar(name, v.into())
    }
    fn set_short(&mut self, name: &str, v: i16) -> PropertyAccessResult {
        self.scalar(name, v.into())
    }
    fn set_ushort(&mut self, name: &str, v: u16) -> PropertyAccessResult {
        self.scalar(name, v.into())
    }
    fn set_int(&mut self, name: &str, v: i32) -> PropertyAccessResult {
        self.scalar(name, v.into())
    }
    fn set_uint(&mut self, name: &str, v: u32) -> PropertyAccessResult {
        self.scalar(name, v.into())
    }
    fn set_float(&mut self, name: &str, v: f32) -> PropertyAccessResult {
        self.scalar(name, v.into())
    }
    fn set_double(&mut self, name: &str, v: f64) -> PropertyAccessResult {
        self.scalar(name, v)
    }
    fn set_list_char(&mut self, name: &str, v: Vec<i8>) -> PropertyAccessResult {
        self.list(name, &v)
    }
    fn set_list_uchar(&mut self, name: &str, v: Vec<u8>) -> PropertyAccessResult {
        self.list(name, &v)
    }
    fn set_list_short(&mut self, name: &str, v: Vec<i16>) -> PropertyAccessResult {
        self.list(name, &v)
    }
    fn set_list_ushort(&mut self, name: &str, v: Vec<u16>) -> PropertyAccessResult {
        self.list(name, &v)
    }
    fn set_list_int(&mut self, name: &str, v: Vec<i32>) -> PropertyAccessResult {
        self.list(name, &v)
    }
    fn set_list_uint(&mut self, name: &str, v: Vec<u32>) -> PropertyAccessResult {
        self.list(name, &v)
    }
    // Float lists are never face indices (the header check rejects that), only skipped.
    fn set_list_float(&mut self, _: &str, _: Vec<f32>) -> PropertyAccessResult {
        PropertyAccessResult::Ignored
    }
    fn set_list_double(&mut self, _: &str, _: Vec<f64>) -> PropertyAccessResult {
        PropertyAccessResult::Ignored
    }
}

fn scalar_size(t: &ScalarType) -> usize {
    match t {
        ScalarType::Char | ScalarType::UChar => 1,
        ScalarType::Short | ScalarType::UShort => 2,
        ScalarType::Int | ScalarType::UInt | ScalarType::Float => 4,
        ScalarType::Double => 8,
    }
}

fn is_integer(t: &ScalarType) -> bool {
    !matches!(t, ScalarType::Float | ScalarType::Double)
}

/// The crate's messages are multi-line; errors here are one line.
fn flatten(e: &ParseError) -> String {
    let msg = e.to_string();
    let msg = msg
        .split_once(": ")
        .filter(|_| e.line().is_some())
        .map_or(msg.as_str(), |m| m.1);
    msg.split(['\n', '\t'])
        .filter(|s| !s.trim().is_empty())
        .collect::<Vec<_>>()
        .join("; ")
}

/// Parses a PLY file held in memory; `file` names it in errors.
pub fn parse_ply(data: &[u8], file: &str) -> Result<MeshData, LoadError> {
    let at_line = |l: usize, r: String| LoadError::new(file, Position::Line(l), r);
    let at_byte = |b: usize, r: String| LoadError::new(file, Position::Byte(b as u64), r);

    let parser = Parser::<Record>::new();
    let mut reader = Reader::new(data);
    let header = parser
        .read_header(&mut reader)
        .map_err(|e| at_line(e.line().unwrap_or(reader.line().max(1)), flatten(&e)))?;
    let header_len = data.len() - reader.get_ref().len();
    let header_lines = data[..header_len].iter().filter(|&&b| b == b'\n').count();
    let payload = &data[header_len..];

    let nv = check_header(&header, |r| at_line(header_lines, r))?;
    let binary = header.encoding != Encoding::Ascii;
    if binary {
        // Each element needs at least its fixed-size part: a count the remaining bytes cannot
        // hold is an error before anything is allocated or looped over.
        let mut need: usize = 0;
        for e in header.elements.values() {
            let min: usize = e
                .properties
                .values()
                .map(|p| match &p.data_type {
                    PropertyType::Scalar(t) => scalar_size(t),
                    PropertyType::List(c, _) => scalar_size(c),
                })
                .sum();
            if min == 0 && e.count > 0 {
                return Err(at_line(
                    header_lines,
                    format!(
                        "element '{}' has {} entries but no properties",
                        e.name, e.count
                    ),
                ));
            }
            need = e
                .count
                .checked_mul(min)
                .and_then(|n| n.checked_add(need))
                .filter(|&n| n <= payload.len())
                .ok_or_else(|| {
                    at_byte(
                        data.len(),
                        format!(
                            "file truncated: {} '{}' elements of at least {min} bytes do not fit \
                             in the {} bytes after the header",
                            e.count,
                            e.name,
                            payload.len()
                        ),
                    )
                })?;
        }
    }

    let mut mesh = MeshData::default();
    // A vertex takes at least 3 bytes in binary ("0 0 0\n", 6, in ascii): the reservation stays
    // proportional to the file whatever the header claims.
    mesh.vertices
        .reserve(nv.min(payload.len() / if binary { 3 } else { 6 }));
    let mut cursor = payload;
    let mut lines = payload
        .split(|&b| b == b'\n')
        .enumerate()
        .map(|(i, l)| (header_lines + 1 + i, l))
        .filter(|(_, l)| !l.iter().all(u8::is_ascii_whitespace));
    let mut last_line = header_lines;
    for def in header.elements.values() {
        let kind = match def.name.as_str() {
            "vertex" => Kind::Vertex,
            "face" => Kind::Face,
            _ => Kind::Skip,
        };
        if kind == Kind::Face {
            // At least a count and three one-byte indices per face.
            mesh.triangles.reserve(def.count.min(payload.len() / 4));
        }
        for k in 0..def.count {
            let (rec, pos) = if binary {
                let at = data.len() - cursor.len();
                let rec = match header.encoding {
                    Encoding::BinaryBigEndian => parser.read_big_endian_element(&mut cursor, def),
                    _ => parser.read_little_endian_element(&mut cursor, def),
                };
                let rec = rec.map_err(|e| {
                    let why = if e.kind() == std::io::ErrorKind::UnexpectedEof {
                        "file ends inside it".to_string()
                    } else {
                        flatten(&e)
                    };
                    at_byte(at, format!("{} {k}: {why}", def.name))
                })?;
                (rec, Position::Byte(at as u64))
            } else {
                let Some((n, raw)) = lines.next() else {
                    return Err(at_line(
                        last_line,
                        format!(
                            "file ends after {k} of {} '{}' elements",
                            def.count, def.name
                        ),
                    ));
                };
                last_line = n;
                let text = std::str::from_utf8(raw)
                    .map_err(|_| at_line(n, format!("{} {k}: invalid UTF-8", def.name)))?;
                let rec = parser
                    .read_ascii_element(text, def)
                    .map_err(|e| at_line(n, format!("{} {k}: {}", def.name, flatten(&e))))?;
                (rec, Position::Line(n))
            };
            let err = |r: String| LoadError::new(file, pos.clone(), r);
            match kind {
                Kind::Vertex => {
                    let p = rec.xyz.map(|c| c as f32);
                    if !p.iter().all(|c| c.is_finite()) {
                        return Err(err(format!(
                            "vertex {k}: non-finite position {:?}",
                            rec.xyz
                        )));
                    }
                    mesh.vertices.push(p);
                }
                Kind::Face => {
                    let idx = &rec.indices;
                    if idx.len() < 3 {
                        return Err(err(format!("face {k} has {} vertices", idx.len())));
                    }
                    if let Some(&i) = idx.iter().find(|&&i| i < 0 || i as u64 >= nv as u64) {
                        return Err(err(format!(
                            "face {k}: index {i} out of range for {nv} vertices"
                        )));
                    }
                    for j in 1..idx.len() - 1 {
                        mesh.triangles
                            .push([idx[0] as u32, idx[j] as u32, idx[j + 1] as u32]);
                    }
                }
                Kind::Skip => {}
            }
        }
    }
    Ok(mesh)
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Kind {
    Vertex,
    Face,
    Skip,
}

/// Checks that the header describes a mesh; returns the vertex count.
fn check_header(header: &Header, err: impl Fn(String) -> LoadError) -> Result<usize, LoadError> {
    let vertex = header
        .elements
        .get("vertex")
        .ok_or_else(|| err("no 'vertex' element in the header".into()))?;
    for c in ["x", "y", "z"] {
        match vertex.properties.get(c).map(|p| &p.data_type) {
            Some(PropertyType::Scalar(_)) => {}
            Some(_) => return Err(err(format!("vertex property '{c}' is a list"))),
            None => return Err(err(format!("vertex has no '{c}' property"))),
        }
    }
    if vertex.count > u32::MAX as usize {
        return Err(err(format!(
            "{} vertices do not fit 32-bit indices",
            vertex.count
        )));
    }
    if let Some(face) = header.elements.get("face") {
        let lists: Vec<&PropertyType> = face
            .properties
            .iter()
            .filter(|(name, _)| is_index_list(name))
            .map(|(_, p)| &p.data_type)
            .collect();
        match lists.as_slice() {
            [PropertyType::List(_, t)] if is_integer(t) => {}
            [PropertyType::List(_, t)] => {
                return Err(err(format!(
                    "face index list has non-integer items ({t:?})"
                )))
            }
            [_] => return Err(err("face 'vertex_indices' is not a list".into())),
            [] if face.count == 0 => {}
            [] => return Err(err("face has no 'vertex_indices' list".into())),
            _ => {
                return Err(err(
                    "face has both 'vertex_indices' and 'vertex_index'".into()
                ))
            }
        }
    }
    Ok(vertex.count)
}

#[cfg(test)]
mod tests {
    use super::*;

    const QUAD: &str = "ply\nformat ascii 1.0\ncomment c\nelement vertex 4\nproperty float x\n\
        property float y\nproperty double z\nproperty uchar red\nelement face 1\n\
        property list uchar int vertex_indices\nproperty int flags\nend_header\n\
        0 0 0 1\n1 0 0 2\n1 1 0 3\n0 1 0.5 4\n4 0 1 2 3 7\n";

    #[test]
    fn reads_ascii_and_fans_polygons() {
        let m = parse_ply(QUAD.as_bytes(), "q.ply").unwrap();
        assert_eq!(m.vertices[3], [0.0, 1.0, 0.5]);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn reads_binary_with_odd_types_and_extra_elements() {
        for big in [false, true] {
            let mut d = format!(
                "ply\nformat binary_{}_endian 1.0\nelement material 1\nproperty list uchar float c\n\
                 element vertex 3\nproperty int16 x\nproperty uint8 y\nproperty double z\n\
                 element face 1\nproperty list uint16 uint32 vertex_index\nend_header\n",
                if big { "big" } else { "little" }
            )
            .into_bytes();
            let put = |d: &mut Vec<u8>, le: &[u8]| {
                let mut b = le.to_vec();
                if big {
                    b.reverse();
                }
                d.extend_from_slice(&b);
            };
            d.push(2);
            put(&mut d, &1.5f32.to_le_bytes());
            put(&mut d, &2.5f32.to_le_bytes());
            for (x, y, z) in [(-1i16, 0u8, 0.25f64), (2, 3, 0.0), (0, 255, -1.0)] {
                put(&mut d, &x.to_le_bytes());
                d.push(y);
                put(&mut d, &z.to_le_bytes());
            }
            put(&mut d, &3u16.to_le_bytes());
            for i in [2u32, 1, 0] {
                put(&mut d, &i.to_le_bytes());
            }
            let m = parse_ply(&d, "b.ply").unwrap();
            assert_eq!(
                m.vertices,
                vec![[-1.0, 0.0, 0.25], [2.0, 3.0, 0.0], [0.0, 255.0, -1.0]]
            );
            assert_eq!(m.triangles, vec![[2, 1, 0]]);
        }
    }

    #[test]
    fn reports_line_or_byte_and_reason() {
        let e = parse_ply(
            QUAD.replace("4 0 1 2 3 7", "4 0 1 2 9 7").as_bytes(),
            "q.ply",
        )
        .unwrap_err();
        assert_eq!(e.position, Position::Line(17), "{e}");
        assert!(e.reason.contains("index 9 out of range"), "{e}");
        let e = parse_ply(QUAD.replace("1 1 0 3", "1 x 0 3").as_bytes(), "q").unwrap_err();
        assert_eq!(e.position, Position::Line(15), "{e}");
        let e = parse_ply(&QUAD.as_bytes()[..QUAD.len() - 12], "q").unwrap_err();
        assert!(e.reason.contains("ends after"), "{e}");
        let e = parse_ply(b"plx\n", "q").unwrap_err();
        assert_eq!(e.position, Position::Line(1), "{e}");
        let e =
            parse_ply(QUAD.replace("vertex 4", "vertex 999999999").as_bytes(), "q").unwrap_err();
        assert!(e.reason.contains("ends after 5 of 999999999"), "{e}");
        let e = parse_ply(
            b"ply\nformat binary_little_endian 1.0\nelement vertex 2000000000\nproperty float x\n\
              property float y\nproperty float z\nend_header\n\0\0\0\0",
            "q",
        )
        .unwrap_err();
        assert!(e.reason.contains("truncated"), "{e}");
        let e = parse_ply(
            b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\n\
              property float y\nproperty float z\nend_header\n\0\0\0\0\0\0\xc0\x7f\0\0\0\0",
            "q",
        )
        .unwrap_err();
        assert_eq!(e.position, Position::Byte(115), "{e}");
        assert!(e.reason.contains("non-finite"), "{e}");
        let e = parse_ply(QUAD.replace("property float y\n", "").as_bytes(), "q").unwrap_err();
        assert!(e.reason.contains("no 'y'"), "{e}");
    }
}
