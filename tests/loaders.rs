//! Scene file loaders: the real MD2 and OFF files, round trips of the same meshes through every
//! format (written here by hand), glTF node animation and skinning checked against transforms
//! computed here, and malformed input of every kind, including a proptest that mutates valid
//! files and asserts that loading never panics and always explains itself.

mod common;

use std::f32::consts::FRAC_PI_2;
use std::path::{Path, PathBuf};

use common::scene_path;
use proptest::prelude::*;
use rtanim::geometry::shapes::torus;
use rtanim::io::*;

// ----- helpers ---------------------------------------------------------------------------------

/// A scratch directory removed when dropped.
struct TmpDir(PathBuf);

impl TmpDir {
    fn new(tag: &str) -> Self {
        let p = std::env::temp_dir().join(format!("rtanim-loaders-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        TmpDir(p)
    }
    fn write(&self, name: &str, data: &[u8]) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, data).unwrap();
        p
    }
}

impl Drop for TmpDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The torus used by the round trips, with its quads: each quad fans into the torus's two
/// triangles, so polygon files must load back to exactly `torus()`.
fn torus_with_quads() -> (MeshData, Vec<Vec<u32>>) {
    let m = torus(12, 8, 2.0, 0.5);
    let quads: Vec<Vec<u32>> = m
        .triangles
        .chunks_exact(2)
        .map(|t| vec![t[0][0], t[0][1], t[0][2], t[1][2]])
        .collect();
    let fanned: Vec<[u32; 3]> = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    assert_eq!(fanned, m.triangles);
    (m, quads)
}

fn tri_positions(m: &MeshData) -> Vec<[[f32; 3]; 3]> {
    m.triangles
        .iter()
        .map(|t| t.map(|i| m.vertices[i as usize]))
        .collect()
}

fn close(a: [f32; 3], b: [f32; 3], tol: f32) -> bool {
    (0..3).all(|k| (a[k] - b[k]).abs() <= tol)
}

fn assert_close(got: &[[f32; 3]], want: &[[f32; 3]], tol: f32) {
    assert_eq!(got.len(), want.len());
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(close(*g, *w, tol), "vertex {i}: got {g:?}, want {w:?}");
    }
}

/// An error must name the file, a position and a reason.
fn assert_explained(e: &LoadError, file: &str) {
    assert_eq!(e.file, file, "{e}");
    assert_ne!(e.position, Position::Unknown, "{e}");
    assert!(!e.reason.trim().is_empty(), "{e}");
}

/// A successful load must be a usable mesh.
fn assert_sane(m: &MeshData) {
    assert!(m.vertices.iter().flatten().all(|c| c.is_finite()));
    assert!(m
        .triangles
        .iter()
        .flatten()
        .all(|&i| (i as usize) < m.vertices.len()));
}

fn off_text(m: &MeshData) -> String {
    let mut s = format!("OFF\n{} {} 0\n", m.vertices.len(), m.triangles.len());
    for v in &m.vertices {
        s += &format!("{:?} {:?} {:?}\n", v[0], v[1], v[2]);
    }
    for t in &m.triangles {
        s += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
    }
    s
}

/// Two objects: the first half of the quads with absolute indices, the rest with negative
/// (relative) ones and normal references, among statements the loader must skip.
fn obj_text(m: &MeshData, quads: &[Vec<u32>]) -> String {
    let nv = m.vertices.len() as i64;
    let mut s = String::from("# torus\nmtllib none.mtl\no first\n");
    for v in &m.vertices {
        s += &format!("v {:?} {:?} {:?}\n", v[0], v[1], v[2]);
    }
    s += "vt 0 0\nvn 0 1 0\nusemtl red\ns off\n";
    let half = quads.len() / 2;
    for q in &quads[..half] {
        s += &format!("f {} {} {} {}\n", q[0] + 1, q[1] + 1, q[2] + 1, q[3] + 1);
    }
    s += "o second\ng part\nl 1 2 3\np 1\n";
    for q in &quads[half..] {
        let r = |i: u32| i as i64 - nv;
        s += &format!(
            "f {}/1/1 {}//1 {}/1 {}\n",
            r(q[0]),
            r(q[1]),
            r(q[2]),
            r(q[3])
        );
    }
    s
}

fn ply_ascii(m: &MeshData, quads: &[Vec<u32>]) -> String {
    let mut s = format!(
        "ply\nformat ascii 1.0\ncomment torus\nelement vertex {}\nproperty float x\n\
         property float y\nproperty float z\nproperty uchar red\nelement face {}\n\
         property list uchar int vertex_indices\nelement extra 1\nproperty int a\nend_header\n",
        m.vertices.len(),
        quads.len()
    );
    for v in &m.vertices {
        s += &format!("{:?} {:?} {:?} 7\n", v[0], v[1], v[2]);
    }
    for q in quads {
        s += &format!("4 {} {} {} {}\n", q[0], q[1], q[2], q[3]);
    }
    s += "42\n";
    s
}

/// Little endian: float coordinates, `uchar`/`int` lists, an extra vertex property and an
/// extra element first. Big endian: double coordinates, `ushort`/`uint` lists named
/// `vertex_index`, an extra face property.
fn ply_binary(m: &MeshData, quads: &[Vec<u32>], big: bool) -> Vec<u8> {
    let header = if big {
        format!(
            "ply\nformat binary_big_endian 1.0\nelement vertex {}\nproperty double x\n\
             property double y\nproperty double z\nelement face {}\n\
             property list ushort uint vertex_index\nproperty float quality\nend_header\n",
            m.vertices.len(),
            quads.len()
        )
    } else {
        format!(
            "ply\nformat binary_little_endian 1.0\nelement camera 1\nproperty list uchar float k\n\
             element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
             property short s\nelement face {}\nproperty list uchar int vertex_indices\n\
             end_header\n",
            m.vertices.len(),
            quads.len()
        )
    };
    let mut d = header.into_bytes();
    let put = |d: &mut Vec<u8>, le: &[u8]| {
        let mut b = le.to_vec();
        if big {
            b.reverse();
        }
        d.extend_from_slice(&b);
    };
    if !big {
        d.push(2);
        put(&mut d, &1.0f32.to_le_bytes());
        put(&mut d, &2.0f32.to_le_bytes());
    }
    for v in &m.vertices {
        for c in v {
            if big {
                put(&mut d, &f64::from(*c).to_le_bytes());
            } else {
                put(&mut d, &c.to_le_bytes());
            }
        }
        if !big {
            put(&mut d, &(-3i16).to_le_bytes());
        }
    }
    for q in quads {
        if big {
            put(&mut d, &4u16.to_le_bytes());
            for i in q {
                put(&mut d, &i.to_le_bytes());
            }
            put(&mut d, &0.5f32.to_le_bytes());
        } else {
            d.push(4);
            for i in q {
                put(&mut d, &(*i as i32).to_le_bytes());
            }
        }
    }
    d
}

/// A small glTF writer: one binary buffer, one view per accessor.
#[derive(Default)]
struct Gltf {
    bin: Vec<u8>,
    views: Vec<String>,
    accessors: Vec<String>,
}

const F32: u32 = 5126;
const U8: u32 = 5121;
const U16: u32 = 5123;
const U32: u32 = 5125;

