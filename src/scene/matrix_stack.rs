//! The OpenRT/OpenGL-style matrix stack that places new instances. Operations post-multiply
//! the current matrix (`current = current * op`), so the last call applies first to the
//! object's vertices, as in OpenGL.

use glam::{Affine3A, Vec3};

use crate::error::{Error, Result};
use crate::math::{validate_affine, AffineError};

/// Deep enough for any hierarchy; bounds memory against runaway pushes.
pub(crate) const MAX_STACK_DEPTH: usize = 1024;

#[derive(Clone, Debug)]
pub struct MatrixStack {
    current: Affine3A,
    saved: Vec<Affine3A>,
}

impl Default for MatrixStack {
    fn default() -> Self {
        Self {
            current: Affine3A::IDENTITY,
            saved: Vec::new(),
        }
    }
}

/// Checks a matrix for use as an instance transform, with a message naming `what`.
pub fn check_matrix(m: &Affine3A, what: &str) -> Result<()> {
    match validate_affine(m) {
        Ok(()) => Ok(()),
        Err(AffineError::NonFinite) => Err(Error::invalid_argument(format!(
            "{what} has a NaN or infinite entry"
        ))),
        Err(AffineError::Singular) => Err(Error::invalid_argument(format!(
            "{what} is singular (not invertible)"
        ))),
    }
}

impl MatrixStack {
    pub fn current(&self) -> Affine3A {
        self.current
    }

    pub fn depth(&self) -> usize {
        self.saved.len()
    }

    pub fn load_identity(&mut self) {
        self.current = Affine3A::IDENTITY;
    }

    pub fn load(&mut self, m: Affine3A) -> Result<()> {
        check_matrix(&m, "matrix")?;
        self.current = m;
        Ok(())
    }

    /// `current = current * m`; fails (changing nothing) if `m` or the product is unusable.
    pub fn mult(&mut self, m: Affine3A) -> Result<()> {
        check_matrix(&m, "matrix")?;
        let r = self.current * m;
        check_matrix(&r, "the resulting current matrix")?;
        self.current = r;
        Ok(())
    }

    pub fn translate(&mut self, t: Vec3) -> Result<()> {
        if !t.is_finite() {
            return Err(Error::invalid_argument(
                "translation has a NaN or infinite component",
            ));
        }
        self.mult(Affine3A::from_translation(t))
    }

    /// Rotation by `degrees` about `axis` (any length but zero), counter-clockwise looking down
    /// the axis, as glRotate.
    pub fn rotate(&mut self, degrees: f32, axis: Vec3) -> Result<()> {
        if !(degrees.is_finite() && axis.is_finite()) {
            return Err(Error::invalid_argument(
                "rotation angle or axis has a NaN or infinite component",
            ));
        }
        // Scale by the largest component first so that very long or very short axes neither
        // overflow nor underflow when squared.
        let big = axis.abs().max_element();
        if big == 0.0 {
            return Err(Error::invalid_argument("rotation axis has zero length"));
        }
        let axis = (axis / big).normalize();
        self.mult(Affine3A::from_axis_angle(axis, degrees.to_radians()))
    }

    pub fn scale(&mut self, s: Vec3) -> Result<()> {
        if !s.is_finite() {
            return Err(Error::invalid_argument(
                "scale has a NaN or infinite component",
            ));
        }
        if s.x == 0.0 || s.y == 0.0 || s.z == 0.0 {
            return Err(Error::invalid_argument(
                "scale by zero makes the matrix singular",
            ));
        }
        self.mult(Affine3A::from_scale(s))
    }

    pub fn push(&mut self) -> Result<()> {
        if self.saved.len() >= MAX_STACK_DEPTH {
            return Err(Error::invalid_operation(format!(
                "matrix stack overflow (depth limit {MAX_STACK_DEPTH})"
            )));
        }
        self.saved.push(self.current);
        Ok(())
    }

    pub fn pop(&mut self) -> Result<()> {
        match self.saved.pop() {
            Some(m) => {
                self.current = m;
                Ok(())
            }
            None => Err(Error::invalid_operation(
                "pop_matrix on an empty matrix stack",
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).abs().max_element() < 1e-5
    }

    #[test]
    fn operations_post_multiply_like_opengl() {
        let mut s = MatrixStack::default();
        s.translate(Vec3::new(10.0, 0.0, 0.0)).unwrap();
        s.rotate(90.0, Vec3::new(0.0, 0.0, 2.0)).unwrap();
        s.scale(Vec3::new(2.0, 1.0, 1.0)).unwrap();
        // Scale first, then rotate, then translate.
        let p = s.current().transform_point3(Vec3::new(1.0, 0.0, 0.0));
        assert!(close(p, Vec3::new(10.0, 2.0, 0.0)), "{p}");
    }

    #[test]
    fn push_pop_restores_and_underflow_fails() {
        let mut s = MatrixStack::default();
        s.translate(Vec3::ONE).unwrap();
        s.push().unwrap();
        s.scale(Vec3::splat(3.0)).unwrap();
        s.pop().unwrap();
        assert!(close(s.current().transform_point3(Vec3::ZERO), Vec3::ONE));
        assert!(close(s.current().transform_vector3(Vec3::X), Vec3::X));
        let before = s.current();
        assert_eq!(s.pop().unwrap_err().status, crate::Status::InvalidOperation);
        assert_eq!(s.current(), before);
        s.load_identity();
        assert_eq!(s.current(), Affine3A::IDENTITY);
    }

    #[test]
    fn bad_matrices_change_nothing() {
        let mut s = MatrixStack::default();
        s.translate(Vec3::new(1.0, 2.0, 3.0)).unwrap();
        let before = s.current();
        assert!(s.scale(Vec3::new(1.0, 0.0, 1.0)).is_err());
        assert!(s.rotate(30.0, Vec3::ZERO).is_err());
        assert!(s.rotate(f32::NAN, Vec3::X).is_err());
        assert!(s.translate(Vec3::new(f32::INFINITY, 0.0, 0.0)).is_err());
        assert!(s
            .load(Affine3A::from_scale(Vec3::new(1.0, 1.0, 0.0)))
            .is_err());
        assert_eq!(s.current(), before);
        // Each factor is fine but the product's inverse overflows: rejected, nothing changed.
        s.scale(Vec3::splat(1e-10)).unwrap();
        let before = s.current();
        assert!(s.scale(Vec3::splat(1e-10)).is_err());
        assert_eq!(s.current(), before);
    }

    #[test]
    fn depth_is_bounded() {
        let mut s = MatrixStack::default();
        for _ in 0..MAX_STACK_DEPTH {
            s.push().unwrap();
        }
        assert!(s.push().is_err());
        assert_eq!(s.depth(), MAX_STACK_DEPTH);
    }
}
