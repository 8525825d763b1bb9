//! Building a lazy cell's subtree when a ray first reaches it (reference 5.2): the builders
//! and the layout run on the tracing thread, and the counts of what is built grow.

use super::tree::{Plan, Ref};
use super::{build_binned, build_exact, layout, KdTree};
use crate::error::Result;
use crate::geometry::TriangleMesh;
use crate::math::Aabb;
use crate::types::BuildKind;

impl KdTree {
    /// The subtree of lazy cell `i`, built now if no ray reached the cell before.
    #[cold]
    pub(super) fn cell_tree(&self, i: usize, mesh: &TriangleMesh) -> Option<&KdTree> {
        self.lazy[i].tree_or(|refs, cell| {
            let t = build_cell(refs, cell, mesh, self.cell_build).ok()?;
            self.progress.add(t.nodes.len(), t.references);
            Some(t)
        })
    }

    /// Nodes and triangle references built so far (all of them for an eager build).
    pub(super) fn progress(&self) -> (u64, u64) {
        self.progress.get()
    }
}

/// A cell's subtree, on the calling (tracing) thread, without rayon: that thread may belong
/// to no pool, and builds never use rayon's global one.
fn build_cell(refs: &[Ref], cell: Aabb, mesh: &TriangleMesh, build: BuildKind) -> Result<KdTree> {
    let tree = match build {
        BuildKind::KdExactSah => build_exact::build(mesh, refs, cell, false)?,
        _ => {
            let plan = Plan {
                lazy_max: 0,
                clip: true,
                parallel: false,
            };
            build_binned::build(mesh, refs.to_vec(), cell, plan)?
        }
    };
    layout::lay_out(tree, cell, mesh, build)
}
