//! glTF 2.0 scenes (`.gltf` with external or base64 buffers, and `.glb`): the `gltf` crate
//! parses and validates the JSON; the GLB container, buffers and accessors are read here with
//! every offset checked (the crate's own GLB and accessor readers assume well-formed sizes).
//!
//! The default scene's TRIANGLES primitives are placed by their node hierarchy. Node TRS
//! animation and skinning (JOINTS_n/WEIGHTS_n, inverse bind matrices) are evaluated at any time:
//! LINEAR (slerp for rotations) and STEP samplers exactly; CUBICSPLINE falls back to linear
//! interpolation of its key values, ignoring the tangents. Morph targets, cameras, materials and
//! images are ignored (images are never decoded); channels that target a node given by a
//! `matrix` (which glTF forbids) are ignored.

use std::borrow::Cow;
use std::collections::HashMap;
use std::path::Path;

use ::gltf::json;
use glam::{Mat4, Quat, Vec3};
use json::accessor::{ComponentType, Type};
use json::animation::{Interpolation, Property};
use json::mesh::{Mode, Semantic};
use json::validation::{Checked, Validate};

use super::{Animation, Clip, LoadError, Position};

/// Accessors without a buffer view are all zeros; their count is bounded by this rather than by
/// the file size.
const MAX_IMPLICIT_ELEMENTS: usize = 1 << 20;
/// Instancing can multiply a small file into a huge scene: the evaluated scene is capped.
const MAX_SCENE_VERTICES: usize = 1 << 26;

/// Required extensions that leave vertex positions as this loader reads them (materials,
/// textures, lights; quantized attributes are decoded like any other accessor). Any other
/// required extension (Draco, meshopt, GPU instancing, ...) is an error rather than a wrong mesh.
const GEOMETRY_NEUTRAL_PREFIXES: &[&str] = &[
    "KHR_materials_",
    "KHR_texture_",
    "KHR_lights_punctual",
    "KHR_mesh_quantization",
    "EXT_texture_",
];

pub fn load_gltf(path: impl AsRef<Path>) -> Result<Animation, LoadError> {
    let path = path.as_ref();
    let data = super::read_file(path)?;
    parse_gltf(&data, &path.display().to_string(), path.parent())
}

/// Parses a `.gltf` (JSON) or `.glb` (binary, recognised by its magic) file held in memory;
/// `file` names it in errors and `base_dir` resolves external buffer files (none: such buffers
/// are an error).
pub fn parse_gltf(
    data: &[u8],
    file: &str,
    base_dir: Option<&Path>,
) -> Result<Animation, LoadError> {
    let (json_bytes, bin, json_at) = if data.starts_with(b"glTF") {
        let glb = split_glb(data, file)?;
        (glb.json, glb.bin, Some(glb.json_at))
    } else {
        (data, None, None)
    };
    let root = json::Root::from_slice(json_bytes).map_err(|e| match json_at {
        None => LoadError::new(
            file,
            Position::Line(e.line().max(1)),
            format!("bad glTF JSON: {e}"),
        ),
        Some(at) => LoadError::new(
            file,
            Position::Byte((at + text_offset(json_bytes, e.line(), e.column())) as u64),
            format!("bad glTF JSON in the GLB JSON chunk: {e}"),
        ),
    })?;
    // The crate's validation checks indices, required fields and enumerations. Not taken from
    // it: POSITION min/max (many exporters omit them and nothing here needs them) and required
    // extensions (judged below, by whether they change the geometry). gltf-json 1.4.1 indexes
    // the POSITION accessor without a bounds check while validating, so that index goes first.
    let mut problems = Vec::new();
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            if let Some(a) = prim.attributes.get(&Checked::Valid(Semantic::Positions)) {
                if a.value() >= root.accessors.len() {
                    problems.push((
                        format!("meshes[{m}].primitives[{p}].attributes[\"POSITION\"]"),
                        json::validation::Error::IndexOutOfBounds,
                    ));
                }
            }
        }
    }
    if problems.is_empty() {
        root.validate(&root, json::Path::new, &mut |path, why| {
            let path = path().to_string();
            if !(path.ends_with(".min")
                || path.ends_with(".max")
                || path.starts_with("extensionsRequired"))
            {
                problems.push((path, why));
            }
        });
    }
    if let Some((path, why)) = problems.into_iter().next() {
        return Err(LoadError::new(
            file,
            Position::Json(path),
            format!("invalid glTF: {why}"),
        ));
    }
    if let Some(ext) = root
        .extensions_required
        .iter()
        .find(|e| !GEOMETRY_NEUTRAL_PREFIXES.iter().any(|p| e.starts_with(p)))
    {
        return Err(LoadError::new(
            file,
            Position::Json("extensionsRequired".into()),
            format!("requires extension {ext}, which this loader does not support"),
        ));
    }
    let cx = Ctx {
        buffers: load_buffers(&root, bin, file, base_dir)?,
        root: &root,
        file,
    };
    build(&cx)
}

/// Byte offset of 1-based `line` and `column` in `text` (clamped to its length).
fn text_offset(text: &[u8], line: usize, column: usize) -> usize {
    let start = if line <= 1 {
        0
    } else {
        text.iter()
            .enumerate()
            .filter(|(_, &b)| b == b'\n')
            .nth(line - 2)
            .map_or(text.len(), |(i, _)| i + 1)
    };
    (start + column.saturating_sub(1)).min(text.len())
}

