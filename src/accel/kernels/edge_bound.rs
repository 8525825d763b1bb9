//! Which lanes of an 8-wide watertight triangle test single precision cannot vouch for: the
//! bound of `geometry::edge_error_bound`, vectorized, shared by the one-ray and eight-ray
//! kernels so that both decide the same lanes bit for bit.

/// Lanes whose edge functions `e` may have the wrong sign in single precision
/// (`geometry::edge_error_bound`, the same operations in the same order), from the
/// sheared `(x, y)` and translated `z` of the three vertices and the ray's two constants
/// (`geometry::ShearBound`, broadcast or per lane); NaN lanes too. A macro, so that the
/// intrinsics inline into the AVX2 caller.
macro_rules! uncertain_avx2 {
    ([$ax:expr, $ay:expr, $bx:expr, $by:expr, $cx:expr, $cy:expr], [$az:expr, $bz:expr, $cz:expr], [$u:expr, $v:expr, $w:expr], $first:expr, $second:expr) => {{
        let sign = _mm256_set1_ps(-0.0);
        let s = _mm256_add_ps(
            _mm256_add_ps(
                _mm256_add_ps(_mm256_andnot_ps(sign, $ax), _mm256_andnot_ps(sign, $ay)),
                _mm256_add_ps(_mm256_andnot_ps(sign, $bx), _mm256_andnot_ps(sign, $by)),
            ),
            _mm256_add_ps(_mm256_andnot_ps(sign, $cx), _mm256_andnot_ps(sign, $cy)),
        );
        let zs = _mm256_add_ps(
            _mm256_add_ps(_mm256_andnot_ps(sign, $az), _mm256_andnot_ps(sign, $bz)),
            _mm256_andnot_ps(sign, $cz),
        );
        let bound = _mm256_add_ps(
            _mm256_mul_ps(
                _mm256_mul_ps(
                    _mm256_add_ps(s, _mm256_mul_ps(zs, $first)),
                    _mm256_add_ps(s, _mm256_mul_ps(zs, $second)),
                ),
                _mm256_set1_ps($crate::geometry::EDGE_SCALE),
            ),
            _mm256_set1_ps($crate::geometry::EDGE_FLOOR),
        );
        let sure_u = _mm256_cmp_ps::<_CMP_GT_OQ>(_mm256_andnot_ps(sign, $u), bound);
        let sure_v = _mm256_cmp_ps::<_CMP_GT_OQ>(_mm256_andnot_ps(sign, $v), bound);
        let sure_w = _mm256_cmp_ps::<_CMP_GT_OQ>(_mm256_andnot_ps(sign, $w), bound);
        _mm256_xor_ps(
            _mm256_and_ps(_mm256_and_ps(sure_u, sure_v), sure_w),
            _mm256_castsi256_ps(_mm256_set1_epi32(-1)),
        )
    }};
}
pub(crate) use uncertain_avx2;

/// Of `rejected` (lanes inside a triangle, certain, and not accepted), those whose determinant
/// (`det_ok` is false) or distance numerator `num` lies beyond single precision: they take the
/// exact test, as in the scalar test. An overflowing lane is never accepted (its distance is
/// not finite), so only rejected lanes need the check.
#[inline(always)]
pub(crate) unsafe fn beyond_range(
    rejected: u32,
    det_ok: std::arch::x86_64::__m256,
    num: std::arch::x86_64::__m256,
) -> u32 {
    use std::arch::x86_64::*;
    if rejected == 0 {
        return 0;
    }
    let finite = _mm256_and_ps(
        det_ok,
        _mm256_cmp_ps::<_CMP_LT_OQ>(
            _mm256_andnot_ps(_mm256_set1_ps(-0.0), num),
            _mm256_set1_ps(f32::INFINITY),
        ),
    );
    rejected & !(_mm256_movemask_ps(finite) as u32)
}
