//! The engines an object can use, what each supports, and which one `AccelKind::Auto` means:
//! the one place the scene asks about engines, so adding one touches nothing else.

use super::bvh::Bvh;
use super::grid::Grid;
use super::kdtree::KdTree;
use super::{Accel, BuildCtx};
use crate::error::{Error, Result};
use crate::geometry::TriangleMesh;
use crate::types::{AccelKind, BuildKind, Motion, UpdateKind};

/// What one engine offers.
pub(crate) struct Engine {
    pub(crate) kind: AccelKind,
    /// The builders it supports besides `BuildKind::Default`, which means `default_build`.
    pub(crate) builds: &'static [BuildKind],
    /// What `BuildKind::Default` means for a static object, and for a moving one (which may
    /// be rebuilt every frame, so wants the fastest builder).
    pub(crate) default_build: BuildKind,
    pub(crate) moving_default_build: BuildKind,
    /// The updates it supports besides `UpdateKind::Default` (which follows the motion).
    pub(crate) updates: &'static [UpdateKind],
    /// What `UpdateKind::Default` means for a deformable object.
    pub(crate) deformable_update: UpdateKind,
    /// Whether it can build lazily (`BuildCtx::lazy`).
    pub(crate) lazy: bool,
    /// Whether its rebuilds can reuse an older version's memory (`Accel::rebuild_in_place`),
    /// so that an object keeps its previous version as a spare.
    pub(crate) rebuilds_in_place: bool,
    build: fn(&TriangleMesh, &BuildCtx) -> Result<Box<dyn Accel>>,
}

const BVH: Engine = Engine {
    kind: AccelKind::Bvh,
    builds: &[
        BuildKind::SweepSah,
        BuildKind::BinnedSah,
        BuildKind::SpatialMedian,
        BuildKind::Morton,
    ],
    default_build: BuildKind::BinnedSah,
    moving_default_build: BuildKind::BinnedSah,
    updates: &[
        UpdateKind::Refit,
        UpdateKind::Rebuild,
        UpdateKind::RefitOrRebuild,
        UpdateKind::AsyncRebuild,
    ],
    deformable_update: UpdateKind::Refit,
    lazy: false,
    rebuilds_in_place: false,
    build: |mesh, ctx| Ok(Box::new(Bvh::build(mesh, ctx)?)),
};

/// kd-trees have no refit (reference 5.1): a moving object is rebuilt whenever it changed.
const KD_TREE: Engine = Engine {
    kind: AccelKind::KdTree,
    builds: &[BuildKind::KdExactSah, BuildKind::KdBinnedSah],
    default_build: BuildKind::KdExactSah,
    moving_default_build: BuildKind::KdBinnedSah,
    updates: &[UpdateKind::Rebuild],
    deformable_update: UpdateKind::Rebuild,
    lazy: true,
    rebuilds_in_place: false,
    build: |mesh, ctx| Ok(Box::new(KdTree::build(mesh, ctx)?)),
};

/// Grids are rebuilt whenever they change (reference 7.1): no refit, and by default the
/// cheaper insertion by bounds for moving objects.
const GRID: Engine = Engine {
    kind: AccelKind::Grid,
    builds: &[BuildKind::GridBounds, BuildKind::GridOverlap],
    default_build: BuildKind::GridOverlap,
    moving_default_build: BuildKind::GridBounds,
    updates: &[UpdateKind::Rebuild],
    deformable_update: UpdateKind::Rebuild,
    lazy: false,
    rebuilds_in_place: true,
    build: |mesh, ctx| Ok(Box::new(Grid::build(mesh, ctx)?)),
};

/// The engine behind `kind`; `Auto` is the BVH until it chooses across engines.
pub(crate) fn engine(kind: AccelKind) -> Result<&'static Engine> {
    match kind {
        AccelKind::Auto | AccelKind::Bvh => Ok(&BVH),
        AccelKind::KdTree => Ok(&KD_TREE),
        AccelKind::Grid => Ok(&GRID),
    }
}

/// `names` as "A, B or C".
fn list<T: Copy>(items: &[T], name: impl Fn(T) -> &'static str) -> String {
    let names: Vec<&str> = items.iter().map(|&x| name(x)).collect();
    match names.split_last() {
        Some((last, [])) => last.to_string(),
        Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
        None => String::new(),
    }
}

impl Engine {
    /// Whether `build` is one of this engine's builders; the error names what it supports.
    pub(crate) fn check_build(&self, build: BuildKind) -> Result<()> {
        if build == BuildKind::Default || self.builds.contains(&build) {
            return Ok(());
        }
        Err(Error::invalid_argument(format!(
            "{} objects do not support {}; they support RTA_BUILD_DEFAULT, {}",
            self.kind.c_name(),
            build.c_name(),
            list(self.builds, BuildKind::c_name)
        )))
    }