fn u32_at(d: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([d[at], d[at + 1], d[at + 2], d[at + 3]])
}

/// The chunks of a GLB container.
struct Glb<'a> {
    json: &'a [u8],
    bin: Option<&'a [u8]>,
    /// Byte offset of the JSON chunk's data.
    json_at: usize,
}

/// Splits a GLB container into its JSON chunk and optional BIN chunk.
fn split_glb<'a>(data: &'a [u8], file: &str) -> Result<Glb<'a>, LoadError> {
    let err = |at: usize, r: String| LoadError::new(file, Position::Byte(at as u64), r);
    if data.len() < 12 {
        return Err(err(
            data.len(),
            "file ends inside the 12-byte GLB header".into(),
        ));
    }
    let version = u32_at(data, 4);
    if version != 2 {
        return Err(err(
            4,
            format!("unsupported GLB version {version}, expected 2"),
        ));
    }
    let length = u32_at(data, 8) as usize;
    if length < 12 {
        return Err(err(
            8,
            format!("GLB length {length} is shorter than its header"),
        ));
    }
    if length > data.len() {
        return Err(err(
            data.len(),
            format!(
                "file truncated: GLB header says {length} bytes, file has {}",
                data.len()
            ),
        ));
    }
    let data = &data[..length];
    let mut at = 12;
    let mut json: Option<(&[u8], usize)> = None;
    let mut bin = None;
    while at < data.len() {
        if data.len() - at < 8 {
            return Err(err(at, "file ends inside a GLB chunk header".into()));
        }
        let len = u32_at(data, at) as usize;
        let kind = &data[at + 4..at + 8];
        let start = at + 8;
        let end = start
            .checked_add(len)
            .filter(|&e| e <= data.len())
            .ok_or_else(|| {
                err(
                    at,
                    format!(
                        "GLB chunk of {len} bytes runs past the end ({} bytes left)",
                        data.len() - start
                    ),
                )
            })?;
        match (kind, json.is_some()) {
            (b"JSON", false) => json = Some((&data[start..end], start)),
            (b"JSON", true) => return Err(err(at, "second JSON chunk".into())),
            (_, false) => return Err(err(at, "the first GLB chunk is not JSON".into())),
            (b"BIN\0", true) if bin.is_none() => bin = Some(&data[start..end]),
            (b"BIN\0", true) => return Err(err(at, "second BIN chunk".into())),
            // Unknown chunk types are to be ignored.
            _ => {}
        }
        // Chunks are 4-byte aligned; a missing final pad is tolerated.
        at = end.saturating_add(3) & !3;
    }
    let (j, j_at) = json.ok_or_else(|| err(12, "GLB has no JSON chunk".into()))?;
    Ok(Glb {
        json: j,
        bin,
        json_at: j_at,
    })
}

fn load_buffers<'a>(
    root: &json::Root,
    bin: Option<&'a [u8]>,
    file: &str,
    base_dir: Option<&Path>,
) -> Result<Vec<Cow<'a, [u8]>>, LoadError> {
    let mut out = Vec::with_capacity(root.buffers.len());
    for (i, b) in root.buffers.iter().enumerate() {
        let err = |r: String| LoadError::new(file, Position::Json(format!("buffers[{i}]")), r);
        let data: Cow<'a, [u8]> =
            match b.uri.as_deref() {
                None if i == 0 => Cow::Borrowed(bin.ok_or_else(|| {
                    err("buffer has no uri and there is no GLB BIN chunk".into())
                })?),
                None => {
                    return Err(err(
                        "buffer has no uri (only buffer 0 may use the GLB BIN chunk)".into(),
                    ))
                }
                Some(uri) if uri.starts_with("data:") => {
                    let (_, payload) = uri
                        .split_once(";base64,")
                        .ok_or_else(|| err("only base64 data URIs are supported".into()))?;
                    Cow::Owned(base64(payload).ok_or_else(|| err("bad base64 in data URI".into()))?)
                }
                Some(uri) => {
                    let scheme = uri.find(':').filter(|&c| !uri[..c].contains('/'));
                    if scheme.is_some_and(|c| c > 1) {
                        return Err(err(format!("unsupported buffer URI '{uri}'")));
                    }
                    let dir = base_dir.ok_or_else(|| {
                        err(format!(
                            "external buffer '{uri}' but no directory to find it in"
                        ))
                    })?;
                    let path = dir.join(percent_decode(uri));
                    Cow::Owned(std::fs::read(&path).map_err(|e| {
                        err(format!("cannot read buffer file {}: {e}", path.display()))
                    })?)
                }
            };
        let want = b.byte_length.0;
        if (data.len() as u64) < want {
            return Err(err(format!(
                "buffer holds {} bytes but its byteLength is {want}",
                data.len()
            )));
        }
        out.push(match data {
            Cow::Borrowed(d) => Cow::Borrowed(&d[..want as usize]),
            Cow::Owned(mut d) => {
                d.truncate(want as usize);
                Cow::Owned(d)
            }
        });
    }
    Ok(out)
}

