//! The scene: objects with their own structures, instances placing them with affine transforms,
//! and immutable frames committed from the edits (each with a top-level BVH over instances).

mod editor;
mod frame;
mod matrix_stack;
mod object;

pub use editor::{ObjectStats, Scene};
pub use frame::{Frame, FrameSource};
pub use matrix_stack::MatrixStack;
pub use object::ObjectGeom;
