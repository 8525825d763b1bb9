//! Refitting (reference section 6.4.1): keep the topology, recompute every box bottom-up from
//! the moved vertices. Children always follow their parent in the node array, so one reverse
//! sweep sees children before parents.

use super::Bvh;
use crate::geometry::TriangleMesh;
use crate::math::Aabb;

impl Bvh {
    /// Refits to `mesh`, which must have the connectivity the tree was built for.
    pub fn refit(&mut self, mesh: &TriangleMesh) {
        if self.is_empty() {
            return;
        }
        for i in (0..self.nodes.len()).rev() {
            let n = self.nodes[i];
            let b = if n.is_leaf() {
                self.prims[n.offset as usize..(n.offset + n.count()) as usize]
                    .iter()
                    .fold(Aabb::EMPTY, |b, &p| b.union(mesh.triangle_bounds(p)))
            } else {
                let (l, r) = (
                    &self.nodes[n.offset as usize],
                    &self.nodes[n.offset as usize + 1],
                );
                l.bounds().union(r.bounds())
            };
            self.nodes[i].set_bounds(b);
        }
    }
}