/// Standard or URL-safe base64, padding optional.
fn base64(s: &str) -> Option<Vec<u8>> {
    let s = s.trim_end_matches('=');
    let mut out = Vec::with_capacity(s.len() / 4 * 3 + 2);
    let (mut acc, mut bits) = (0u32, 0u32);
    for c in s.bytes() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            _ => return None,
        };
        acc = (acc << 6) | u32::from(v);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    // One leftover character carries fewer than 8 bits: not a whole byte.
    (bits < 6).then_some(out)
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        if b[i] == b'%' && i + 2 < b.len() {
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

struct Ctx<'a> {
    root: &'a json::Root,
    buffers: Vec<Cow<'a, [u8]>>,
    file: &'a str,
}

/// An accessor's elements as flat `f64` components (exact for every glTF component type).
struct Data {
    ty: Type,
    component: ComponentType,
    normalized: bool,
    count: usize,
    values: Vec<f64>,
}

impl Data {
    fn comps(&self) -> usize {
        self.ty.multiplicity()
    }
}

impl Ctx<'_> {
    fn err(&self, path: String, reason: String) -> LoadError {
        LoadError::new(self.file, Position::Json(path), reason)
    }

    /// The bytes of a buffer view, checked against its buffer.
    fn view(&self, v: usize) -> Result<(&[u8], Option<usize>), LoadError> {
        let path = format!("bufferViews[{v}]");
        let view = self
            .root
            .buffer_views
            .get(v)
            .ok_or_else(|| self.err(path.clone(), "no such buffer view".into()))?;
        let buf = self
            .buffers
            .get(view.buffer.value())
            .ok_or_else(|| self.err(path.clone(), "no such buffer".into()))?;
        let off = view.byte_offset.map_or(0, |o| o.0);
        let len = view.byte_length.0;
        match off.checked_add(len) {
            Some(end) if end <= buf.len() as u64 => Ok((
                &buf[off as usize..end as usize],
                view.byte_stride.map(|s| s.0),
            )),
            _ => Err(self.err(
                path,
                format!(
                    "view of {len} bytes at offset {off} runs past the end of buffer {} ({} bytes)",
                    view.buffer.value(),
                    buf.len()
                ),
            )),
        }
    }

    /// Reads accessor `a`, checking every offset and count against the data it lies in.
    fn accessor(&self, a: usize) -> Result<Data, LoadError> {
        let path = format!("accessors[{a}]");
        let err = |r: String| self.err(path.clone(), r);
        let acc = self
            .root
            .accessors
            .get(a)
            .ok_or_else(|| err("no such accessor".into()))?;
        let (Checked::Valid(ct), Checked::Valid(ty)) = (&acc.component_type, &acc.type_) else {
            return Err(err("invalid componentType or type".into()));
        };
        let (ct, ty) = (ct.0, *ty);
        let csize = ct.size();
        if matches!(ty, Type::Mat2 | Type::Mat3 | Type::Mat4) && csize != 4 {
            // Columns of 1- and 2-byte matrices are padded; no attribute read here uses them.
            return Err(err(format!("{ty:?} of {ct:?} components is not supported")));
        }
        let comps = ty.multiplicity();
        let esize = comps * csize;
        let count = usize::try_from(acc.count.0).map_err(|_| err("count too large".into()))?;
        let norm = acc.normalized;
        let mut values = match acc.buffer_view {
            Some(v) => {
                let (bytes, stride) = self.view(v.value())?;
                let stride = stride.unwrap_or(esize);
                if stride < esize {
                    return Err(err(format!(
                        "byteStride {stride} is less than the element size {esize}"
                    )));
                }
                let off = acc.byte_offset.map_or(0, |o| o.0);
                let need = (count as u64).checked_sub(1).map_or(Some(0), |last| {
                    last.checked_mul(stride as u64)
                        .and_then(|n| n.checked_add(esize as u64))
                        .and_then(|n| n.checked_add(off))
                });
                match need {
                    Some(n) if n <= bytes.len() as u64 => {}
                    _ => {
                        return Err(err(format!(
                            "{count} elements of {esize} bytes (stride {stride}, offset {off}) \
                             do not fit in buffer view {} of {} bytes",
                            v.value(),
                            bytes.len()
                        )))
                    }
                }
                let mut values = Vec::with_capacity(count * comps);
                for e in 0..count {
                    let base = off as usize + e * stride;
                    for c in 0..comps {
                        values.push(component(bytes, base + c * csize, ct, norm));
                    }
                }
                values
            }
            None if count <= MAX_IMPLICIT_ELEMENTS => vec![0.0; count * comps],
            None => {
                return Err(err(format!(
                    "{count} elements without a buffer view (at most {MAX_IMPLICIT_ELEMENTS})"
                )))
            }
        };
        if let Some(sp) = &acc.sparse {
            let err = |r: String| self.err(format!("{path}.sparse"), r);
            let n = usize::try_from(sp.count.0).map_err(|_| err("count too large".into()))?;
            let Checked::Valid(ict) = &sp.indices.component_type else {
                return Err(err("invalid index componentType".into()));
            };
            let ict = ict.0;
            let (ib, _) = self.view(sp.indices.buffer_view.value())?;
            let (vb, _) = self.view(sp.values.buffer_view.value())?;
            let (io, vo) = (sp.indices.byte_offset.0, sp.values.byte_offset.0);
            let fits = |off: u64, size: usize, len: usize| {
                (n as u64)
                    .checked_mul(size as u64)
                    .and_then(|x| x.checked_add(off))
                    .is_some_and(|end| end <= len as u64)
            };
            if !fits(io, ict.size(), ib.len()) || !fits(vo, esize, vb.len()) {
                return Err(err(format!(
                    "{n} sparse entries do not fit in their buffer views"
                )));
            }
            for k in 0..n {
                let i = component(ib, io as usize + k * ict.size(), ict, false) as usize;
                if i >= count {
                    return Err(err(format!(
                        "sparse index {i} out of range for {count} elements"
                    )));
                }
                for c in 0..comps {
                    values[i * comps + c] =
                        component(vb, vo as usize + k * esize + c * csize, ct, norm);
                }
            }
        }
        Ok(Data {
            ty,
            component: ct,
            normalized: norm,
            count,
            values,
        })
    }

    /// An accessor that must have one of `types` and hold finite numbers.
    fn floats(&self, a: usize, types: &[Type], what: &str) -> Result<Data, LoadError> {
        let d = self.accessor(a)?;
        let path = format!("accessors[{a}]");
        if !types.contains(&d.ty) {
            return Err(self.err(path, format!("{what} must be {types:?}, not {:?}", d.ty)));
        }
        if let Some(k) = d.values.iter().position(|v| !v.is_finite()) {
            return Err(self.err(
                path,
                format!(
                    "{what}: non-finite value {} at element {}",
                    d.values[k],
                    k / d.comps()
                ),
            ));
        }
        Ok(d)
    }

    /// An accessor of unsigned integer scalars or vectors.
    fn integers(&self, a: usize, ty: Type, what: &str) -> Result<Vec<u32>, LoadError> {
        let d = self.accessor(a)?;
        if d.ty != ty
            || d.normalized
            || !matches!(
                d.component,
                ComponentType::U8 | ComponentType::U16 | ComponentType::U32
            )
        {
            return Err(self.err(
                format!("accessors[{a}]"),
                format!(
                    "{what} must be {ty:?} of unsigned integers, not {:?} of {:?}",
                    d.ty, d.component
                ),
            ));
        }
        // Unnormalized unsigned integers are exact in f64.
        Ok(d.values.iter().map(|&v| v as u32).collect())
    }
}

