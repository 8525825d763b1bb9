//! 3x4 row-major matrices (the C API's layout) to and from glam's column-major affine.

use glam::{Affine3A, Mat3A, Vec3A};

/// Builds an affine transform from 12 floats, row-major: `m[0..4]` is the first row and the
/// translation is in `m[3], m[7], m[11]`.
pub fn affine_from_rows(m: &[f32; 12]) -> Affine3A {
    Affine3A {
        matrix3: Mat3A::from_cols(
            Vec3A::new(m[0], m[4], m[8]),
            Vec3A::new(m[1], m[5], m[9]),
            Vec3A::new(m[2], m[6], m[10]),
        ),
        translation: Vec3A::new(m[3], m[7], m[11]),
    }
}

/// Inverse of [`affine_from_rows`].
pub fn affine_to_rows(a: &Affine3A) -> [f32; 12] {
    let (x, y, z, t) = (
        a.matrix3.x_axis,
        a.matrix3.y_axis,
        a.matrix3.z_axis,
        a.translation,
    );
    [x.x, y.x, z.x, t.x, x.y, y.y, z.y, t.y, x.z, y.z, z.z, t.z]
}

/// Why a matrix cannot place an instance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AffineError {
    NonFinite,
    Singular,
}

/// Checks that a transform is usable for instancing: finite entries, and a linear part that is
/// invertible in single precision. Singularity is judged relative to scale (the determinant over
/// the product of the column lengths, which Hadamard's inequality bounds by 1), so a uniformly
/// tiny but well-shaped scale is accepted while a flattened one is not.
pub fn validate_affine(a: &Affine3A) -> Result<(), AffineError> {
    let m = &a.matrix3;
    if !(m.is_finite() && a.translation.is_finite()) {
        return Err(AffineError::NonFinite);
    }
    let det = m.determinant() as f64;
    let norms = m.x_axis.length() as f64 * m.y_axis.length() as f64 * m.z_axis.length() as f64;
    if !(det.is_finite() && norms.is_finite()) || norms == 0.0 || (det / norms).abs() < 1e-6 {
        return Err(AffineError::Singular);
    }
    let inv = a.inverse();
    if !(inv.matrix3.is_finite() && inv.translation.is_finite()) {
        return Err(AffineError::Singular);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn rows_round_trip_and_translation_layout() {
        let m = [
            1.0, 2.0, 3.0, 10.0, 4.0, 5.0, 6.0, 20.0, 7.0, 8.0, 10.0, 30.0,
        ];
        let a = affine_from_rows(&m);
        assert_eq!(affine_to_rows(&a), m);
        assert_eq!(a.transform_point3(Vec3::ZERO), Vec3::new(10.0, 20.0, 30.0));
        // First row dotted with (1,0,0) plus translation.
        assert_eq!(a.transform_point3(Vec3::X), Vec3::new(11.0, 24.0, 37.0));
    }

    #[test]
    fn validation() {
        assert!(validate_affine(&Affine3A::IDENTITY).is_ok());
        assert!(validate_affine(&Affine3A::from_scale(Vec3::splat(1e-6))).is_ok());
        assert_eq!(
            validate_affine(&Affine3A::from_scale(Vec3::new(1.0, 0.0, 1.0))),
            Err(AffineError::Singular)
        );
        let mut m = [0.0; 12];
        m[0] = 1.0;
        m[5] = 1.0;
        m[10] = f32::NAN;
        assert_eq!(
            validate_affine(&affine_from_rows(&m)),
            Err(AffineError::NonFinite)
        );
        // Two equal rows: rank 2.
        let m = [1.0, 2.0, 3.0, 0.0, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        assert_eq!(
            validate_affine(&affine_from_rows(&m)),
            Err(AffineError::Singular)
        );
    }
}
