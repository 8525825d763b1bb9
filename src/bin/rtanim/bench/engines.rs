//! The configurations a scenario is run in: engine x builder x update strategy. A new engine is
//! one line of `ENGINES`; a combination the library does not support is found out when the
//! first object is made (begin_object / set_build / set_update return an error) and skipped.

use rtanim::{AccelKind, BuildKind, GridOptions, UpdateKind};

use super::options::{build_name, update_name, Options};
use super::scenario::MotionClass;

pub struct EngineSpec {
    pub name: &'static str,
    pub kind: AccelKind,
    pub builds: &'static [BuildKind],
    /// The update strategies to try on moving objects; `None`: all that suit the motion.
    pub updates: Option<&'static [UpdateKind]>,
    /// For grids: the traversal options (`None`: the library's defaults).
    pub grid: Option<GridOptions>,
}

/// A grid with macrocells and mailboxing on or off (the reference's 7.3 comparisons).
const fn grid_options(macrocells: bool, mailbox: bool) -> Option<GridOptions> {
    Some(GridOptions {
        cells_per_triangle: 0.0,
        macrocells,
        mailbox,
    })
}

use BuildKind::{
    BinnedSah, GridBounds, GridOverlap, KdBinnedSah, KdExactSah, Morton, SpatialMedian, SweepSah,
};

pub const ENGINES: &[EngineSpec] = &[
    EngineSpec {
        name: "bvh",
        kind: AccelKind::Bvh,
        builds: &[SweepSah, BinnedSah, SpatialMedian, Morton],
        updates: None,
        grid: None,
    },
    EngineSpec {
        name: "kdtree",
        kind: AccelKind::KdTree,
        builds: &[KdExactSah, KdBinnedSah],
        updates: None,
        grid: None,
    },
    EngineSpec {
        name: "grid",
        kind: AccelKind::Grid,
        builds: &[GridBounds, GridOverlap],
        updates: None,
        grid: None,
    },
    EngineSpec {
        name: "grid-nomacro",
        kind: AccelKind::Grid,
        builds: &[GridBounds],
        updates: None,
        grid: grid_options(false, true),
    },
    EngineSpec {
        name: "grid-nomail",
        kind: AccelKind::Grid,
        builds: &[GridBounds],
        updates: None,
        grid: grid_options(true, false),
    },
    // AUTO chooses its own structure and strategy: one configuration, all defaults.
    EngineSpec {
        name: "auto",
        kind: AccelKind::Auto,
        builds: &[BuildKind::Default],
        updates: Some(&[UpdateKind::Default]),
        grid: None,
    },
];

/// Strategies that make sense for the motion; `None` where no object's vertices move.
fn updates_for(m: MotionClass) -> &'static [Option<UpdateKind>] {
    match m {
        MotionClass::Rigid => &[None],
        MotionClass::Deformable => &[
            Some(UpdateKind::Refit),
            Some(UpdateKind::Rebuild),
            Some(UpdateKind::RefitOrRebuild),
            Some(UpdateKind::AsyncRebuild),
        ],
        MotionClass::Dynamic => &[Some(UpdateKind::Rebuild)],
    }
}

#[derive(Clone, Copy)]
pub struct Config {
    pub engine: &'static EngineSpec,
    pub build: BuildKind,
    /// Applied to every deformable or dynamic object; `None`: nothing moves its vertices.
    pub update: Option<UpdateKind>,
}

impl Config {
    pub fn build_label(&self) -> &'static str {
        build_name(self.build)
    }
    pub fn update_label(&self) -> &'static str {
        self.update.map_or("-", update_name)
    }
    pub fn label(&self) -> String {
        format!(
            "{}/{}/{}",
            self.engine.name,
            self.build_label(),
            self.update_label()
        )
    }
}

/// Every configuration for a scenario, in a fixed order. The reference the others are
/// compared with is the library's default path (bvh, binned SAH), run first (`run_order`).
pub fn configs(o: &Options, motion: MotionClass) -> Vec<Config> {
    let mut out = Vec::new();
    for e in ENGINES
        .iter()
        .filter(|e| o.engines.iter().any(|n| n == e.name))
    {
        for &build in e.builds {
            if o.builds.as_ref().is_some_and(|b| !b.contains(&build)) {
                continue;
            }
            let ups: Vec<Option<UpdateKind>> = match (e.updates, motion) {
                (_, MotionClass::Rigid) => vec![None],
                (Some(u), _) => u.iter().copied().map(Some).collect(),
                (None, m) => updates_for(m).to_vec(),
            };
            for update in ups {
                if let (Some(f), Some(u)) = (&o.updates, update) {
                    if !f.contains(&u) {
                        continue;
                    }
                }
                out.push(Config {
                    engine: e,
                    build,
                    update,
                });
            }
        }
    }
    out
}

/// The configurations in the order to run them: the reference (bvh with the default builder,
/// binned SAH) first, then the others in order; each with its position in `cfgs`.
pub fn run_order(cfgs: &[Config]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..cfgs.len()).collect();
    if let Some(r) = cfgs
        .iter()
        .position(|c| c.engine.kind == AccelKind::Bvh && c.build == BinnedSah)
    {
        idx.remove(r);
        idx.insert(0, r);
    }
    idx
}
