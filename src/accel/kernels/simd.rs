//! Small AVX2 helpers shared by the kernels and the packet traversals. Callers run with AVX2
//! enabled (`#[target_feature(enable = "avx2")]` on their entry point); these inline into them.

use std::arch::x86_64::*;

/// Eight floats, aligned for one AVX load.
#[derive(Clone, Copy)]
#[repr(C, align(32))]
pub(crate) struct L8(pub(crate) [f32; 8]);

/// Lanes `8 g..8 g + 8` of `x`, which must be 32-byte aligned (packet arrays are).
#[inline(always)]
pub(crate) unsafe fn lane8<const N: usize>(x: &[f32; N], g: usize) -> __m256 {
    debug_assert!(8 * g + 8 <= N);
    _mm256_load_ps(x.as_ptr().add(8 * g))
}

#[inline(always)]
pub(crate) unsafe fn ld(x: &L8) -> __m256 {
    _mm256_load_ps(x.0.as_ptr())
}

/// Smallest lane (no NaN among them).
#[inline(always)]
pub(crate) unsafe fn hmin(v: __m256) -> f32 {
    let m = _mm_min_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
    let m = _mm_min_ps(m, _mm_movehl_ps(m, m));
    _mm_cvtss_f32(_mm_min_ss(m, _mm_shuffle_ps::<1>(m, m)))
}

/// Largest lane (no NaN among them).
#[inline(always)]
pub(crate) unsafe fn hmax(v: __m256) -> f32 {
    let m = _mm_max_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
    let m = _mm_max_ps(m, _mm_movehl_ps(m, m));
    _mm_cvtss_f32(_mm_max_ss(m, _mm_shuffle_ps::<1>(m, m)))
}

/// An 8-bit lane mask as a vector mask.
#[inline(always)]
pub(crate) unsafe fn bits(m: u32) -> __m256 {
    let lanes = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    _mm256_castsi256_ps(_mm256_cmpeq_epi32(
        _mm256_and_si256(_mm256_set1_epi32(m as i32), lanes),
        lanes,
    ))
}