    /// Whether an object of `motion` can follow updates with `update` on this engine. Static
    /// objects are never updated: only `UpdateKind::Default` is accepted for them.
    pub(crate) fn check_update(&self, motion: Motion, update: UpdateKind) -> Result<()> {
        if update == UpdateKind::Default {
            return Ok(());
        }
        if motion == Motion::Static {
            return Err(Error::invalid_argument(format!(
                "{} does not apply to a static object, which is never updated (create it with RTA_MOTION_DEFORMABLE or RTA_MOTION_DYNAMIC)",
                update.c_name()
            )));
        }
        if self.updates.contains(&update) {
            return Ok(());
        }
        Err(Error::invalid_argument(format!(
            "{} objects do not support {}; they support RTA_UPDATE_DEFAULT, {}",
            self.kind.c_name(),
            update.c_name(),
            list(self.updates, UpdateKind::c_name)
        )))
    }

    /// Whether grid options apply: only to grid objects.
    pub(crate) fn check_grid(&self) -> Result<()> {
        if self.kind == AccelKind::Grid {
            return Ok(());
        }
        Err(Error::invalid_argument(format!(
            "{} objects have no grid options; they are for RTA_ACCEL_GRID objects",
            self.kind.c_name()
        )))
    }

    /// Whether objects of this engine can be built lazily as asked; the error says which
    /// engines can.
    pub(crate) fn check_lazy(&self, lazy: bool) -> Result<()> {
        if !lazy || self.lazy {
            return Ok(());
        }
        Err(Error::invalid_argument(format!(
            "{} objects are always built eagerly; lazy builds are for RTA_ACCEL_KDTREE objects",
            self.kind.c_name()
        )))
    }

    /// The update `update` stands for on an object of `motion` (`Default` resolved).
    pub(crate) fn update_in_force(&self, motion: Motion, update: UpdateKind) -> UpdateKind {
        match (update, motion) {
            (UpdateKind::Default, Motion::Deformable) => self.deformable_update,
            (UpdateKind::Default, Motion::Dynamic) => UpdateKind::Rebuild,
            (u, _) => u,
        }
    }

    /// The builder `build` stands for on an object of `motion` (`Default` resolved).
    pub(crate) fn build_in_force(&self, motion: Motion, build: BuildKind) -> BuildKind {
        match (build, motion) {
            (BuildKind::Default, Motion::Static) => self.default_build,
            (BuildKind::Default, _) => self.moving_default_build,
            (b, _) => b,
        }
    }

    /// Builds this engine's structure over `mesh`; fails only with `OutOfMemory`.
    pub(crate) fn build(&self, mesh: &TriangleMesh, ctx: &BuildCtx) -> Result<Box<dyn Accel>> {
        (self.build)(mesh, ctx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An engine with one builder and one update, as the BVH but narrower.
    const NARROW: Engine = Engine {
        builds: &[BuildKind::Morton],
        default_build: BuildKind::Morton,
        updates: &[UpdateKind::Rebuild],
        ..BVH
    };

    #[test]
    fn settings_an_engine_lacks_are_refused_by_name() {
        assert!(NARROW.check_build(BuildKind::Default).is_ok());
        assert!(NARROW.check_build(BuildKind::Morton).is_ok());
        let e = NARROW.check_build(BuildKind::SweepSah).unwrap_err();
        assert_eq!(e.status, crate::error::Status::InvalidArgument);
        assert_eq!(
            e.message,
            "RTA_ACCEL_BVH objects do not support RTA_BUILD_SWEEP_SAH; they support \
             RTA_BUILD_DEFAULT, RTA_BUILD_MORTON"
        );
        assert!(NARROW
            .check_update(Motion::Dynamic, UpdateKind::Rebuild)
            .is_ok());
        let e = NARROW
            .check_update(Motion::Deformable, UpdateKind::Refit)
            .unwrap_err();
        assert!(
            e.message
                .ends_with("RTA_UPDATE_DEFAULT, RTA_UPDATE_REBUILD"),
            "{}",
            e.message
        );
        let e = NARROW
            .check_update(Motion::Static, UpdateKind::Rebuild)
            .unwrap_err();
        assert!(e.message.contains("static"), "{}", e.message);
        assert_eq!(
            BVH.build_in_force(Motion::Static, BuildKind::Default),
            BuildKind::BinnedSah
        );
        assert_eq!(
            KD_TREE.build_in_force(Motion::Dynamic, BuildKind::Default),
            BuildKind::KdBinnedSah
        );
        assert_eq!(
            BVH.update_in_force(Motion::Deformable, UpdateKind::Default),
            UpdateKind::Refit
        );
        assert_eq!(
            KD_TREE.update_in_force(Motion::Deformable, UpdateKind::Default),
            UpdateKind::Rebuild
        );
        let e = KD_TREE
            .check_update(Motion::Deformable, UpdateKind::Refit)
            .unwrap_err();
        assert_eq!(
            e.message,
            "RTA_ACCEL_KDTREE objects do not support RTA_UPDATE_REFIT; they support \
             RTA_UPDATE_DEFAULT, RTA_UPDATE_REBUILD"
        );
        assert_eq!(
            list(BVH.updates, UpdateKind::c_name).matches(", ").count(),
            2
        );
    }
}