/// One component at byte `at` (in range: checked by the caller).
fn component(b: &[u8], at: usize, ct: ComponentType, normalized: bool) -> f64 {
    let raw = |n: usize| &b[at..at + n];
    match ct {
        ComponentType::I8 => {
            let v = f64::from(raw(1)[0] as i8);
            if normalized {
                (v / 127.0).max(-1.0)
            } else {
                v
            }
        }
        ComponentType::U8 => {
            let v = f64::from(raw(1)[0]);
            if normalized {
                v / 255.0
            } else {
                v
            }
        }
        ComponentType::I16 => {
            let v = f64::from(i16::from_le_bytes([raw(2)[0], raw(2)[1]]));
            if normalized {
                (v / 32767.0).max(-1.0)
            } else {
                v
            }
        }
        ComponentType::U16 => {
            let v = f64::from(u16::from_le_bytes([raw(2)[0], raw(2)[1]]));
            if normalized {
                v / 65535.0
            } else {
                v
            }
        }
        ComponentType::U32 => {
            let v = f64::from(u32_at(b, at));
            if normalized {
                v / 4294967295.0
            } else {
                v
            }
        }
        ComponentType::F32 => f64::from(f32::from_bits(u32_at(b, at))),
    }
}

#[derive(Clone, Debug)]
struct Node {
    parent: Option<usize>,
    /// A node given by a matrix keeps it; animation targets only TRS nodes.
    matrix: Option<Mat4>,
    t: Vec3,
    r: Quat,
    s: Vec3,
}

#[derive(Clone, Debug)]
struct Prim {
    positions: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
    /// Per vertex `influences` (joint, weight) pairs, when the primitive is skinnable.
    joints: Vec<u32>,
    weights: Vec<f32>,
    influences: usize,
}

#[derive(Clone, Debug)]
struct Instance {
    node: usize,
    prim: usize,
    skin: Option<usize>,
}

