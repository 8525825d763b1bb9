//! The scene: objects with their own structures, instances placing them with affine transforms,
//! and immutable frames committed from the edits (each with a top-level BVH over instances).

mod coherent;
mod editor;
mod filter;
mod frame;
mod frame_instance;
mod instance_list;
mod matrix_stack;
mod object;
mod trace;

pub use crate::accel::PacketStats;
pub use editor::{FrameStats, ObjectStats, Scene};
pub use filter::HitFilter;
pub use frame::{Frame, FrameSource};
pub use matrix_stack::MatrixStack;
pub use trace::Tracer;

// Frames are traced from any number of threads while the editing thread commits the next
// (`FrameSource`), and a scene moves to whichever thread edits it (the C API keeps it behind a
// mutex): checked here so that a field that breaks this fails the build, not a host.
const _: fn() = || {
    fn check<T: Send + Sync>() {}
    check::<Frame>();
    check::<FrameSource>();
    check::<Scene>();
};
