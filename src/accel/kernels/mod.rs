//! Triangle kernels any engine can use: the SoA block of eight triangles its leaves (or cells)
//! store, the test of one ray against a block, and the test of a block against eight rays of
//! a packet. All are the watertight test of `geometry::triangle`, with the same operations in
//! the same order per lane, so every engine and every path agrees bit for bit.

#[cfg(target_arch = "x86_64")]
mod edge_bound;
#[cfg(target_arch = "x86_64")]
pub(crate) mod eight_rays;
pub(crate) mod one_ray;
#[cfg(target_arch = "x86_64")]
pub(crate) mod simd;
pub(crate) mod tri_block;

pub(crate) use tri_block::is_degenerate;
pub(crate) use tri_block::TriBlock;

/// Triangles per block, and rays per group of the eight-ray kernel: one AVX register of f32.
pub(crate) const LANES: usize = 8;
