//! The top level of a frame: a binary BVH over the instances' world boxes, rebuilt at every
//! commit (cheap: one box per instance; reference section 7, two-level hierarchies), and
//! walked by single rays and packets, handing each leaf's instances to the caller.

use super::built::Built;
use super::node::Node;
use super::{build_binned, traverse};
use crate::accel::packet::PacketQuery;
use crate::accel::sah::SAH_INSTANCES;
use crate::error::Result;
use crate::math::{Aabb, RayPre};

/// A BVH whose primitives are instance slots.
#[derive(Clone, Debug)]
pub(crate) struct InstanceTree {
    nodes: Vec<Node>,
    /// Instance slots in leaf order.
    slots: Vec<u32>,
}

impl InstanceTree {
    /// The tree over no instance.
    pub(crate) fn empty() -> Self {
        let Built { nodes, prims } = Built::empty();
        Self {
            nodes,
            slots: prims,
        }
    }

    /// The tree over instances with world boxes `bounds` (slot `i` is `bounds[i]`); fails only
    /// with `OutOfMemory`. Runs on the current rayon pool.
    pub(crate) fn build(bounds: &[Aabb]) -> Result<Self> {
        let Built { nodes, prims } = build_binned::build(bounds, &SAH_INSTANCES)?;
        Ok(Self {
            nodes,
            slots: prims,
        })
    }

    /// Heap bytes of the nodes and the slot list.
    pub(crate) fn memory_bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<Node>() + self.slots.capacity() * 4
    }

    /// The root's box (empty for no instance).
    pub(crate) fn bounds(&self) -> Aabb {
        self.nodes[0].bounds()
    }

    fn leaf_slots(&self, first: u32, count: u32) -> &[u32] {
        &self.slots[first as usize..(first + count) as usize]
    }

    /// Visits the instances whose boxes the ray enters within `(tnear, tfar)`, nearest leaf
    /// first; `visit(slot, tfar)` lowers `tfar` when it finds a closer hit.
    #[inline]
    pub(crate) fn closest(
        &self,
        r: &RayPre,
        tnear: f32,
        tfar: &mut f32,
        mut visit: impl FnMut(usize, &mut f32),
    ) {
        traverse::closest(&self.nodes, r, tnear, tfar, |first, count, tfar| {
            for &slot in self.leaf_slots(first, count) {
                visit(slot as usize, tfar);
            }
        });
    }

    /// Whether `blocks(slot)` holds for an instance whose box the ray enters within
    /// `(tnear, tfar)`; stops at the first.
    #[inline]
    pub(crate) fn any(
        &self,
        r: &RayPre,
        tnear: f32,
        tfar: f32,
        mut blocks: impl FnMut(usize) -> bool,
    ) -> bool {
        traverse::any(&self.nodes, r, tnear, tfar, |first, count| {
            self.leaf_slots(first, count)
                .iter()
                .any(|&slot| blocks(slot as usize))
        })
    }

    /// Walks the packet's rays through the tree; at each leaf, `visit(q, slot, ray_first)`
    /// handles the rays from `ray_first` on (the first active one entering the leaf). With
    /// `any_hit`, the walk ends once no ray is left active.
    #[inline]
    pub(crate) fn packet(
        &self,
        q: &mut PacketQuery,
        any_hit: bool,
        mut visit: impl FnMut(&mut PacketQuery, u32, usize),
    ) {
        traverse::packet(&self.nodes, q, 0, any_hit, |q, first, count, rfirst| {
            for &slot in self.leaf_slots(first, count) {
                visit(q, slot, rfirst);
            }
        });
    }
}
