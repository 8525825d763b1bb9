//! Mesh file loaders (used by tests, examples and the demo; the engine itself takes arrays).

mod off;

pub use off::{load_off, parse_off, LoadError, MeshData};
