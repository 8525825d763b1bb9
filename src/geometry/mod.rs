//! Triangle meshes and the watertight ray-triangle test every engine shares.

mod mesh;
mod mesh_data;
pub mod shapes;
mod triangle;

pub use mesh::TriangleMesh;
pub use mesh_data::MeshData;
pub use triangle::{edge_error_bound, intersect_exact, intersect_triangle, ShearBound, TriHit};
pub(crate) use triangle::{EDGE_FLOOR, EDGE_SCALE, EDGE_SECOND_ORDER};