#[derive(Clone, Debug)]
struct Skin {
    joints: Vec<usize>,
    inverse_bind: Vec<Mat4>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Target {
    Translation,
    Rotation,
    Scale,
}

#[derive(Clone, Debug)]
struct Channel {
    node: usize,
    target: Target,
    step: bool,
    times: Vec<f32>,
    /// Key values, 3 or 4 components each.
    values: Vec<f32>,
}

/// A glTF scene ready to be evaluated at any time.
#[derive(Clone, Debug)]
pub(crate) struct Rig {
    nodes: Vec<Node>,
    /// Nodes with every parent before its children.
    order: Vec<usize>,
    prims: Vec<Prim>,
    instances: Vec<Instance>,
    skins: Vec<Skin>,
    animations: Vec<Vec<Channel>>,
}

fn build(cx: &Ctx) -> Result<Animation, LoadError> {
    let root = cx.root;
    let n = root.nodes.len();
    let node_err = |i: usize, r: String| cx.err(format!("nodes[{i}]"), r);

    let mut nodes = Vec::with_capacity(n);
    for (i, nd) in root.nodes.iter().enumerate() {
        let t = Vec3::from(nd.translation.unwrap_or([0.0; 3]));
        let s = Vec3::from(nd.scale.unwrap_or([1.0; 3]));
        let r = Quat::from_array(nd.rotation.as_ref().map_or([0.0, 0.0, 0.0, 1.0], |q| q.0));
        let matrix = nd.matrix.map(|m| Mat4::from_cols_array(&m));
        if !(t.is_finite() && s.is_finite() && r.is_finite())
            || matrix.is_some_and(|m| !m.is_finite())
        {
            return Err(node_err(i, "non-finite transform".into()));
        }
        if r.length() < 1e-6 {
            return Err(node_err(i, "rotation is not a unit quaternion".into()));
        }
        nodes.push(Node {
            parent: None,
            matrix,
            t,
            r: r.normalize(),
            s,
        });
    }
    for (i, nd) in root.nodes.iter().enumerate() {
        for c in nd.children.iter().flatten() {
            let c = c.value();
            if c >= n {
                return Err(node_err(i, format!("child {c} does not exist")));
            }
            if c == i || nodes[c].parent.is_some() {
                return Err(node_err(
                    i,
                    format!("node {c} has more than one parent (the hierarchy must be a forest)"),
                ));
            }
            nodes[c].parent = Some(i);
        }
    }
    // Parents first: an iterative walk from the roots, so deep hierarchies cannot overflow the
    // stack; a node never reached sits on a cycle.
    let mut order = Vec::with_capacity(n);
    let mut stack: Vec<usize> = (0..n).filter(|&i| nodes[i].parent.is_none()).collect();
    while let Some(i) = stack.pop() {
        order.push(i);
        stack.extend(root.nodes[i].children.iter().flatten().map(|c| c.value()));
    }
    if order.len() < n {
        let mut seen = vec![false; n];
        order.iter().for_each(|&i| seen[i] = true);
        let k = seen.iter().position(|s| !s).unwrap_or(0);
        return Err(node_err(k, "node hierarchy has a cycle".into()));
    }

    // The default scene's nodes and their descendants; without scenes, every root.
    let scene_roots: Vec<usize> = match root
        .scene
        .map(|s| s.value())
        .or((!root.scenes.is_empty()).then_some(0))
    {
        Some(s) => root
            .scenes
            .get(s)
            .ok_or_else(|| cx.err("scene".into(), format!("scene {s} does not exist")))?
            .nodes
            .iter()
            .map(|i| i.value())
            .collect(),
        None => (0..n).filter(|&i| nodes[i].parent.is_none()).collect(),
    };
    // Drawn nodes in document order (pre-order, children in their listed order), each once.
    let mut drawn = Vec::new();
    let mut seen = vec![false; n];
    let mut stack = Vec::new();
    for r in scene_roots {
        if r >= n {
            return Err(cx.err("scenes".into(), format!("node {r} does not exist")));
        }
        stack.push(r);
        while let Some(i) = stack.pop() {
            if !std::mem::replace(&mut seen[i], true) {
                drawn.push(i);
                let children = root.nodes[i].children.iter().flatten();
                stack.extend(children.rev().map(|c| c.value()));
            }
        }
    }

    let mut prims = Vec::new();
    let mut prim_ids: HashMap<(usize, usize), usize> = HashMap::new();
    let mut skins: Vec<Skin> = Vec::new();
    let mut skin_ids: HashMap<usize, usize> = HashMap::new();
    let mut instances = Vec::new();
    let mut triangles = Vec::new();
    let mut total = 0usize;
    for &i in &drawn {
        let nd = &root.nodes[i];
        let Some(m) = nd.mesh.map(|m| m.value()) else {
            continue;
        };
        let mesh = root
            .meshes
            .get(m)
            .ok_or_else(|| node_err(i, format!("mesh {m} does not exist")))?;
        let skin = match nd.skin.map(|s| s.value()) {
            None => None,
            Some(s) => Some(match skin_ids.get(&s) {
                Some(&id) => id,
                None => {
                    skins.push(read_skin(cx, s, n)?);
                    skin_ids.insert(s, skins.len() - 1);
                    skins.len() - 1
                }
            }),
        };
        for (p, prim) in mesh.primitives.iter().enumerate() {
            if prim.mode != Checked::Valid(Mode::Triangles) {
                continue;
            }
            let id = match prim_ids.get(&(m, p)) {
                Some(&id) => id,
                None => {
                    prims.push(read_prim(cx, m, p)?);
                    prim_ids.insert((m, p), prims.len() - 1);
                    prims.len() - 1
                }
            };
            let pr = &prims[id];
            let skin = skin.filter(|_| pr.influences > 0);
            if let Some(s) = skin {
                let joints = skins[s].joints.len();
                if let Some(&j) = pr.joints.iter().find(|&&j| j as usize >= joints) {
                    return Err(node_err(
                        i,
                        format!("mesh {m} primitive {p} uses joint {j} but the skin has {joints}"),
                    ));
                }
            }
            let base = total;
            total += pr.positions.len();
            if total > MAX_SCENE_VERTICES {
                return Err(cx.err(
                    "scene".into(),
                    format!("the scene instantiates more than {MAX_SCENE_VERTICES} vertices"),
                ));
            }
            let b = base as u32;
            triangles.extend(pr.triangles.iter().map(|t| t.map(|v| v + b)));
            instances.push(Instance {
                node: i,
                prim: id,
                skin,
            });
        }
    }

    let mut animations = Vec::with_capacity(root.animations.len());
    let mut clips = Vec::with_capacity(root.animations.len());
    let mut duration = 0f32;
    for (a, anim) in root.animations.iter().enumerate() {
        let mut channels = Vec::with_capacity(anim.channels.len());
        let mut end = 0f32;
        for (c, ch) in anim.channels.iter().enumerate() {
            let path = format!("animations[{a}].channels[{c}]");
            let target = match ch.target.path {
                Checked::Valid(Property::Translation) => Target::Translation,
                Checked::Valid(Property::Rotation) => Target::Rotation,
                Checked::Valid(Property::Scale) => Target::Scale,
                // Morph target weights are not evaluated.
                Checked::Valid(Property::MorphTargetWeights) => continue,
                Checked::Invalid => return Err(cx.err(path, "invalid target path".into())),
            };
            let node = ch.target.node.value();
            if node >= n {
                return Err(cx.err(path, format!("target node {node} does not exist")));
            }
            let s = ch.sampler.value();
            let sampler = anim
                .samplers
                .get(s)
                .ok_or_else(|| cx.err(path.clone(), format!("sampler {s} does not exist")))?;
            let channel = read_channel(cx, a, s, sampler, node, target)?;
            end = end.max(*channel.times.last().unwrap_or(&0.0));
            if nodes[node].matrix.is_none() {
                channels.push(channel);
            }
        }
        duration = duration.max(end);
        clips.push(Clip {
            name: anim.name.clone().unwrap_or_else(|| format!("animation{a}")),
            start: 0.0,
            end,
        });
        animations.push(channels);
    }

    let rig = Rig {
        nodes,
        order,
        prims,
        instances,
        skins,
        animations,
    };
    let mut probe = Vec::new();
    rig.evaluate(None, 0.0, &mut probe);
    if let Some(k) = probe.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(cx.err(
            "scene".into(),
            format!("vertex {k} is not finite once transformed (overflowing transforms)"),
        ));
    }
    Ok(Animation::rigged(triangles, rig, clips, duration))
}

