use crate::accel::bvh::Bvh;
use crate::accel::{Accel, BuildCtx};
use crate::error::{Error, Result};
use crate::geometry::TriangleMesh;
use crate::types::{AccelKind, Motion};

/// One version of an object's geometry with its acceleration structure. Immutable: frames
/// share it through `Arc`, and an update makes a new version.
pub struct ObjectGeom {
    pub mesh: TriangleMesh,
    pub accel: Box<dyn Accel>,
}

/// Whether an engine exists for `kind`; checked when an object is begun so the error comes early.
pub fn check_supported(kind: AccelKind) -> Result<()> {
    match kind {
        AccelKind::Auto | AccelKind::Bvh => Ok(()),
        AccelKind::KdTree => Err(Error::invalid_argument(
            "RTA_ACCEL_KDTREE is not available in this version",
        )),
        AccelKind::Grid => Err(Error::invalid_argument(
            "RTA_ACCEL_GRID is not available in this version",
        )),
    }
}

impl ObjectGeom {
    /// Builds the structure of `kind` over `mesh`.
    pub fn build(kind: AccelKind, mesh: TriangleMesh, ctx: &BuildCtx) -> Result<Self> {
        check_supported(kind)?;
        let accel: Box<dyn Accel> = Box::new(Bvh::build(&mesh, ctx));
        Ok(Self { mesh, accel })
    }

    /// The next version after the vertices moved: refit for deformable motion, rebuild for
    /// dynamic (incoherent) motion, where a refitted tree would degrade without bound.
    pub fn with_vertices(
        &self,
        kind: AccelKind,
        motion: Motion,
        mesh: TriangleMesh,
        ctx: &BuildCtx,
    ) -> Result<Self> {
        match motion {
            Motion::Deformable => {
                let accel = self.accel.updated(&mesh, ctx);
                Ok(Self { mesh, accel })
            }
            Motion::Dynamic => Self::build(kind, mesh, ctx),
            Motion::Static => Err(Error::invalid_operation("static objects cannot be updated")),
        }
    }
}
