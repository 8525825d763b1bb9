//! The BVH engine: a binary BVH built with one of four builders (sweep SAH, binned SAH,
//! spatial median, Morton), refitted for deformations.

mod build_binned;
mod build_median;
mod build_morton;
mod build_sweep;
mod node;
mod radix;
mod refit;
mod topdown;
pub mod traverse;

#[cfg(test)]
use build_binned::MAX_LEAF;
pub use build_binned::{build, Built};

use crate::types::BuildKind;

/// Builds a BVH over primitive bounds with the chosen builder (`Default` is binned SAH). Runs
/// on the current rayon pool.
pub fn build_with(kind: BuildKind, prim_bounds: &[Aabb]) -> Built {
    match kind {
        BuildKind::Default | BuildKind::BinnedSah => build_binned::build(prim_bounds),
        BuildKind::SweepSah => build_sweep::build(prim_bounds),
        BuildKind::SpatialMedian => build_median::build(prim_bounds),
        BuildKind::Morton => build_morton::build(prim_bounds),
    }
}
pub use node::Node;

use super::{Accel, BuildCtx, ObjHit, PacketQuery, SAH};
use crate::geometry::{intersect_triangle, TriangleMesh};
use crate::math::{Aabb, RayPre};

/// A BVH over the triangles of one mesh.
#[derive(Clone, Debug)]
pub struct Bvh {
    pub nodes: Vec<Node>,
    /// Triangle indices in leaf order; leaves reference ranges of this array.
    pub prims: Vec<u32>,
}

impl Bvh {
    pub fn from_built(b: Built) -> Self {
        Self {
            nodes: b.nodes,
            prims: b.prims,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.prims.is_empty()
    }

    /// SAH cost of the tree under the shared model (sum over nodes of area relative to the
    /// root times node cost).
    pub fn sah_cost(&self) -> f32 {
        let root = self.nodes[0].bounds().area();
        if self.is_empty() || root <= 0.0 {
            return 0.0;
        }
        self.nodes
            .iter()
            .map(|n| {
                let a = n.bounds().area() / root;
                if n.is_leaf() {
                    SAH.leaf(a, n.count() as usize)
                } else {
                    SAH.inner(a)
                }
            })
            .sum()
    }

    /// Depth of the deepest leaf (root = 1).
    pub fn depth(&self) -> usize {
        fn rec(nodes: &[Node], i: usize) -> usize {
            let n = &nodes[i];
            if n.is_leaf() {
                1
            } else {
                1 + rec(nodes, n.offset as usize).max(rec(nodes, n.offset as usize + 1))
            }
        }
        rec(&self.nodes, 0)
    }
}

impl Accel for Bvh {
    fn build(mesh: &TriangleMesh, ctx: &BuildCtx) -> Self {
        ctx.pool.install(|| {
            let bounds: Vec<Aabb> = (0..mesh.len() as u32)
                .map(|p| mesh.triangle_bounds(p))
                .collect();
            Self::from_built(build_with(ctx.build, &bounds))
        })
    }

    fn updated(&self, mesh: &TriangleMesh, ctx: &BuildCtx) -> Box<dyn Accel> {
        let mut b = self.clone();
        ctx.pool.install(|| b.refit(mesh));
        Box::new(b)
    }

    fn bounds(&self) -> Aabb {
        if self.is_empty() {
            Aabb::EMPTY
        } else {
            self.nodes[0].bounds()
        }
    }

    fn intersect(&self, mesh: &TriangleMesh, ray: &RayPre, tnear: f32, hit: &mut ObjHit) -> bool {
        if self.is_empty() {
            return false;
        }
        let mut found = false;
        let mut best = *hit;
        traverse::closest(
            &self.nodes,
            ray,
            tnear,
            &mut best.t,
            |first, count, tfar| {
                for &p in &self.prims[first as usize..(first + count) as usize] {
                    let [a, b, c] = mesh.triangle(p);
                    if let Some(h) = intersect_triangle(ray, a, b, c, tnear, *tfar) {
                        *tfar = h.t;
                        best.u = h.u;
                        best.v = h.v;
                        best.prim = p;
                        found = true;
                    }
                }
            },
        );
        if found {
            *hit = best;
        }
        found
    }

    fn occluded(&self, mesh: &TriangleMesh, ray: &RayPre, tnear: f32, tfar: f32) -> bool {
        if self.is_empty() {
            return false;
        }
        traverse::any(&self.nodes, ray, tnear, tfar, |first, count| {
            self.prims[first as usize..(first + count) as usize]
                .iter()
                .any(|&p| {
                    let [a, b, c] = mesh.triangle(p);
                    intersect_triangle(ray, a, b, c, tnear, tfar).is_some()
                })
        })
    }

    fn intersect_packet(&self, mesh: &TriangleMesh, q: &mut PacketQuery, first: usize) {
        if self.is_empty() {
            return;
        }
        traverse::packet(&self.nodes, q, first, false, |q, pfirst, pcount, rfirst| {
            for &p in &self.prims[pfirst as usize..(pfirst + pcount) as usize] {
                let [a, b, c] = mesh.triangle(p);
                for i in rfirst..q.len {
                    if !q.active(i) {
                        continue;
                    }
                    if let Some(h) = intersect_triangle(&q.rays[i], a, b, c, q.tnear[i], q.t[i]) {
                        q.record(i, h.t, h.u, h.v, p);
                    }
                }
            }
        });
    }

    fn occluded_packet(&self, mesh: &TriangleMesh, q: &mut PacketQuery, first: usize) {
        if self.is_empty() {
            return;
        }
        traverse::packet(&self.nodes, q, first, true, |q, pfirst, pcount, rfirst| {
            for &p in &self.prims[pfirst as usize..(pfirst + pcount) as usize] {
                let [a, b, c] = mesh.triangle(p);
                for i in rfirst..q.len {
                    if q.active(i)
                        && intersect_triangle(&q.rays[i], a, b, c, q.tnear[i], q.t[i]).is_some()
                    {
                        q.record(i, f32::NEG_INFINITY, 0.0, 0.0, p);
                    }
                }
            }
        });
    }

    fn sah_cost(&self) -> f32 {
        Bvh::sah_cost(self)
    }

    fn memory_bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<Node>() + self.prims.capacity() * 4
    }
}

#[cfg(test)]
mod tests;