fn read_skin(cx: &Ctx, s: usize, n: usize) -> Result<Skin, LoadError> {
    let path = format!("skins[{s}]");
    let skin = cx
        .root
        .skins
        .get(s)
        .ok_or_else(|| cx.err(path.clone(), "no such skin".into()))?;
    let joints: Vec<usize> = skin.joints.iter().map(|j| j.value()).collect();
    if let Some(j) = joints.iter().find(|&&j| j >= n) {
        return Err(cx.err(path, format!("joint node {j} does not exist")));
    }
    let inverse_bind = match skin.inverse_bind_matrices {
        None => vec![Mat4::IDENTITY; joints.len()],
        Some(a) => {
            let d = cx.floats(a.value(), &[Type::Mat4], "inverse bind matrices")?;
            if d.count < joints.len() {
                return Err(cx.err(
                    path,
                    format!(
                        "{} inverse bind matrices for {} joints",
                        d.count,
                        joints.len()
                    ),
                ));
            }
            d.values
                .chunks_exact(16)
                .map(|m| Mat4::from_cols_array(&std::array::from_fn(|k| m[k] as f32)))
                .collect()
        }
    };
    Ok(Skin {
        joints,
        inverse_bind,
    })
}

fn read_prim(cx: &Ctx, m: usize, p: usize) -> Result<Prim, LoadError> {
    let path = format!("meshes[{m}].primitives[{p}]");
    let prim = &cx.root.meshes[m].primitives[p];
    let attr = |s: Semantic| prim.attributes.get(&Checked::Valid(s)).map(|a| a.value());
    let pa = attr(Semantic::Positions)
        .ok_or_else(|| cx.err(path.clone(), "triangle primitive without POSITION".into()))?;
    let pd = cx.floats(pa, &[Type::Vec3], "POSITION")?;
    let positions: Vec<Vec3> = pd
        .values
        .chunks_exact(3)
        .map(|v| Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32))
        .collect();
    if let Some(k) = positions.iter().position(|v| !v.is_finite()) {
        return Err(cx.err(
            format!("accessors[{pa}]"),
            format!("POSITION {k} overflows f32"),
        ));
    }
    let nv = positions.len();
    let indices: Vec<u32> = match prim.indices {
        Some(a) => cx.integers(a.value(), Type::Scalar, "indices")?,
        None => (0..nv as u32).collect(),
    };
    if !indices.len().is_multiple_of(3) {
        return Err(cx.err(
            path,
            format!("{} indices do not make whole triangles", indices.len()),
        ));
    }
    if let Some(i) = indices.iter().find(|&&i| i as usize >= nv) {
        return Err(cx.err(path, format!("index {i} out of range for {nv} vertices")));
    }
    let triangles = indices
        .chunks_exact(3)
        .map(|t| [t[0], t[1], t[2]])
        .collect();

    // Every JOINTS_k/WEIGHTS_k pair, 4 influences each.
    let mut sets = Vec::new();
    for k in 0.. {
        match (attr(Semantic::Joints(k)), attr(Semantic::Weights(k))) {
            (Some(j), Some(w)) => {
                let joints = cx.integers(j, Type::Vec4, "JOINTS")?;
                let weights = cx.floats(w, &[Type::Vec4], "WEIGHTS")?;
                if joints.len() != 4 * nv || weights.count != nv {
                    return Err(cx.err(
                        path,
                        format!("JOINTS_{k}/WEIGHTS_{k} counts differ from the {nv} positions"),
                    ));
                }
                sets.push((joints, weights.values));
            }
            _ => break,
        }
    }
    let influences = 4 * sets.len();
    let mut joints = Vec::with_capacity(influences * nv);
    let mut weights = Vec::with_capacity(influences * nv);
    for v in 0..nv {
        for (js, ws) in &sets {
            joints.extend_from_slice(&js[4 * v..4 * v + 4]);
            weights.extend(ws[4 * v..4 * v + 4].iter().map(|&w| w as f32));
        }
    }
    Ok(Prim {
        positions,
        triangles,
        joints,
        weights,
        influences,
    })
}

