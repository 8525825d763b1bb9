//! Triangle meshes and the watertight ray-triangle test every engine shares.

mod mesh;
pub mod shapes;
mod triangle;

pub use mesh::TriangleMesh;
pub use triangle::{intersect_triangle, TriHit};