impl Gltf {
    fn add(&mut self, bytes: &[u8], component: u32, count: usize, ty: &str, extra: &str) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let off = self.bin.len();
        self.bin.extend_from_slice(bytes);
        self.views.push(format!(
            r#"{{"buffer":0,"byteOffset":{off},"byteLength":{}}}"#,
            bytes.len()
        ));
        self.accessors.push(format!(
            r#"{{"bufferView":{},"componentType":{component},"count":{count},"type":"{ty}"{extra}}}"#,
            self.views.len() - 1
        ));
        self.accessors.len() - 1
    }

    fn f32s(&mut self, v: &[f32], ty: &str) -> usize {
        let n = match ty {
            "SCALAR" => 1,
            "VEC3" => 3,
            "VEC4" => 4,
            "MAT4" => 16,
            _ => unreachable!(),
        };
        let bytes: Vec<u8> = v.iter().flat_map(|f| f.to_le_bytes()).collect();
        self.add(&bytes, F32, v.len() / n, ty, "")
    }

    fn positions(&mut self, v: &[[f32; 3]], with_bounds: bool) -> usize {
        let bytes: Vec<u8> = v.iter().flatten().flat_map(|f| f.to_le_bytes()).collect();
        let extra = if with_bounds {
            let lo = (0..3).map(|k| v.iter().map(|p| p[k]).fold(f32::INFINITY, f32::min));
            let hi = (0..3).map(|k| v.iter().map(|p| p[k]).fold(f32::NEG_INFINITY, f32::max));
            let l: Vec<String> = lo.map(|x| format!("{x:?}")).collect();
            let h: Vec<String> = hi.map(|x| format!("{x:?}")).collect();
            format!(r#","min":[{}],"max":[{}]"#, l.join(","), h.join(","))
        } else {
            String::new()
        };
        self.add(&bytes, F32, v.len(), "VEC3", &extra)
    }

    fn indices(&mut self, t: &[[u32; 3]], component: u32) -> usize {
        let bytes: Vec<u8> = match component {
            U16 => t
                .iter()
                .flatten()
                .flat_map(|&i| (i as u16).to_le_bytes())
                .collect(),
            _ => t.iter().flatten().flat_map(|&i| i.to_le_bytes()).collect(),
        };
        self.add(&bytes, component, t.len() * 3, "SCALAR", "")
    }

    /// The document, with `rest` holding meshes, nodes, scenes and so on.
    fn json(&self, uri: Option<&str>, rest: &str) -> String {
        let uri = uri.map_or(String::new(), |u| format!(r#","uri":"{u}""#));
        format!(
            r#"{{"asset":{{"version":"2.0"}},"buffers":[{{"byteLength":{}{uri}}}],"bufferViews":[{}],"accessors":[{}],{rest}}}"#,
            self.bin.len(),
            self.views.join(","),
            self.accessors.join(",")
        )
    }

    fn glb(&self, rest: &str) -> Vec<u8> {
        let mut json = self.json(None, rest).into_bytes();
        while !json.len().is_multiple_of(4) {
            json.push(b' ');
        }
        let mut bin = self.bin.clone();
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        let total = 12 + 8 + json.len() + 8 + bin.len();
        let mut d = b"glTF".to_vec();
        d.extend_from_slice(&2u32.to_le_bytes());
        d.extend_from_slice(&(total as u32).to_le_bytes());
        d.extend_from_slice(&(json.len() as u32).to_le_bytes());
        d.extend_from_slice(b"JSON");
        d.extend_from_slice(&json);
        d.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        d.extend_from_slice(b"BIN\0");
        d.extend_from_slice(&bin);
        d
    }

    fn base64(&self) -> String {
        const A: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
        let mut s = String::new();
        for c in self.bin.chunks(3) {
            let n = (u32::from(c[0]) << 16)
                | (u32::from(*c.get(1).unwrap_or(&0)) << 8)
                | u32::from(*c.get(2).unwrap_or(&0));
            for k in 0..4 {
                if k <= c.len() {
                    s.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
                } else {
                    s.push('=');
                }
            }
        }
        s
    }

    fn embedded(&self, rest: &str) -> String {
        let uri = format!("data:application/octet-stream;base64,{}", self.base64());
        self.json(Some(&uri), rest)
    }
}

// ----- real data -------------------------------------------------------------------------------

fn le_i32(d: &[u8], at: usize) -> i32 {
    i32::from_le_bytes(d[at..at + 4].try_into().unwrap())
}
fn le_f32(d: &[u8], at: usize) -> f32 {
    f32::from_le_bytes(d[at..at + 4].try_into().unwrap())
}

/// Vertex `v` of frame `f` of an MD2 file, decoded straight from the bytes.
fn md2_vertex(d: &[u8], f: usize, v: usize) -> [f32; 3] {
    let frame_size = le_i32(d, 16) as usize;
    let at = le_i32(d, 56) as usize + f * frame_size;
    let mut p = [0f32; 3];
    for (k, c) in p.iter_mut().enumerate() {
        *c = f32::from(d[at + 40 + 4 * v + k]) * le_f32(d, at + 4 * k) + le_f32(d, at + 12 + 4 * k);
    }
    p
}

#[test]
fn faerie_md2_counts_positions_and_triangles() {
    let path = scene_path("faerie.md2");
    let bytes = std::fs::read(&path).unwrap();
    let md2 = load_md2(&path).unwrap();
    assert_eq!(md2.triangles.len(), 654);
    assert_eq!(md2.frames.len(), 198);
    assert!(md2.frames.iter().all(|f| f.vertices.len() == 366));
    for (f, v) in [(0, 0), (0, 365), (57, 123), (197, 200)] {
        assert_eq!(
            md2.frames[f].vertices[v],
            md2_vertex(&bytes, f, v),
            "frame {f} vertex {v}"
        );
    }
    let ofs_tris = le_i32(&bytes, 52) as usize;
    for t in [0, 653] {
        let at = ofs_tris + 12 * t;
        let want: [u32; 3] = std::array::from_fn(|k| {
            u32::from(u16::from_le_bytes([
                bytes[at + 2 * k],
                bytes[at + 2 * k + 1],
            ]))
        });
        assert_eq!(md2.triangles[t], want);
    }
    assert_eq!(md2.frames[0].name, "stand01");
    assert_eq!(md2.frames[197].name, "death308");

    let m = load_mesh(&path).unwrap();
    assert_eq!(m, md2.frame_mesh(0));
    assert_sane(&m);
}

#[test]
fn faerie_md2_frame_names_group_into_clips() {
    let md2 = load_md2(scene_path("faerie.md2")).unwrap();
    let clips = md2.clips();
    let got: Vec<(&str, usize, usize)> = clips
        .iter()
        .map(|c| (c.name.as_str(), c.frames.start, c.frames.end))
        .collect();
    let want = [
        ("stand", 0, 40),
        ("run", 40, 46),
        ("attack", 46, 54),
        ("pain1", 54, 58),
        ("pain2", 58, 62),
        ("pain3", 62, 66),
        ("jump", 66, 72),
        ("flip", 72, 84),
        ("salute", 84, 95),
        ("taunt", 95, 112),
        ("wave", 112, 123),
        ("point", 123, 135),
        ("crstnd", 135, 154),
        ("crwalk", 154, 160),
        ("crattak", 160, 169),
        ("crpain", 169, 173),
        ("crdeath", 173, 178),
        ("death1", 178, 184),
        ("death2", 184, 190),
        ("death3", 190, 198),
    ];
    assert_eq!(got, want);
    // Every frame's name really starts with its clip's name.
    for c in &clips {
        for f in c.frames.clone() {
            assert!(md2.frames[f].name.starts_with(&c.name));
        }
    }
    // The animation's clips are the same, in seconds at 10 frames/s.
    let anim = load_animation(scene_path("faerie.md2")).unwrap();
    let run = anim.clips().iter().find(|c| c.name == "run").unwrap();
    assert_eq!((run.start, run.end), (4.0, 4.6));
}

#[test]
fn faerie_md2_interpolates_between_keyframes() {
    let md2 = load_md2(scene_path("faerie.md2")).unwrap();
    let anim = load_animation(scene_path("faerie.md2")).unwrap();
    assert_eq!(anim.vertex_count(), 366);
    assert_eq!(anim.triangles, md2.triangles);
    assert!((anim.duration() - 19.8).abs() < 1e-5);
    let mut v = Vec::new();
    let mid = |a: &[[f32; 3]], b: &[[f32; 3]]| -> Vec<[f32; 3]> {
        a.iter()
            .zip(b)
            .map(|(p, q)| std::array::from_fn(|k| 0.5 * (p[k] + q[k])))
            .collect()
    };
    for k in [0usize, 39, 100, 196] {
        anim.vertices_at((k as f32 + 0.5) / MD2_FRAME_RATE, &mut v);
        assert_close(
            &v,
            &mid(&md2.frames[k].vertices, &md2.frames[k + 1].vertices),
            1e-3,
        );
    }
    // On a keyframe exactly, and past the end the timeline wraps; the last frame blends into the
    // first.
    anim.vertices_at(3.0, &mut v);
    assert_close(&v, &md2.frames[30].vertices, 1e-3);
    anim.vertices_at(19.8 + 3.0, &mut v);
    assert_close(&v, &md2.frames[30].vertices, 1e-3);
    anim.vertices_at(19.75, &mut v);
    assert_close(
        &v,
        &mid(&md2.frames[197].vertices, &md2.frames[0].vertices),
        1e-3,
    );
    // A clip played alone loops within its own frames.
    let run = anim.clips().iter().position(|c| c.name == "run").unwrap();
    anim.clip_vertices_at(run, 0.55, &mut v);
    assert_close(
        &v,
        &mid(&md2.frames[45].vertices, &md2.frames[40].vertices),
        1e-3,
    );
}

#[test]
fn bunny_off_through_the_dispatcher() {
    let m = load_mesh(scene_path("bunny.off")).unwrap();
    assert_eq!(m.triangles.len(), 75_408);
    assert_sane(&m);
    let a = load_animation(scene_path("bunny.off")).unwrap();
    assert_eq!(a.duration(), 0.0);
    assert!(a.clips().is_empty());
    assert_eq!(a.mesh_at(12.5), m);
}

// ----- round trips -----------------------------------------------------------------------------

#[test]
fn off_obj_and_ply_round_trip() {
    let (m, quads) = torus_with_quads();
    let dir = TmpDir::new("roundtrip");
    let off = dir.write("t.off", off_text(&m).as_bytes());
    assert_eq!(load_mesh(&off).unwrap(), m);

    // OBJ: tobj renumbers vertices in order of first use, so compare triangle by triangle.
    let obj = dir.write("t.OBJ", obj_text(&m, &quads).as_bytes());
    let o = load_mesh(&obj).unwrap();
    assert_sane(&o);
    assert_eq!(tri_positions(&o), tri_positions(&m));

    for (name, data) in [
        ("a.ply", ply_ascii(&m, &quads).into_bytes()),
        ("le.ply", ply_binary(&m, &quads, false)),
        ("be.Ply", ply_binary(&m, &quads, true)),
    ] {
        let p = dir.write(name, &data);
        assert_eq!(load_mesh(&p).unwrap(), m, "{name}");
        let a = load_animation(&p).unwrap();
        assert_eq!((a.vertex_count(), a.duration()), (m.vertices.len(), 0.0));
    }
}

/// glTF scene holding the torus under a parent node; `rest` tweaks nodes.
fn torus_gltf(g: &mut Gltf, m: &MeshData, index_type: u32, bounds: bool) -> String {
    let pos = g.positions(&m.vertices, bounds);
    let idx = g.indices(&m.triangles, index_type);
    // A POINTS primitive must be skipped.
    format!(
        r#""meshes":[{{"primitives":[{{"attributes":{{"POSITION":{pos}}},"indices":{idx}}},{{"attributes":{{"POSITION":{pos}}},"mode":0}}]}}]"#
    )
}

#[test]
fn gltf_and_glb_round_trip_with_node_transforms() {
    let (m, _) = torus_with_quads();
    let dir = TmpDir::new("gltf");

    // .gltf + external .bin (name needing percent-decoding), identity transforms: exact.
    let mut g = Gltf::default();
    let meshes = torus_gltf(&mut g, &m, U16, true);
    let rest = format!(
        r#"{meshes},"nodes":[{{"children":[1]}},{{"mesh":0}}],"scene":0,"scenes":[{{"nodes":[0]}}]"#
    );
    dir.write("torus data.bin", &g.bin);
    let p = dir.write("t.gltf", g.json(Some("torus%20data.bin"), &rest).as_bytes());
    assert_eq!(load_mesh(&p).unwrap(), m);
    let a = load_animation(&p).unwrap();
    assert_eq!((a.duration(), a.clips().len()), (0.0, 0));

    // .glb, u32 indices, no POSITION bounds, a translated parent and a scaled child, plus a
    // second instance of the mesh under a matrix node (90 degrees about z, then z + 1).
    let mut g = Gltf::default();
    let meshes = torus_gltf(&mut g, &m, U32, false);
    let rest = format!(
        r#"{meshes},"nodes":[{{"translation":[1,2,3],"children":[1]}},{{"mesh":0,"scale":[2,2,2]}},
           {{"mesh":0,"matrix":[0,1,0,0, -1,0,0,0, 0,0,1,0, 0,0,1,1]}}],
           "scenes":[{{"nodes":[0,2]}}]"#
    );
    let p = dir.write("t.GLB", &g.glb(&rest));
    let got = load_mesh(&p).unwrap();
    let n = m.vertices.len();
    let mut want: Vec<[f32; 3]> = m
        .vertices
        .iter()
        .map(|v| [2.0 * v[0] + 1.0, 2.0 * v[1] + 2.0, 2.0 * v[2] + 3.0])
        .collect();
    want.extend(m.vertices.iter().map(|v| [-v[1], v[0], v[2] + 1.0]));
    assert_close(&got.vertices, &want, 1e-5);
    let mut tris = m.triangles.clone();
    tris.extend(m.triangles.iter().map(|t| t.map(|i| i + n as u32)));
    assert_eq!(got.triangles, tris);

    // Embedded base64 buffer, parsed from memory.
    let mut g = Gltf::default();
    let meshes = torus_gltf(&mut g, &m, U32, true);
    let rest = format!(r#"{meshes},"nodes":[{{"mesh":0}}],"scenes":[{{"nodes":[0]}}]"#);
    let a = parse_gltf(g.embedded(&rest).as_bytes(), "mem.gltf", None).unwrap();
    assert_eq!(a.mesh_at(0.0), m);
}

// ----- glTF animation and skinning -------------------------------------------------------------

/// Rotation about y by `a`: what a unit quaternion (0, sin a/2, 0, cos a/2) does.
fn rot_y(a: f32, v: [f32; 3]) -> [f32; 3] {
    [
        a.cos() * v[0] + a.sin() * v[2],
        v[1],
        -a.sin() * v[0] + a.cos() * v[2],
    ]
}

#[test]
fn gltf_node_animation_linear_step_and_cubic() {
    let tri = [[1.0f32, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]];
    let mut g = Gltf::default();
    let pos = g.positions(&tri, true);
    // Rotation about y: 0, 90, 180 degrees at t = 0, 1, 2 (LINEAR, i.e. slerp).
    let times = g.f32s(&[0.0, 1.0, 2.0], "SCALAR");
    let h = FRAC_PI_2 / 2.0;
    let rot = g.f32s(
        &[
            0.0,
            0.0,
            0.0,
            1.0,
            0.0,
            h.sin(),
            0.0,
            h.cos(),
            0.0,
            1.0,
            0.0,
            0.0,
        ],
        "VEC4",
    );
    // Translation STEP: y = 0 from t = 0, y = 3 from t = 1.
    let step_times = g.f32s(&[0.0, 1.0], "SCALAR");
    let step_vals = g.f32s(&[0.0, 0.0, 0.0, 0.0, 3.0, 0.0], "VEC3");
    // Scale CUBICSPLINE 1 -> 2 over [0, 2] with arbitrary tangents: falls back to linear.
    let cubic_times = g.f32s(&[0.0, 2.0], "SCALAR");
    let cubic_vals = g.f32s(
        &[
            9.0, 9.0, 9.0, 1.0, 1.0, 1.0, -5.0, 7.0, 1.0, //
            4.0, 4.0, 4.0, 2.0, 2.0, 2.0, 8.0, 8.0, 8.0,
        ],
        "VEC3",
    );
    let rest = format!(
        r#""meshes":[{{"primitives":[{{"attributes":{{"POSITION":{pos}}}}}]}}],
        "nodes":[{{"mesh":0}}],"scenes":[{{"nodes":[0]}}],
        "animations":[{{"name":"spin","samplers":[
            {{"input":{times},"output":{rot}}},
            {{"input":{step_times},"output":{step_vals},"interpolation":"STEP"}}],
          "channels":[{{"sampler":0,"target":{{"node":0,"path":"rotation"}}}},
                      {{"sampler":1,"target":{{"node":0,"path":"translation"}}}}]}},
          {{"name":"grow","samplers":[{{"input":{cubic_times},"output":{cubic_vals},"interpolation":"CUBICSPLINE"}}],
          "channels":[{{"sampler":0,"target":{{"node":0,"path":"scale"}}}}]}}]"#
    );
    let dir = TmpDir::new("anim");
    let p = dir.write("anim.glb", &g.glb(&rest));
    let a = load_animation(&p).unwrap();
    assert_eq!(a.duration(), 2.0);
    assert_eq!(
        a.clips(),
        &[
            Clip {
                name: "spin".into(),
                start: 0.0,
                end: 2.0
            },
            Clip {
                name: "grow".into(),
                start: 0.0,
                end: 2.0
            }
        ]
    );
    // All animations together: v' = T + R(S v).
    let expect = |angle: f32, ty: f32, s: f32| -> Vec<[f32; 3]> {
        tri.iter()
            .map(|v| {
                let r = rot_y(angle, v.map(|c| c * s));
                [r[0], r[1] + ty, r[2]]
            })
            .collect()
    };
    let mut v = Vec::new();
    for (t, angle, ty, s) in [
        (0.0, 0.0, 0.0, 1.0),
        (0.5, FRAC_PI_2 / 2.0, 0.0, 1.25),
        (1.0, FRAC_PI_2, 3.0, 1.5),
        (1.5, 3.0 * FRAC_PI_2 / 2.0, 3.0, 1.75),
        (2.5, FRAC_PI_2 / 2.0, 0.0, 1.25),  // wrapped
        (-1.5, FRAC_PI_2 / 2.0, 0.0, 1.25), // wrapped from below
    ] {
        a.vertices_at(t, &mut v);
        assert_close(&v, &expect(angle, ty, s), 1e-5);
    }
    // One clip alone leaves the other's properties at rest.
    a.clip_vertices_at(0, 1.5, &mut v);
    assert_close(&v, &expect(3.0 * FRAC_PI_2 / 2.0, 3.0, 1.0), 1e-5);
    a.clip_vertices_at(1, 1.0, &mut v);
    assert_close(&v, &expect(0.0, 0.0, 1.5), 1e-5);
    // t = 0 through the static dispatcher.
    assert_close(&load_mesh(&p).unwrap().vertices, &tri, 1e-6);
}

#[test]
fn gltf_two_joint_skin() {
    // A strip along y: vertex 0 follows joint 0, vertex 1 joint 1, vertex 2 half of each, vertex
    // 3 joint 1 through a second weight slot with two zero-weight slots.
    let verts = [
        [0.0f32, 0.0, 0.0],
        [0.0, 2.0, 0.0],
        [0.5, 2.0, 0.0],
        [0.0, 1.5, 0.0],
    ];
    let mut g = Gltf::default();
    let pos = g.positions(&verts, true);
    let joints = g.add(
        &[0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0],
        U8,
        4,
        "VEC4",
        "",
    );
    let weights = g.f32s(
        &[
            1., 0., 0., 0., 1., 0., 0., 0., 0.5, 0.5, 0., 0., 0., 1., 0., 0.,
        ],
        "VEC4",
    );
    let idx = g.indices(&[[0, 1, 2], [0, 2, 3]], U16);
    // Armature at z = 5; joint 0 at its origin, joint 1 one unit up. Inverse bind matrices
    // undo the bind pose: translate by (0, 0, -5) and (0, -1, -5).
    #[rustfmt::skip]
    let ibm = g.f32s(&[
        1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., 0., 0., -5., 1.,
        1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., 0., -1., -5., 1.,
    ], "MAT4");
    let times = g.f32s(&[0.0, 1.0, 2.0], "SCALAR");
    let s = FRAC_PI_2.sin() / 2f32.sqrt();
    // Joint 1 turns 90 degrees about z over one second and holds (the timeline loops at 2 s).
    let rot = g.f32s(&[0., 0., 0., 1., 0., 0., s, s, 0., 0., s, s], "VEC4");
    let rest = format!(
        r#""meshes":[{{"primitives":[{{"attributes":{{"POSITION":{pos},"JOINTS_0":{joints},"WEIGHTS_0":{weights}}},"indices":{idx}}}]}}],
        "skins":[{{"joints":[1,2],"inverseBindMatrices":{ibm}}}],
        "nodes":[{{"translation":[0,0,5],"children":[1]}},{{"children":[2]}},{{"translation":[0,1,0]}},
                 {{"mesh":0,"skin":0,"translation":[10,0,0]}}],
        "scenes":[{{"nodes":[0,3]}}],
        "animations":[{{"samplers":[{{"input":{times},"output":{rot}}}],
                       "channels":[{{"sampler":0,"target":{{"node":2,"path":"rotation"}}}}]}}]"#
    );
    let a = parse_gltf(g.embedded(&rest).as_bytes(), "skin.gltf", None).unwrap();
    assert_eq!(a.triangles, vec![[0, 1, 2], [0, 2, 3]]);
    let mut v = Vec::new();
    // At rest the skin reproduces the bind pose; the mesh node's own translation is ignored,
    // as glTF requires for skinned meshes.
    a.vertices_at(0.0, &mut v);
    assert_close(&v, &verts, 1e-5);
    // Joint 1 at angle r about z through (0, 1): p -> (0, 1) + Rz(r) (p - (0, 1)).
    let joint1 = |r: f32, p: [f32; 3]| {
        let (x, y) = (p[0], p[1] - 1.0);
        [
            r.cos() * x - r.sin() * y,
            1.0 + r.sin() * x + r.cos() * y,
            p[2],
        ]
    };
    for (t, r) in [
        (0.5f32, FRAC_PI_2 / 2.0),
        (1.0, FRAC_PI_2),
        (1.5, FRAC_PI_2),
    ] {
        a.vertices_at(t, &mut v);
        let half = joint1(r, verts[2]);
        let want = [
            verts[0],
            joint1(r, verts[1]),
            std::array::from_fn(|k| 0.5 * verts[2][k] + 0.5 * half[k]),
            joint1(r, verts[3]),
        ];
        assert_close(&v, &want, 1e-5);
    }
    assert_eq!(a.clips()[0].name, "animation0");
}

// ----- malformed input -------------------------------------------------------------------------

/// Loads `data` with the loader for `ext`, from memory.
fn parse(ext: &str, data: &[u8], file: &str) -> Result<MeshData, LoadError> {
    match ext {
        "off" => match std::str::from_utf8(data) {
            Ok(t) => parse_off(t, file),
            // The file loader reports bad UTF-8 itself; from memory, go through a file.
            Err(_) => Err(LoadError::new(file, Position::Line(1), "not UTF-8")),
        },
        "obj" => parse_obj(data, file),
        "ply" => parse_ply(data, file),
        "md2" => parse_md2(data, file).map(|m| m.frame_mesh(0)),
        "gltf" | "glb" => parse_gltf(data, file, None).map(|a| {
            // Evaluate mid-animation too: skinning and sampling must cope with any input.
            let mut v = Vec::new();
            a.vertices_at(a.duration() * 0.37, &mut v);
            assert_eq!(v.len(), a.vertex_count());
            a.mesh_at(0.0)
        }),
        _ => unreachable!(),
    }
}

fn small_md2() -> Vec<u8> {
    // Two frames of a 4-vertex, 2-triangle model.
    let (nv, nt, nf) = (4usize, 2usize, 2usize);
    let frame_size = 40 + 4 * nv;
    let ofs_tris = 68;
    let ofs_frames = ofs_tris + 12 * nt;
    let end = ofs_frames + nf * frame_size;
    let mut d = b"IDP2".to_vec();
    for h in [
        8, 8, 8, frame_size, 0, nv, 0, nt, 0, nf, 68, 68, ofs_tris, ofs_frames, end, end,
    ] {
        d.extend_from_slice(&(h as i32).to_le_bytes());
    }
    for t in [[0u16, 1, 2], [0, 2, 3]] {
        for i in t.iter().chain(&[0, 0, 0]) {
            d.extend_from_slice(&i.to_le_bytes());
        }
    }
    for (f, name) in ["idle1", "idle2"].iter().enumerate() {
        for x in [0.5f32, 0.5, 0.5, f as f32, 0.0, 0.0] {
            d.extend_from_slice(&x.to_le_bytes());
        }
        let mut n = [0u8; 16];
        n[..name.len()].copy_from_slice(name.as_bytes());
        d.extend_from_slice(&n);
        for v in [[0u8, 0, 0], [4, 0, 0], [4, 4, 0], [0, 4, 2]] {
            d.extend_from_slice(&v);
            d.push(0);
        }
    }
    assert_eq!(d.len(), end);
    d
}

fn small_mesh() -> (MeshData, Vec<Vec<u32>>) {
    let m = torus(4, 3, 2.0, 0.5);
    let quads = m
        .triangles
        .chunks_exact(2)
        .map(|t| vec![t[0][0], t[0][1], t[0][2], t[1][2]])
        .collect();
    (m, quads)
}

fn small_gltf() -> Gltf {
    Gltf::default()
}

/// Valid files of every format: (extension, bytes).
fn samples() -> Vec<(&'static str, Vec<u8>)> {
    let (m, quads) = small_mesh();
    let mut g = small_gltf();
    let meshes = torus_gltf(&mut g, &m, U16, true);
    let times = g.f32s(&[0.0, 1.0], "SCALAR");
    let rot = g.f32s(&[0., 0., 0., 1., 0., 1., 0., 0.], "VEC4");
    let rest = format!(
        r#"{meshes},"nodes":[{{"mesh":0,"children":[1]}},{{"translation":[0,1,0]}}],"scenes":[{{"nodes":[0]}}],
        "animations":[{{"samplers":[{{"input":{times},"output":{rot}}}],"channels":[{{"sampler":0,"target":{{"node":0,"path":"rotation"}}}}]}}]"#
    );
    let mut skin = Gltf::default();
    let pos = skin.positions(&[[0., 0., 0.], [0., 1., 0.], [1., 1., 0.]], true);
    let joints = skin.add(&[0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0], U8, 3, "VEC4", "");
    let weights = skin.f32s(&[1., 0., 0., 0., 0., 1., 0., 0., 0.5, 0.5, 0., 0.], "VEC4");
    let ibm = skin.f32s(
        &[
            1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., //
            1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., 0., -1., 0., 1.,
        ],
        "MAT4",
    );
    let skin_rest = format!(
        r#""meshes":[{{"primitives":[{{"attributes":{{"POSITION":{pos},"JOINTS_0":{joints},"WEIGHTS_0":{weights}}}}}]}}],
        "skins":[{{"joints":[0,1],"inverseBindMatrices":{ibm}}}],
        "nodes":[{{"children":[1]}},{{"translation":[0,1,0],"rotation":[0,0,0.5,0.8660254]}},{{"mesh":0,"skin":0}}],
        "scenes":[{{"nodes":[0,2]}}]"#
    );
    vec![
        ("off", off_text(&m).into_bytes()),
        ("obj", obj_text(&m, &quads).into_bytes()),
        ("ply", ply_ascii(&m, &quads).into_bytes()),
        ("ply", ply_binary(&m, &quads, false)),
        ("ply", ply_binary(&m, &quads, true)),
        ("md2", small_md2()),
        ("gltf", g.embedded(&rest).into_bytes()),
        ("glb", g.glb(&rest)),
        ("glb", skin.glb(&skin_rest)),
    ]
}

#[test]
fn samples_are_valid() {
    for (ext, data) in samples() {
        let m = parse(ext, &data, "s").unwrap_or_else(|e| panic!("{ext}: {e}"));
        assert_sane(&m);
        assert!(!m.triangles.is_empty(), "{ext}");
    }
}

#[test]
fn truncated_files_fail_with_a_position() {
    for (ext, data) in samples() {
        let name = format!("cut.{ext}");
        for len in 0..data.len() {
            match parse(ext, &data[..len], &name) {
                Err(e) => assert_explained(&e, &name),
                // A text file cut at a line end can still be a smaller valid file; a binary one
                // can not.
                Ok(m) => {
                    assert!(
                        matches!(ext, "off" | "obj" | "ply" | "gltf"),
                        "{ext} cut at {len}"
                    );
                    assert_sane(&m);
                }
            }
        }
    }
    // Every strict prefix of the real MD2 file fails, at a few hundred lengths.
    let faerie = std::fs::read(scene_path("faerie.md2")).unwrap();
    for len in (0..faerie.len())
        .step_by(997)
        .chain([67, 68, faerie.len() - 1])
    {
        let e = parse_md2(&faerie[..len], "faerie.md2").unwrap_err();
        assert_explained(&e, "faerie.md2");
        assert!(matches!(e.position, Position::Byte(_)), "{e}");
    }
}

fn expect_err(ext: &str, data: &[u8], reason: &str) -> LoadError {
    let e = parse(ext, data, "bad.x").expect_err(reason);
    assert_explained(&e, "bad.x");
    assert!(e.reason.contains(reason), "wanted '{reason}': {e}");
    e
}

fn patch(data: &[u8], at: usize, bytes: &[u8]) -> Vec<u8> {
    let mut d = data.to_vec();
    d[at..at + bytes.len()].copy_from_slice(bytes);
    d
}

#[test]
fn malformed_md2() {
    let d = small_md2();
    expect_err("md2", &patch(&d, 0, b"IDP3"), "magic");
    expect_err("md2", &patch(&d, 4, &9i32.to_le_bytes()), "version 9");
    let e = expect_err("md2", &patch(&d, 24, &i32::MAX.to_le_bytes()), "too small");
    assert_eq!(e.position, Position::Byte(16));
    expect_err(
        "md2",
        &patch(&d, 32, &0x7fff_0000i32.to_le_bytes()),
        "past the end",
    );
    expect_err(
        "md2",
        &patch(&d, 40, &i32::MAX.to_le_bytes()),
        "past the end",
    );
    expect_err(
        "md2",
        &patch(&d, 40, &(-1i32).to_le_bytes()),
        "negative frame count",
    );
    expect_err(
        "md2",
        &patch(&d, 56, &i32::MAX.to_le_bytes()),
        "past the end",
    );
    let e = expect_err(
        "md2",
        &patch(&d, 68 + 4, &4u16.to_le_bytes()),
        "index 4 out of range",
    );
    assert_eq!(e.position, Position::Byte(72));
    let frames = 68 + 24;
    expect_err(
        "md2",
        &patch(&d, frames + 12, &f32::NAN.to_le_bytes()),
        "non-finite frame translation",
    );
    expect_err(
        "md2",
        &patch(&d, frames, &f32::INFINITY.to_le_bytes()),
        "non-finite frame scale",
    );
    expect_err(
        "md2",
        &patch(&d, frames, &3e38f32.to_le_bytes()),
        "non-finite position",
    );
    expect_err("md2", &[0xde; 300], "magic");
    expect_err("md2", b"IDP2", "header");
    // Garbage after a valid header.
    let mut g = d[..68].to_vec();
    g.extend(std::iter::repeat_n(0xa5u8, 200));
    assert_explained(&parse("md2", &g, "bad.x").unwrap_err(), "bad.x");
}

#[test]
fn malformed_ply() {
    let (m, quads) = small_mesh();
    let a = ply_ascii(&m, &quads);
    let le = ply_binary(&m, &quads, false);
    let be = ply_binary(&m, &quads, true);
    let e = expect_err("ply", a.replacen("ply", "plx", 1).as_bytes(), "magic");
    assert_eq!(e.position, Position::Line(1));
    expect_err("ply", &patch(&le, 0, b"PLY"), "magic");
    expect_err(
        "ply",
        a.replace("vertex 12", "vertex 5000000000").as_bytes(),
        "32-bit",
    );
    expect_err(
        "ply",
        a.replace("vertex 12", "vertex 2000000000").as_bytes(),
        "vertex 24: Expected",
    );
    let huge = String::from_utf8_lossy(&le).replace("face 12", "face 2147483647");
    expect_err("ply", huge.as_bytes(), "truncated");
    let huge = String::from_utf8_lossy(&be).replace("vertex 12", "vertex 99999999");
    expect_err("ply", huge.as_bytes(), "truncated");
    let e = expect_err(
        "ply",
        a.replace("\n4 0 3 4 1\n", "\n4 0 3 4 12\n").as_bytes(),
        "out of range",
    );
    assert!(matches!(e.position, Position::Line(_)), "{e}");
    expect_err(
        "ply",
        a.replace("\n4 0 3 4 1\n", "\n4 0 3 -4 1\n").as_bytes(),
        "out of range",
    );
    expect_err(
        "ply",
        a.replace("\n4 0 3 4 1\n", "\n2 0 3\n").as_bytes(),
        "has 2 vertices",
    );
    let e = expect_err(
        "ply",
        a.replacen("2.5 0.0 0.0 7", "nan 0.0 0.0 7", 1).as_bytes(),
        "vertex 0",
    );
    assert!(matches!(e.position, Position::Line(_)), "{e}");
    expect_err(
        "ply",
        a.replace("int vertex_indices", "float vertex_indices")
            .as_bytes(),
        "non-integer",
    );
    expect_err(
        "ply",
        a.replace("format ascii 1.0\n", "").as_bytes(),
        "format",
    );
    expect_err("ply", b"ply\nformat ascii 1.0\nend_header\n", "no 'vertex'");
    expect_err("ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement nothing 9999999999\nend_header\n", "no properties");
    // A NaN coordinate and an out-of-range index in the binary files, at the element's byte.
    let first_vertex = le.windows(11).position(|w| w == b"end_header\n").unwrap() + 11 + 9;
    let e = expect_err(
        "ply",
        &patch(&le, first_vertex + 4, &f32::NAN.to_le_bytes()),
        "non-finite",
    );
    assert_eq!(e.position, Position::Byte(first_vertex as u64));
    let first_face = be.windows(11).position(|w| w == b"end_header\n").unwrap() + 11 + 12 * 24;
    let e = expect_err(
        "ply",
        &patch(&be, first_face + 2, &99u32.to_be_bytes()),
        "index 99",
    );
    assert_eq!(e.position, Position::Byte(first_face as u64));
    expect_err("ply", &patch(&be, first_face, &1u16.to_be_bytes()), "");
    expect_err("ply", &[0xff; 64], "");
}

#[test]
fn malformed_obj_and_off() {
    let (m, quads) = small_mesh();
    let obj = obj_text(&m, &quads);
    let off = off_text(&m);
    let e = expect_err(
        "obj",
        obj.replacen("f 1 ", "f 99 ", 1).as_bytes(),
        "index 99 out of range",
    );
    assert!(matches!(e.position, Position::Line(_)));
    expect_err(
        "obj",
        obj.replacen("v 2.5", "v NaN", 1).as_bytes(),
        "non-finite",
    );
    expect_err(
        "obj",
        obj.replacen("v 2.5", "v 1e39", 1).as_bytes(),
        "non-finite",
    );
    expect_err(
        "obj",
        obj.replacen("v 2.5", "v x", 1).as_bytes(),
        "bad vertex",
    );
    let k = obj.find("f -").unwrap();
    let slash = k + obj[k..].find('/').unwrap();
    let below = format!("{}f -13{}", &obj[..k], &obj[slash..]);
    expect_err("obj", below.as_bytes(), "index -13 out of range");
    expect_err(
        "obj",
        obj.replacen("/1/1 ", "/2/1 ", 1).as_bytes(),
        "texture coordinate index 2",
    );
    expect_err("obj", b"v 1 2 3\n\xff\xfe\n", "UTF-8");
    expect_err(
        "off",
        off.replacen("OFF", "0FF", 1).as_bytes(),
        "expected 'OFF'",
    );
    expect_err(
        "off",
        off.replacen("12 24 0", "2000000000 24 0", 1).as_bytes(),
        "ends after",
    );
    expect_err(
        "off",
        off.replacen("\n3 0 3 4\n", "\n3 0 3 40\n", 1).as_bytes(),
        "out of range",
    );
    expect_err(
        "off",
        off.replacen("2.5 ", "nan ", 1).as_bytes(),
        "non-finite",
    );
    let dir = TmpDir::new("off");
    let p = dir.write("g.off", b"OFF\n1 0 0\n\xff 0 0\n");
    let e = load_off(&p).unwrap_err();
    assert_eq!(e.position, Position::Line(3), "{e}");
    let e = load_mesh(dir.0.join("missing.obj")).unwrap_err();
    assert!(e.reason.contains("cannot read"), "{e}");
}

#[test]
fn malformed_gltf() {
    let (m, _) = small_mesh();
    let build = |f: &dyn Fn(&mut Gltf) -> String| {
        let mut g = Gltf::default();
        let rest = f(&mut g);
        g.embedded(&rest)
    };
    let base = |g: &mut Gltf| {
        torus_gltf(g, &m, U16, true) + r#","nodes":[{"mesh":0}],"scenes":[{"nodes":[0]}]"#
    };
    let good = build(&base);
    assert!(parse("gltf", good.as_bytes(), "bad.x").is_ok());

    let e = expect_err(
        "gltf",
        b"{\"asset\":{\"version\":\"2.0\"},\n\"nodes\":[{]}",
        "JSON",
    );
    assert_eq!(e.position, Position::Line(2));
    expect_err("gltf", b"glTX\x02\0\0\0", "JSON");
    expect_err("gltf", &[0x9c; 40], "JSON");
    let e = expect_err(
        "gltf",
        good.replacen(r#""count":12"#, r#""count":2147483648"#, 1)
            .as_bytes(),
        "do not fit",
    );
    assert_eq!(e.position, Position::Json("accessors[0]".into()));
    // glTF allows accessors without a buffer view, but gltf-json insists on one unless sparse.
    let e = parse(
        "gltf",
        good.replacen(r#"{"bufferView":0,"#, r#"{"#, 1)
            .replacen(r#""count":12"#, r#""count":1099511627776"#, 1)
            .as_bytes(),
        "bad.x",
    )
    .unwrap_err();
    assert_explained(&e, "bad.x");
    assert!(
        matches!(&e.position, Position::Json(p) if p.starts_with("accessors[0]")),
        "{e}"
    );
    expect_err(
        "gltf",
        good.replacen(r#""byteOffset":0"#, r#""byteOffset":4000"#, 1)
            .as_bytes(),
        "runs past the end",
    );
    expect_err(
        "gltf",
        good.replacen(r#""POSITION":0"#, r#""POSITION":9"#, 1)
            .as_bytes(),
        "out of bounds",
    );
    expect_err(
        "gltf",
        good.replacen(
            r#""nodes":[{"mesh":0}]"#,
            r#""nodes":[{"mesh":0,"children":[1]},{"children":[0]}]"#,
            1,
        )
        .as_bytes(),
        "cycle",
    );
    expect_err(
        "gltf",
        good.replacen(
            r#""nodes":[{"mesh":0}]"#,
            r#""nodes":[{"mesh":0,"rotation":[0,0,0,0]}]"#,
            1,
        )
        .as_bytes(),
        "unit quaternion",
    );
    expect_err(
        "gltf",
        good.replacen("base64,", "base64,*", 1).as_bytes(),
        "base64",
    );
    expect_err(
        "gltf",
        good.replacen(
            r#""asset""#,
            r#""extensionsRequired":["KHR_draco_mesh_compression"],"asset""#,
            1,
        )
        .as_bytes(),
        "KHR_draco",
    );
    assert!(parse(
        "gltf",
        good.replacen(
            r#""asset""#,
            r#""extensionsRequired":["KHR_materials_unlit"],"asset""#,
            1
        )
        .as_bytes(),
        "x"
    )
    .is_ok());
    expect_err(
        "gltf",
        good.replacen("data:application", "http://example.com/", 1)
            .as_bytes(),
        "unsupported buffer URI",
    );

    // Out-of-range index and NaN position inside the buffer.
    let bad_index = build(&|g: &mut Gltf| {
        let mut tris = m.triangles.clone();
        tris[3][1] = 12;
        let pos = g.positions(&m.vertices, true);
        let idx = g.indices(&tris, U32);
        format!(
            r#""meshes":[{{"primitives":[{{"attributes":{{"POSITION":{pos}}},"indices":{idx}}}]}}],"nodes":[{{"mesh":0}}],"scenes":[{{"nodes":[0]}}]"#
        )
    });
    let e = expect_err("gltf", bad_index.as_bytes(), "index 12 out of range");
    assert_eq!(e.position, Position::Json("meshes[0].primitives[0]".into()));
    let nan = build(&|g: &mut Gltf| {
        let mut v = m.vertices.clone();
        v[5][2] = f32::NAN;
        let pos = g.positions(&v, false);
        format!(
            r#""meshes":[{{"primitives":[{{"attributes":{{"POSITION":{pos}}}}}]}}],"nodes":[{{"mesh":0}}],"scenes":[{{"nodes":[0]}}]"#
        )
    });
    expect_err("gltf", nan.as_bytes(), "non-finite value NaN at element 5");
    // A skin joint out of range and decreasing key times.
    let skinned = |joint: u8, times: [f32; 2]| {
        build(&|g: &mut Gltf| {
            let pos = g.positions(&[[0., 0., 0.], [1., 0., 0.], [0., 1., 0.]], true);
            let j = g.add(&[0, 0, 0, 0, joint, 0, 0, 0, 0, 0, 0, 0], U8, 3, "VEC4", "");
            let w = g.f32s(&[1., 0., 0., 0., 1., 0., 0., 0., 1., 0., 0., 0.], "VEC4");
            let t = g.f32s(&times, "SCALAR");
            let r = g.f32s(&[0., 0., 0., 1., 0., 0., 0., 1.], "VEC4");
            format!(
                r#""meshes":[{{"primitives":[{{"attributes":{{"POSITION":{pos},"JOINTS_0":{j},"WEIGHTS_0":{w}}}}}]}}],
                "skins":[{{"joints":[0,1]}}],"nodes":[{{"children":[1]}},{{}},{{"mesh":0,"skin":0}}],"scenes":[{{"nodes":[0,2]}}],
                "animations":[{{"samplers":[{{"input":{t},"output":{r}}}],"channels":[{{"sampler":0,"target":{{"node":1,"path":"rotation"}}}}]}}]"#
            )
        })
    };
    assert!(parse("gltf", skinned(1, [0.0, 1.0]).as_bytes(), "x").is_ok());
    expect_err("gltf", skinned(2, [0.0, 1.0]).as_bytes(), "uses joint 2");
    expect_err("gltf", skinned(1, [1.0, 0.5]).as_bytes(), "times decrease");
    expect_err(
        "gltf",
        skinned(1, [0.0, f32::INFINITY]).as_bytes(),
        "non-finite",
    );

    // GLB container damage, at byte positions.
    let mut g = Gltf::default();
    let rest = base(&mut g);
    let glb = g.glb(&rest);
    let e = expect_err("glb", &patch(&glb, 4, &1u32.to_le_bytes()), "version 1");
    assert_eq!(e.position, Position::Byte(4));
    expect_err(
        "glb",
        &patch(&glb, 8, &(glb.len() as u32 + 1).to_le_bytes()),
        "truncated",
    );
    expect_err(
        "glb",
        &patch(&glb, 12, &u32::MAX.to_le_bytes()),
        "runs past the end",
    );
    expect_err("glb", &patch(&glb, 16, b"BIN\0"), "not JSON");
    let json_len = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
    expect_err(
        "glb",
        &patch(&glb, 20 + json_len + 4, b"JSON"),
        "second JSON",
    );
    let no_bin = {
        let mut d = glb[..20 + json_len].to_vec();
        let n = d.len() as u32;
        d[8..12].copy_from_slice(&n.to_le_bytes());
        d
    };
    expect_err("glb", &no_bin, "no GLB BIN chunk");
    let dir = TmpDir::new("gltfbad");
    let p = dir.write(
        "x.gltf",
        build(&base)
            .replacen("data:application/octet-stream;base64,", "missing.bin?", 1)
            .as_bytes(),
    );
    let e = load_gltf(&p).unwrap_err();
    assert!(e.reason.contains("cannot read buffer file"), "{e}");
}

// ----- mutation proptest -----------------------------------------------------------------------

/// `PROPTEST_CASES` overrides the default, for longer local campaigns.
fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

#[derive(Clone, Debug)]
enum Mutation {
    Truncate(usize),
    Set(usize, u8),
    Insert(usize, Vec<u8>),
    Remove(usize, usize),
    /// An extreme 32-bit value (counts, offsets, lengths) at a 4-byte aligned position.
    Word(usize, u32),
    /// Replace an ASCII digit with another, for text formats' counts and indices.
    Digit(usize, u8),
    /// Replace a whole number written in text (a JSON count, offset or index, a header count)
    /// with an extreme one.
    Number(usize, &'static str),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let words = prop_oneof![
        Just(0u32),
        Just(1),
        Just(u32::MAX),
        Just(0x7fff_ffff),
        Just(0x8000_0000),
        Just(0x7fc0_0000), // NaN
        Just(0x7f80_0000), // infinity
        any::<u32>(),
    ];
    prop_oneof![
        any::<usize>().prop_map(Mutation::Truncate),
        (any::<usize>(), any::<u8>()).prop_map(|(a, b)| Mutation::Set(a, b)),
        (any::<usize>(), proptest::collection::vec(any::<u8>(), 1..8))
            .prop_map(|(a, b)| Mutation::Insert(a, b)),
        (any::<usize>(), 1usize..16).prop_map(|(a, n)| Mutation::Remove(a, n)),
        (any::<usize>(), words).prop_map(|(a, w)| Mutation::Word(a, w)),
        (any::<usize>(), b'0'..=b'9').prop_map(|(a, d)| Mutation::Digit(a, d)),
        (
            any::<usize>(),
            proptest::sample::select(vec![
                "0",
                "1",
                "-1",
                "3",
                "4294967295",
                "4294967296",
                "18446744073709551615",
                "99999999999999999999999",
                "1e308",
                "-1e-300",
                "2147483648",
            ])
        )
            .prop_map(|(a, n)| Mutation::Number(a, n)),
    ]
}

fn mutate(mut d: Vec<u8>, muts: &[Mutation]) -> Vec<u8> {
    for m in muts {
        let n = d.len().max(1);
        match m {
            Mutation::Truncate(k) => d.truncate(k % n),
            Mutation::Set(k, b) if !d.is_empty() => d[k % n] = *b,
            Mutation::Insert(k, b) => {
                let at = k % (d.len() + 1);
                d.splice(at..at, b.iter().copied());
            }
            Mutation::Remove(k, c) if !d.is_empty() => {
                let at = k % n;
                let end = (at + c).min(d.len());
                d.drain(at..end);
            }
            Mutation::Word(k, w) if d.len() >= 4 => {
                let at = (k % (d.len() - 3)) & !3;
                d[at..at + 4].copy_from_slice(&w.to_le_bytes());
            }
            Mutation::Digit(k, c) => {
                let digits: Vec<usize> = (0..d.len()).filter(|&i| d[i].is_ascii_digit()).collect();
                if !digits.is_empty() {
                    d[digits[k % digits.len()]] = *c;
                }
            }
            Mutation::Number(k, text) => {
                let mut runs = Vec::new();
                let mut i = 0;
                while i < d.len() {
                    if d[i].is_ascii_digit() {
                        let start = i;
                        while i < d.len() && d[i].is_ascii_digit() {
                            i += 1;
                        }
                        runs.push(start..i);
                    } else {
                        i += 1;
                    }
                }
                if !runs.is_empty() {
                    let r = runs[k % runs.len()].clone();
                    d.splice(r, text.bytes());
                }
            }
            _ => {}
        }
    }
    d
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(3000), ..ProptestConfig::default() })]

    #[test]
    fn mutated_files_never_panic(
        which in any::<usize>(),
        muts in proptest::collection::vec(mutation(), 1..5),
    ) {
        let samples = SAMPLES.with(|s| s.clone());
        let (ext, data) = &samples[which % samples.len()];
        let data = mutate(data.clone(), &muts);
        let name = format!("mutant.{ext}");
        match parse(ext, &data, &name) {
            Ok(m) => assert_sane(&m),
            Err(e) => assert_explained(&e, &name),
        }
    }
}

thread_local! {
    static SAMPLES: Vec<(&'static str, Vec<u8>)> = samples();
}

#[test]
fn mutated_real_md2_never_panics() {
    let faerie = std::fs::read(scene_path("faerie.md2")).unwrap();
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
        cases: cases(200),
        ..ProptestConfig::default()
    });
    runner
        .run(&proptest::collection::vec(mutation(), 1..4), |muts| {
            // Header-focused: mutations land in the first 200 bytes unless they truncate.
            let muts: Vec<Mutation> = muts
                .into_iter()
                .map(|m| match m {
                    Mutation::Set(k, b) => Mutation::Set(k % 200, b),
                    Mutation::Word(k, w) => Mutation::Word(k % 200, w),
                    m => m,
                })
                .collect();
            let d = mutate(faerie.clone(), &muts);
            match parse_md2(&d, "f.md2") {
                Ok(m) => assert_sane(&m.frame_mesh(m.frames.len() - 1)),
                Err(e) => assert_explained(&e, "f.md2"),
            }
            Ok(())
        })
        .unwrap();
}

#[test]
fn load_animation_dispatches_every_format() {
    let dir = TmpDir::new("dispatch");
    for (i, (ext, data)) in samples().into_iter().enumerate() {
        let p = dir.write(&format!("s{i}.{}", ext.to_uppercase()), &data);
        let a = load_animation(&p).unwrap_or_else(|e| panic!("{e}"));
        let m = load_mesh(&p).unwrap();
        assert_eq!(a.triangles, m.triangles, "{ext}");
        let mut v = Vec::new();
        a.vertices_at(0.0, &mut v);
        assert_close(&v, &m.vertices, 1e-6);
        if ext == "md2" {
            assert_eq!(a.duration(), 0.2);
        }
    }
    let p: &Path = &dir.0.join("x.fbx");
    assert!(load_animation(p)
        .unwrap_err()
        .reason
        .contains("unknown extension"));
}
