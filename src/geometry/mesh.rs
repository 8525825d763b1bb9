use std::sync::Arc;

use crate::math::{Aabb, Vec3};

/// An indexed triangle mesh. Connectivity is shared (`Arc`) between the versions of a deforming
/// object, so a vertex update copies positions only.
#[derive(Clone, Debug)]
pub struct TriangleMesh {
    pub vertices: Vec<Vec3>,
    pub triangles: Arc<Vec<[u32; 3]>>,
}

impl TriangleMesh {
    /// Builds a mesh; indices must already be validated against `vertices`.
    pub fn new(vertices: Vec<Vec3>, triangles: Arc<Vec<[u32; 3]>>) -> Self {
        debug_assert!(triangles
            .iter()
            .flatten()
            .all(|&i| (i as usize) < vertices.len()));
        Self {
            vertices,
            triangles,
        }
    }

    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    #[inline]
    pub fn triangle(&self, prim: u32) -> [Vec3; 3] {
        let [a, b, c] = self.triangles[prim as usize];
        [
            self.vertices[a as usize],
            self.vertices[b as usize],
            self.vertices[c as usize],
        ]
    }

    #[inline]
    pub fn triangle_bounds(&self, prim: u32) -> Aabb {
        let [a, b, c] = self.triangle(prim);
        Aabb::new(a.min(b).min(c), a.max(b).max(c))
    }

    /// Unnormalized geometric normal `(v1 - v0) x (v2 - v0)` in object space.
    #[inline]
    pub fn geometric_normal(&self, prim: u32) -> Vec3 {
        let [a, b, c] = self.triangle(prim);
        (b - a).cross(c - a)
    }

    pub fn bounds(&self) -> Aabb {
        (0..self.len() as u32).fold(Aabb::EMPTY, |b, p| b.union(self.triangle_bounds(p)))
    }

    /// Bytes of heap memory held (vertices and connectivity).
    pub fn memory_bytes(&self) -> usize {
        self.vertices.capacity() * std::mem::size_of::<Vec3>()
            + self.triangles.len() * std::mem::size_of::<[u32; 3]>()
    }
}
