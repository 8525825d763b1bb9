/// A triangle mesh as plain arrays, what the loaders and the procedural shapes make and what
/// the C API takes: vertex positions, and triangles as indices into them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MeshData {
    pub vertices: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
}