fn read_channel(
    cx: &Ctx,
    a: usize,
    s: usize,
    sampler: &json::animation::Sampler,
    node: usize,
    target: Target,
) -> Result<Channel, LoadError> {
    let path = format!("animations[{a}].samplers[{s}]");
    let interp = match sampler.interpolation {
        Checked::Valid(i) => i,
        Checked::Invalid => return Err(cx.err(path, "invalid interpolation".into())),
    };
    let input = cx.floats(sampler.input.value(), &[Type::Scalar], "sampler input")?;
    let times: Vec<f32> = input.values.iter().map(|&t| t as f32).collect();
    if times.is_empty() {
        return Err(cx.err(path, "sampler has no keyframes".into()));
    }
    if times.windows(2).any(|w| w[1] < w[0]) {
        return Err(cx.err(path, "sampler input times decrease".into()));
    }
    let comps = if target == Target::Rotation { 4 } else { 3 };
    let ty = if comps == 4 { Type::Vec4 } else { Type::Vec3 };
    let output = cx.floats(sampler.output.value(), &[ty], "sampler output")?;
    let per_key = if interp == Interpolation::CubicSpline {
        3
    } else {
        1
    };
    if Some(output.count) != times.len().checked_mul(per_key) {
        return Err(cx.err(
            path,
            format!(
                "{} output values for {} keyframes ({interp:?})",
                output.count,
                times.len()
            ),
        ));
    }
    // Cubic spline keys are (in-tangent, value, out-tangent): keep the values only.
    let skip = if per_key == 3 { 1 } else { 0 };
    let values: Vec<f32> = output
        .values
        .chunks_exact(comps * per_key)
        .flat_map(|k| {
            k[skip * comps..(skip + 1) * comps]
                .iter()
                .map(|&v| v as f32)
        })
        .collect();
    if target == Target::Rotation
        && values
            .chunks_exact(4)
            .any(|q| Quat::from_slice(q).length() < 1e-6)
    {
        return Err(cx.err(path, "rotation key is not a unit quaternion".into()));
    }
    Ok(Channel {
        node,
        target,
        step: interp == Interpolation::Step,
        times,
        values,
    })
}

impl Channel {
    /// Index of the key at or before `t` and the blend towards the next one.
    fn locate(&self, t: f32) -> (usize, usize, f32) {
        let last = self.times.len() - 1;
        let k = self.times.partition_point(|&x| x <= t);
        if k == 0 {
            return (0, 0, 0.0);
        }
        if k > last {
            return (last, last, 0.0);
        }
        let (t0, t1) = (self.times[k - 1], self.times[k]);
        let s = if self.step || t1 <= t0 {
            0.0
        } else {
            ((t - t0) / (t1 - t0)).clamp(0.0, 1.0)
        };
        (k - 1, k, s)
    }

    fn apply(&self, t: f32, node: &mut Node) {
        let (a, b, s) = self.locate(t);
        match self.target {
            Target::Rotation => {
                let qa = Quat::from_slice(&self.values[4 * a..]).normalize();
                let qb = Quat::from_slice(&self.values[4 * b..]).normalize();
                node.r = qa.slerp(qb, s).normalize();
            }
            tr => {
                let va = Vec3::from_slice(&self.values[3 * a..]);
                let vb = Vec3::from_slice(&self.values[3 * b..]);
                let v = va.lerp(vb, s);
                if tr == Target::Translation {
                    node.t = v;
                } else {
                    node.s = v;
                }
            }
        }
    }
}

impl Rig {
    pub(crate) fn vertex_count(&self) -> usize {
        self.instances
            .iter()
            .map(|i| self.prims[i.prim].positions.len())
            .sum()
    }

