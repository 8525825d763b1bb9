//! Public value types of the safe API.

use crate::math::Vec3;

pub type ObjectId = u32;
pub type InstanceId = u32;

/// The id no object or instance ever has (`RTA_INVALID_ID`).
pub const INVALID_ID: u32 = u32::MAX;

/// Which acceleration structure an object uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AccelKind {
    /// Let rtanim choose (currently the BVH).
    Auto = 0,
    Bvh = 1,
    KdTree = 2,
    Grid = 3,
}

/// How an object will move, which decides how its structure is updated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Motion {
    /// Never changes after `end_object`; vertex updates are rejected.
    Static = 0,
    /// Vertices move with fixed connectivity: the structure is refitted.
    Deformable = 1,
    /// Vertices change arbitrarily: the structure is rebuilt on every update.
    Dynamic = 2,
}

/// How an object's acceleration structure is built (reference sections 6.1 and 6.4.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum BuildKind {
    /// The engine's default: binned SAH for the BVH.
    #[default]
    Default = 0,
    /// Full sweep SAH: the quality baseline, slowest to build.
    SweepSah = 1,
    /// Binned SAH: near-sweep quality at a fraction of the build time.
    BinnedSah = 2,
    /// BIH-style spatial median: O(N), lower quality.
    SpatialMedian = 3,
    /// Morton codes (LBVH): the fastest rebuild, for objects that change completely.
    Morton = 4,
    /// kd-tree: the exact SAH in O(N log N) with perfect splits (Wald and Havran 2006): the
    /// quality baseline.
    KdExactSah = 16,
    /// kd-tree: binned SAH with perfect splits (Popov et al. 2006), small nodes swept exactly:
    /// the fast rebuild, the kd-tree's default for moving objects.
    KdBinnedSah = 18,
    /// Uniform grid: each triangle goes into every cell its bounding box overlaps (Ize et al.
    /// 2006): the fastest rebuild, the grid's default for moving objects.
    GridBounds = 32,
    /// Uniform grid: each triangle goes only into the cells it overlaps (a triangle-box
    /// overlap test), fewer references per ray at a higher build cost.
    GridOverlap = 33,
}

/// Settings of a uniform grid object (`Scene::set_grid_options`); they apply at its next build.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridOptions {
    /// Cells per triangle (the grid's density, reference 7.1); 0 means the default.
    pub cells_per_triangle: f32,
    /// Skip empty blocks of cells in one step (macrocells, reference 7.3).
    pub macrocells: bool,
    /// Test a triangle in several cells once per ray (mailboxing, reference 7.3).
    pub mailbox: bool,
}

impl Default for GridOptions {
    fn default() -> Self {
        Self {
            cells_per_triangle: 0.0,
            macrocells: true,
            mailbox: true,
        }
    }
}

/// How an object's structure follows `update_vertices` (reference section 6.4.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum UpdateKind {
    /// From the motion: refit for deformable objects, rebuild for dynamic ones.
    #[default]
    Default = 0,
    /// Keep the topology, recompute the boxes.
    Refit = 1,
    /// Build from scratch with the object's builder.
    Rebuild = 2,
    /// Refit, and rebuild when the SAH cost has grown past a factor of its value at the last
    /// build (Lauterbach et al. 2006).
    RefitOrRebuild = 3,
    /// Refit every frame while a rebuild from a snapshot runs in the background; the new tree,
    /// refitted to the current vertices, is swapped in at a later frame (Ize et al. 2007).
    AsyncRebuild = 4,
}

impl AccelKind {
    /// The C API's name of the value, for messages.
    pub fn c_name(self) -> &'static str {
        match self {
            AccelKind::Auto => "RTA_ACCEL_AUTO",
            AccelKind::Bvh => "RTA_ACCEL_BVH",
            AccelKind::KdTree => "RTA_ACCEL_KDTREE",
            AccelKind::Grid => "RTA_ACCEL_GRID",
        }
    }
}

impl BuildKind {
    /// The C API's name of the value, for messages.
    pub fn c_name(self) -> &'static str {
        match self {
            BuildKind::Default => "RTA_BUILD_DEFAULT",
            BuildKind::SweepSah => "RTA_BUILD_SWEEP_SAH",
            BuildKind::BinnedSah => "RTA_BUILD_BINNED_SAH",
            BuildKind::SpatialMedian => "RTA_BUILD_SPATIAL_MEDIAN",
            BuildKind::Morton => "RTA_BUILD_MORTON",
            BuildKind::KdExactSah => "RTA_BUILD_KD_EXACT_SAH",
            BuildKind::KdBinnedSah => "RTA_BUILD_KD_BINNED_SAH",
            BuildKind::GridBounds => "RTA_BUILD_GRID_BOUNDS",
            BuildKind::GridOverlap => "RTA_BUILD_GRID_OVERLAP",
        }
    }
}