    /// Poses the scene at time `t` with animation `only` (all of them when `None`); later
    /// channels on the same node property win.
    pub(crate) fn evaluate(&self, only: Option<usize>, t: f32, out: &mut Vec<[f32; 3]>) {
        let mut nodes = self.nodes.clone();
        for (a, channels) in self.animations.iter().enumerate() {
            if only.is_some_and(|o| o != a) {
                continue;
            }
            for ch in channels {
                ch.apply(t, &mut nodes[ch.node]);
            }
        }
        let mut world = vec![Mat4::IDENTITY; nodes.len()];
        for &i in &self.order {
            let nd = &nodes[i];
            let local = nd
                .matrix
                .unwrap_or_else(|| Mat4::from_scale_rotation_translation(nd.s, nd.r, nd.t));
            world[i] = match nd.parent {
                Some(p) => world[p] * local,
                None => local,
            };
        }
        out.clear();
        out.reserve(self.vertex_count());
        let mut joint_mats = Vec::new();
        for inst in &self.instances {
            let pr = &self.prims[inst.prim];
            match inst.skin {
                Some(s) => {
                    let skin = &self.skins[s];
                    joint_mats.clear();
                    joint_mats.extend(
                        skin.joints
                            .iter()
                            .zip(&skin.inverse_bind)
                            .map(|(&j, ibm)| world[j] * *ibm),
                    );
                    let k = pr.influences;
                    for (v, p) in pr.positions.iter().enumerate() {
                        let mut acc = Vec3::ZERO;
                        let mut sum = 0.0;
                        for (&j, &w) in pr.joints[k * v..k * v + k]
                            .iter()
                            .zip(&pr.weights[k * v..k * v + k])
                        {
                            if w != 0.0 {
                                acc += w * joint_mats[j as usize].transform_point3(*p);
                                sum += w;
                            }
                        }
                        // Weights should sum to 1; normalise, and fall back to the node's own
                        // transform for a vertex that no joint moves.
                        let q = if sum > 0.0 {
                            acc / sum
                        } else {
                            world[inst.node].transform_point3(*p)
                        };
                        out.push(q.to_array());
                    }
                }
                None => {
                    let m = world[inst.node];
                    out.extend(
                        pr.positions
                            .iter()
                            .map(|p| m.transform_point3(*p).to_array()),
                    );
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trips() {
        assert_eq!(base64("TWFu").unwrap(), b"Man");
        assert_eq!(base64("TWE=").unwrap(), b"Ma");
        assert_eq!(base64("TQ==").unwrap(), b"M");
        assert_eq!(base64("TQ").unwrap(), b"M");
        assert!(base64("T").is_none());
        assert!(base64("T*==").is_none());
        assert_eq!(base64("").unwrap(), b"");
    }

    #[test]
    fn percent_decodes() {
        assert_eq!(percent_decode("a%20b.bin"), "a b.bin");
        assert_eq!(percent_decode("a%2"), "a%2");
        assert_eq!(percent_decode("%"), "%");
        assert_eq!(percent_decode("%zz"), "%zz");
    }

    const TRI: &str = r#"{"asset":{"version":"2.0"},
        "buffers":[{"byteLength":36,"uri":"data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA"}],
        "bufferViews":[{"buffer":0,"byteLength":36}],
        "accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3"}],
        "meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],
        "nodes":[{"mesh":0,"translation":[0,0,5]}],
        "scenes":[{"nodes":[0]}]}"#;

    #[test]
    fn reads_an_embedded_triangle() {
        let a = parse_gltf(TRI.as_bytes(), "t.gltf", None).unwrap();
        let m = a.mesh_at(0.0);
        assert_eq!(m.triangles, vec![[0, 1, 2]]);
        assert_eq!(
            m.vertices,
            vec![[0.0, 0.0, 5.0], [1.0, 0.0, 5.0], [0.0, 1.0, 5.0]]
        );
        assert_eq!(a.duration(), 0.0);
    }

    #[test]
    fn reports_json_positions() {
        let e = parse_gltf(b"{\n\"asset\": 3", "t.gltf", None).unwrap_err();
        assert_eq!(e.position, Position::Line(2), "{e}");
        let bad = TRI.replace(r#""count":3"#, r#""count":4"#);
        let e = parse_gltf(bad.as_bytes(), "t.gltf", None).unwrap_err();
        assert_eq!(e.position, Position::Json("accessors[0]".into()), "{e}");
        assert!(e.reason.contains("do not fit"), "{e}");
        let bad = TRI.replace(r#""POSITION":0"#, r#""POSITION":7"#);
        let e = parse_gltf(bad.as_bytes(), "t.gltf", None).unwrap_err();
        assert!(matches!(e.position, Position::Json(_)), "{e}");
        let bad = TRI.replace(r#""uri":"data"#, r#""uri":"x.bin","u":"data"#);
        let e = parse_gltf(bad.as_bytes(), "t.gltf", None).unwrap_err();
        assert!(e.reason.contains("no directory"), "{e}");
        let bad = TRI.replace(
            r#""nodes":[{"mesh":0,"#,
            r#""nodes":[{"mesh":0,"children":[0],"#,
        );
        let e = parse_gltf(bad.as_bytes(), "t.gltf", None).unwrap_err();
        assert!(e.reason.contains("more than one parent"), "{e}");
    }

    #[test]
    fn rejects_bad_glb_containers() {
        let e = parse_gltf(b"glTF\x02\0\0\0\x04\0\0\0", "t.glb", None).unwrap_err();
        assert!(e.reason.contains("shorter than its header"), "{e}");
        let e = parse_gltf(b"glTF\x02\0\0\0\xff\0\0\0", "t.glb", None).unwrap_err();
        assert!(e.reason.contains("truncated"), "{e}");
        let e = parse_gltf(b"glTF\x01\0\0\0\x0c\0\0\0", "t.glb", None).unwrap_err();
        assert_eq!(e.position, Position::Byte(4), "{e}");
        let e = parse_gltf(b"glTF\x02\0\0\0\x14\0\0\0\xff\0\0\0JSON", "t.glb", None).unwrap_err();
        assert_eq!(e.position, Position::Byte(12), "{e}");
    }
}