impl UpdateKind {
    /// The C API's name of the value, for messages.
    pub fn c_name(self) -> &'static str {
        match self {
            UpdateKind::Default => "RTA_UPDATE_DEFAULT",
            UpdateKind::Refit => "RTA_UPDATE_REFIT",
            UpdateKind::Rebuild => "RTA_UPDATE_REBUILD",
            UpdateKind::RefitOrRebuild => "RTA_UPDATE_REFIT_OR_REBUILD",
            UpdateKind::AsyncRebuild => "RTA_UPDATE_ASYNC_REBUILD",
        }
    }
}

/// Result of tracing one ray. A miss has `instance_id == INVALID_ID` and `t == inf`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance in units of the ray direction as given.
    pub t: f32,
    /// Barycentrics: the hit point is `(1 - u - v) v0 + u v1 + v v2`.
    pub u: f32,
    pub v: f32,
    /// Unit geometric normal in world space, oriented as `(v1 - v0) x (v2 - v0)`.
    pub normal: Vec3,
    /// Triangle index within its object, in push order.
    pub prim_id: u32,
    pub object_id: ObjectId,
    pub instance_id: InstanceId,
}

impl Hit {
    pub const MISS: Hit = Hit {
        t: f32::INFINITY,
        u: 0.0,
        v: 0.0,
        normal: Vec3::ZERO,
        prim_id: INVALID_ID,
        object_id: INVALID_ID,
        instance_id: INVALID_ID,
    };

    pub fn is_hit(&self) -> bool {
        self.instance_id != INVALID_ID
    }
}

/// Up to `PACKET_MAX` rays as structure of arrays, the layout of the C API's `RtaPacket`:
/// ray `i` is `org[0..3][i]`, `dir[0..3][i]`, `tnear[i]`, `tfar[i]`, for `i < count`. The
/// packet form that needs no conversion on the way in
/// ([`crate::Frame::intersect_packet_soa`]).
#[derive(Clone, Copy)]
#[repr(C, align(32))]
pub struct PacketRays {
    pub org: [[f32; crate::PACKET_MAX]; 3],
    pub dir: [[f32; crate::PACKET_MAX]; 3],
    pub tnear: [f32; crate::PACKET_MAX],
    pub tfar: [f32; crate::PACKET_MAX],
    pub count: usize,
}

/// Results for a [`PacketRays`], structure of arrays, as `RtaPacketHit`: entry `i` holds what
/// a [`Hit`] would (`normal[0..3][i]`); entries from `count` on are left as they were.
#[derive(Clone, Copy)]
#[repr(C, align(32))]
pub struct PacketHits {
    pub t: [f32; crate::PACKET_MAX],
    pub u: [f32; crate::PACKET_MAX],
    pub v: [f32; crate::PACKET_MAX],
    pub normal: [[f32; crate::PACKET_MAX]; 3],
    pub prim_id: [u32; crate::PACKET_MAX],
    pub object_id: [u32; crate::PACKET_MAX],
    pub instance_id: [u32; crate::PACKET_MAX],
}

impl PacketRays {
    /// An empty packet (`count = 0`), boxed: the value is 8 KB.
    pub fn new() -> Box<Self> {
        // SAFETY: numbers only, for which all-zero bits are valid.
        unsafe { Box::<Self>::new_zeroed().assume_init() }
    }

    /// Sets ray `i`.
    pub fn set(&mut self, i: usize, r: &crate::Ray) {
        for a in 0..3 {
            self.org[a][i] = r.org[a];
            self.dir[a][i] = r.dir[a];
        }
        self.tnear[i] = r.tnear;
        self.tfar[i] = r.tfar;
    }
}

impl PacketHits {
    /// Results for a packet, boxed (9 KB), all misses.
    pub fn new() -> Box<Self> {
        // SAFETY: numbers only, for which all-zero bits are valid.
        let mut h: Box<Self> = unsafe { Box::new_zeroed().assume_init() };
        h.t = [f32::INFINITY; crate::PACKET_MAX];
        h.prim_id = [INVALID_ID; crate::PACKET_MAX];
        h.object_id = [INVALID_ID; crate::PACKET_MAX];
        h.instance_id = [INVALID_ID; crate::PACKET_MAX];
        h
    }

    /// Result `i` as a [`Hit`].
    pub fn get(&self, i: usize) -> Hit {
        Hit {
            t: self.t[i],
            u: self.u[i],
            v: self.v[i],
            normal: Vec3::new(self.normal[0][i], self.normal[1][i], self.normal[2][i]),
            prim_id: self.prim_id[i],
            object_id: self.object_id[i],
            instance_id: self.instance_id[i],
        }
    }

    /// Sets result `i`.
    pub fn set(&mut self, i: usize, h: &Hit) {
        self.t[i] = h.t;
        self.u[i] = h.u;
        self.v[i] = h.v;
        for a in 0..3 {
            self.normal[a][i] = h.normal[a];
        }
        self.prim_id[i] = h.prim_id;
        self.object_id[i] = h.object_id;
        self.instance_id[i] = h.instance_id;
    }
}
