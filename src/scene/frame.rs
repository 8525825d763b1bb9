//! A committed frame: an immutable snapshot of the instances with a top-level BVH over their
//! world bounds. Rays are transformed into each instance's object space; geometry never is.
//! Frames are shared through `Arc`, so tracing a frame never waits for the next commit.

use std::cell::RefCell;
use std::sync::Arc;

use arc_swap::ArcSwap;
use glam::{Affine3A, Mat3A, Vec3};

use super::object::ObjectGeom;
use crate::accel::{
    InstanceTree, ObjHit, PacketCounters, PacketQuery, PooledPacket, NO_PRIM, PACKET_MAX,
};
use crate::error::{try_vec, Error, Result};
use crate::math::{Aabb, Ray, RayPre};
use crate::types::{Hit, InstanceId, ObjectId, PacketHits, PacketRays};

/// One instance as the frame sees it.
pub(crate) struct FrameInstance {
    pub geom: Arc<ObjectGeom>,
    pub object_id: ObjectId,
    pub instance_id: InstanceId,
    pub to_world: Affine3A,
    pub to_object: Affine3A,
    /// Maps object-space normals to the normal of the world-space triangle: the inverse
    /// transpose, negated for mirroring transforms so that the orientation stays
    /// `(w1 - w0) x (w2 - w0)` of the transformed vertices.
    pub normal_to_world: Mat3A,
    /// The transform is the identity: rays enter the object unchanged (no transform and no
    /// second precomputation, in single rays and packets alike).
    pub identity: bool,
}

impl FrameInstance {
    pub fn new(
        geom: Arc<ObjectGeom>,
        object_id: ObjectId,
        instance_id: InstanceId,
        to_world: Affine3A,
    ) -> Self {
        let to_object = to_world.inverse();
        let mirror = to_world.matrix3.determinant().signum();
        Self {
            geom,
            object_id,
            instance_id,
            to_world,
            to_object,
            normal_to_world: to_object.matrix3.transpose() * mirror,
            identity: to_world == Affine3A::IDENTITY,
        }
    }

    /// The ray precomputed in object space (`pre` is its world-space precomputation, which
    /// identity instances reuse). `None` when the transform overflows single precision (a
    /// huge origin through a huge matrix gives infinities, or NaN from their difference): the
    /// instance cannot be met by that ray in single precision.
    #[inline]
    fn object_ray(&self, ray: &Ray, pre: &RayPre) -> Option<RayPre> {
        if self.identity {
            Some(*pre)
        } else {
            let o = ray.transformed(&self.to_object);
            o.is_traceable().then(|| RayPre::new(o.org, o.dir))
        }
    }

    /// World box of the instance, padded by a few ulps of its coordinates: the transformed
    /// corners are rounded, and a box tighter than the object-space test would cull rays that
    /// graze the instance at its corners.
    fn world_bounds(&self) -> Aabb {
        let b = self.geom.accel.bounds().transformed(&self.to_world);
        let pad = b.min.abs().max(b.max.abs()) * (8.0 * f32::EPSILON);
        Aabb::new(b.min - pad, b.max + pad)
    }
}

pub struct Frame {
    number: u64,
    instances: Vec<FrameInstance>,
    /// BVH over `instances` (its primitive indices are instance slots).
    top: InstanceTree,
    /// Where packet traversals' statistics go, when the scene asked for them.
    packet_stats: Option<Arc<PacketCounters>>,
}

impl Frame {
    /// The frame before any commit: empty, every ray misses.
    pub fn empty() -> Self {
        Self {
            number: 0,
            instances: Vec::new(),
            top: InstanceTree::empty(),
            packet_stats: None,
        }
    }

    /// Builds the top level over `instances` (those of empty objects are left out); fails only
    /// with `OutOfMemory`. Runs on the current rayon pool.
    pub(crate) fn new(
        number: u64,
        mut instances: Vec<FrameInstance>,
        packet_stats: Option<Arc<PacketCounters>>,
    ) -> Result<Self> {
        instances.retain(|i| !i.geom.accel.bounds().is_empty());
        let mut bounds: Vec<Aabb> = try_vec(instances.len())?;
        bounds.extend(instances.iter().map(FrameInstance::world_bounds));
        Ok(Self {
            number,
            instances,
            top: InstanceTree::build(&bounds)?,
            packet_stats,
        })
    }

    /// Commit counter: 0 for the initial empty frame, then 1, 2, ... per `end_frame`.
    pub fn number(&self) -> u64 {
        self.number
    }

    /// Number of visible instances.
    pub fn instance_count(&self) -> usize {
        self.instances.len()
    }

    /// World bounds of everything visible.
    pub fn bounds(&self) -> Aabb {
        if self.instances.is_empty() {
            Aabb::EMPTY
        } else {
            self.top.bounds()
        }
    }

    fn make_hit(&self, inst: usize, h: &ObjHit) -> Hit {
        let fi = &self.instances[inst];
        let tri = fi.geom.mesh.triangle(h.prim);
        // Single precision where it is accurate (a well-shaped triangle of ordinary size),
        // double precision otherwise: the cross product of huge (1e20) or tiny (1e-25) edges
        // overflows or underflows in single precision, and slivers cancel.
        let (e1, e2) = (tri[1] - tri[0], tri[2] - tri[0]);
        let n = e1.cross(e2);
        let (l2, s2) = (
            n.length_squared(),
            e1.length_squared() * e2.length_squared(),
        );
        let n_obj = if l2.is_finite() && s2.is_finite() && l2 > 1e-30 && l2 > 1e-6 * s2 {
            n / l2.sqrt()
        } else {
            let [a, b, c] = tri.map(|p| p.as_dvec3());
            (b - a).cross(c - a).normalize_or_zero().as_vec3()
        };
        let normal = if fi.identity {
            n_obj
        } else {
            let w = fi.normal_to_world * n_obj;
            let l2 = w.length_squared();
            if l2.is_finite() && l2 > 1e-30 {
                w / l2.sqrt()
            } else {
                // A strongly uneven (accepted) scale makes the squared length of the
                // transformed normal overflow single precision.
                let m = glam::Mat3::from(fi.normal_to_world).as_dmat3();
                (m * n_obj.as_dvec3()).normalize_or_zero().as_vec3()
            }
        };
        Hit {
            t: h.t,
            u: h.u,
            v: h.v,
            normal,
            prim_id: h.prim,
            object_id: fi.object_id,
            instance_id: fi.instance_id,
        }
    }

    /// Closest hit of one ray.
    pub fn intersect(&self, ray: &Ray) -> Hit {
        if !ray.is_traceable() || self.instances.is_empty() {
            return Hit::MISS;
        }
        let pre = RayPre::new(ray.org, ray.dir);
        if !pre.direction_in_range() {
            return self.intersect_rescaled(ray);
        }
        if let [fi] = &self.instances[..] {
            // The object's root box culls as the top level's would (whose box is the same,
            // padded), so a lone instance skips the top level.
            let mut h = ObjHit::miss(ray.tfar);
            // Borrowed rather than `object_ray`'s copy: 1% of a single ray's instructions.
            let opre;
            let r = if fi.identity {
                &pre
            } else {
                match fi.object_ray(ray, &pre) {
                    Some(o) => opre = o,
                    None => return Hit::MISS,
                }
                &opre
            };
            return if fi.geom.accel.intersect(&fi.geom.mesh, r, ray.tnear, &mut h) {
                self.make_hit(0, &h)
            } else {
                Hit::MISS
            };
        }
        let mut best: Option<(usize, ObjHit)> = None;
        let mut tfar = ray.tfar;
        let visit = |ii: usize, tfar: &mut f32| {
            let fi = &self.instances[ii];
            let Some(opre) = fi.object_ray(ray, &pre) else {
                return;
            };
            // Equal distances go to the lowest instance, in packets too, so that results
            // do not depend on traversal order: a lower instance may match `tfar`.
            let limit = match best {
                Some((b, _)) if ii < b => tfar.next_up(),
                _ => *tfar,
            };
            let mut h = ObjHit::miss(limit);
            if fi
                .geom
                .accel
                .intersect(&fi.geom.mesh, &opre, ray.tnear, &mut h)
            {
                *tfar = h.t;
                best = Some((ii, h));
            }
        };
        self.top.closest(&pre, ray.tnear, &mut tfar, visit);
        match best {
            Some((inst, h)) => self.make_hit(inst, &h),
            None => Hit::MISS,
        }
    }

    /// Whether anything lies on the ray within `(tnear, tfar)`.
    pub fn occluded(&self, ray: &Ray) -> bool {
        if !ray.is_traceable() || self.instances.is_empty() {
            return false;
        }
        let pre = RayPre::new(ray.org, ray.dir);
        if !pre.direction_in_range() {
            // (`range_scale` is then `Some`: the same test of the same component.)
            let s = ray.range_scale().unwrap_or(1.0);
            return self.occluded(&ray.scaled(s));
        }
        let blocks = |ii: usize| {
            let fi = &self.instances[ii];
            fi.object_ray(ray, &pre).is_some_and(|opre| {
                fi.geom
                    .accel
                    .occluded(&fi.geom.mesh, &opre, ray.tnear, ray.tfar)
            })
        };
        if self.instances.len() == 1 {
            return blocks(0); // as in `intersect`
        }
        self.top.any(&pre, ray.tnear, ray.tfar, blocks)
    }

    /// A ray with a tiny or huge direction, traced with its direction scaled by a power of
    /// two (the same rounding, in range; `Ray::range_scale`) and its `t` scaled back. A
    /// distance beyond single precision is no hit.
    #[cold]
    #[inline(never)]
    fn intersect_rescaled(&self, ray: &Ray) -> Hit {
        // (`range_scale` is `Some`: the caller found the direction out of range.)
        let s = ray.range_scale().unwrap_or(1.0);
        let mut h = self.intersect(&ray.scaled(s));
        if h.is_hit() {
            h.t = (h.t as f64 * s) as f32;
            if !(h.t > ray.tnear && h.t < ray.tfar) {
                return Hit::MISS;
            }
        }
        h
    }

    /// Closest hits of many rays, one by one.
    pub fn intersect_many(&self, rays: &[Ray], hits: &mut [Hit]) -> Result<()> {
        check_lengths(rays.len(), hits.len())?;
        for (r, h) in rays.iter().zip(hits.iter_mut()) {
            *h = self.intersect(r);
        }
        Ok(())
    }

    pub fn occluded_many(&self, rays: &[Ray], out: &mut [bool]) -> Result<()> {
        check_lengths(rays.len(), out.len())?;
        for (r, o) in rays.iter().zip(out.iter_mut()) {
            *o = self.occluded(r);
        }
        Ok(())
    }

    /// Closest hits of many coherent rays (`RTA_TRACE_COHERENT`): the rays are grouped into
    /// packets of neighbouring directions and traced with the packet traversal. Rays may come
    /// in any order (rows of pixels, say): each batch of up to [`COHERENT_BATCH`] rays is
    /// sorted by the Morton code of its directions, so a packet takes a compact bundle.
    pub fn intersect_coherent(&self, rays: &[Ray], hits: &mut [Hit]) -> Result<()> {
        check_lengths(rays.len(), hits.len())?;
        self.intersect_coherent_by(rays.len(), |i| rays[i], |i, h| hits[i] = h)
    }

    /// Occlusion of many coherent rays, grouped as in [`Frame::intersect_coherent`].
    pub fn occluded_coherent(&self, rays: &[Ray], out: &mut [bool]) -> Result<()> {
        check_lengths(rays.len(), out.len())?;
        self.occluded_coherent_by(rays.len(), |i| rays[i], |i, o| out[i] = o)
    }

    /// [`Frame::intersect_coherent`] for rays `0..n` given by `ray(i)`, results handed to
    /// `put(i, hit)`: the C API converts its rays and hits one by one, with no buffer.
    pub(crate) fn intersect_coherent_by(
        &self,
        n: usize,
        ray: impl Fn(usize) -> Ray,
        mut put: impl FnMut(usize, Hit),
    ) -> Result<()> {
        coherent_packets(n, ray, |q, lanes| {
            self.closest_hits(q, |i, h| put(lanes[i] as usize, h))
        })
    }

    /// [`Frame::occluded_coherent`] for rays `0..n` given by `ray(i)`, as
    /// [`Frame::intersect_coherent_by`].
    pub(crate) fn occluded_coherent_by(
        &self,
        n: usize,
        ray: impl Fn(usize) -> Ray,
        mut put: impl FnMut(usize, bool),
    ) -> Result<()> {
        coherent_packets(n, ray, |q, lanes| {
            self.occlusion(q, |i, o| put(lanes[i] as usize, o))
        })
    }

    /// A world-space packet for `n` rays, or the error for a count out of `1..=PACKET_MAX`.
    fn packet_for(n: usize) -> Result<PooledPacket> {
        if n == 0 || n > PACKET_MAX {
            return Err(Error::invalid_argument(format!(
                "packet holds {n} rays; it must hold 1..={PACKET_MAX}"
            )));
        }
        Ok(PooledPacket::take())
    }

    /// Closest hits of a loaded packet, handed to `out` ray by ray.
    fn closest_hits(&self, q: &mut PacketQuery, mut out: impl FnMut(usize, Hit)) {
        if q.has_extreme_directions() {
            let aside = Self::set_aside_extreme(q);
            self.closest_hits_in_range(q, |i, h| {
                if aside[i].is_none() {
                    out(i, h)
                }
            });
            for (i, r) in aside.iter().enumerate() {
                if let Some(r) = r {
                    out(i, self.intersect(r));
                }
            }
        } else {
            self.closest_hits_in_range(q, out);
        }
    }

    /// [`Frame::closest_hits`] for a packet whose directions are all in range.
    fn closest_hits_in_range(&self, q: &mut PacketQuery, mut out: impl FnMut(usize, Hit)) {
        let mut inst_of = [u32::MAX; PACKET_MAX];
        self.packet_through_instances(q, false, &mut inst_of);
        for (i, &inst) in inst_of[..q.len].iter().enumerate() {
            out(
                i,
                if inst == u32::MAX {
                    Hit::MISS
                } else {
                    let oh = ObjHit {
                        t: q.t[i],
                        u: q.u[i],
                        v: q.v[i],
                        prim: q.prim[i],
                    };
                    self.make_hit(inst as usize, &oh)
                },
            );
        }
    }

    /// Occlusion of a loaded packet, handed to `out` ray by ray.
    fn occlusion(&self, q: &mut PacketQuery, mut out: impl FnMut(usize, bool)) {
        if q.has_extreme_directions() {
            let aside = Self::set_aside_extreme(q);
            self.occlusion_in_range(q, |i, o| {
                if aside[i].is_none() {
                    out(i, o)
                }
            });
            for (i, r) in aside.iter().enumerate() {
                if let Some(r) = r {
                    out(i, self.occluded(r));
                }
            }
        } else {
            self.occlusion_in_range(q, out);
        }
    }

    /// [`Frame::occlusion`] for a packet whose directions are all in range.
    fn occlusion_in_range(&self, q: &mut PacketQuery, mut out: impl FnMut(usize, bool)) {
        let mut inst_of = [u32::MAX; PACKET_MAX];
        self.packet_through_instances(q, true, &mut inst_of);
        for (i, &inst) in inst_of[..q.len].iter().enumerate() {
            out(i, inst != u32::MAX);
        }
    }

    /// Takes the active rays with tiny or huge directions out of the packet (they go one by
    /// one, rescaled: `Frame::intersect`), returning them by lane.
    #[cold]
    #[inline(never)]
    fn set_aside_extreme(q: &mut PacketQuery) -> [Option<Ray>; PACKET_MAX] {
        let mut aside = [None; PACKET_MAX];
        for (i, slot) in aside.iter_mut().enumerate().take(q.len) {
            if q.active(i) && q.extreme_direction(i) {
                let (org, dir) = q.org_dir(i);
                *slot = Some(Ray {
                    org,
                    dir,
                    tnear: q.tnear[i],
                    tfar: q.t[i],
                });
                q.t[i] = f32::NEG_INFINITY;
            }
        }
        aside
    }

    /// Traces a packet through the top level; at each instance the packet's active rays are
    /// transformed into object space and handed to the object's packet traversal; `inst_of[i]`
    /// records which instance gave ray `i` its result.
    #[allow(clippy::needless_range_loop)] // SoA lanes indexed in lockstep
    fn packet_through_instances(
        &self,
        q: &mut PacketQuery,
        any_hit: bool,
        inst_of: &mut [u32; PACKET_MAX],
    ) {
        if self.instances.is_empty() {
            return;
        }
        let trace = |fi: &FrameInstance, q: &mut PacketQuery, rfirst: usize| {
            if any_hit {
                fi.geom.accel.occluded_packet(&fi.geom.mesh, q, rfirst);
            } else {
                fi.geom.accel.intersect_packet(&fi.geom.mesh, q, rfirst);
            }
            let stats = std::mem::take(&mut q.stats);
            if let Some(c) = &self.packet_stats {
                c.add(&stats);
            }
        };
        if self.instances.len() == 1 && self.instances[0].identity {
            // A lone instance needs no top level (see `intersect`), and without a transform
            // the packet goes to the object as it is.
            q.prim[..q.len].fill(NO_PRIM);
            trace(&self.instances[0], q, 0);
            for (inst, &p) in inst_of.iter_mut().zip(&q.prim[..q.len]) {
                if p != NO_PRIM {
                    *inst = 0;
                }
            }
            return;
        }
        let mut oq = PooledPacket::take();
        let mut through = |q: &mut PacketQuery, ii: u32, rfirst: usize| {
            let fi = &self.instances[ii as usize];
            oq.len = q.len;
            for i in rfirst..q.len {
                if q.active(i) {
                    let (o, d) = q.org_dir(i);
                    let (o, d) = if fi.identity {
                        (o, d)
                    } else {
                        (
                            fi.to_object.transform_point3(o),
                            fi.to_object.transform_vector3(d),
                        )
                    };
                    for a in 0..3 {
                        oq.org[a][i] = o[a];
                        oq.dir[a][i] = d[a];
                    }
                    oq.tnear[i] = q.tnear[i];
                    // As in `intersect`: ties go to the lowest instance; a ray the transform
                    // overflowed (`object_ray`) stays out of this instance.
                    oq.t[i] = if !(o.is_finite() && d.is_finite() && d != Vec3::ZERO) {
                        f32::NEG_INFINITY
                    } else if inst_of[i] != u32::MAX && ii < inst_of[i] {
                        q.t[i].next_up()
                    } else {
                        q.t[i]
                    };
                } else {
                    oq.tnear[i] = 0.0;
                    oq.t[i] = f32::NEG_INFINITY;
                }
                oq.prim[i] = NO_PRIM;
            }
            oq.precompute(rfirst);
            trace(fi, &mut oq, rfirst);
            for i in rfirst..q.len {
                if oq.prim[i] != NO_PRIM {
                    q.record(i, oq.t[i], oq.u[i], oq.v[i], oq.prim[i]);
                    inst_of[i] = ii;
                }
            }
        };
        if self.instances.len() == 1 {
            through(q, 0, 0);
            return;
        }
        self.top.packet(q, any_hit, through);
    }

    /// Closest hits of up to `PACKET_MAX` rays traced together as a packet.
    pub fn intersect_packet(&self, rays: &[Ray], hits: &mut [Hit]) -> Result<()> {
        check_lengths(rays.len(), hits.len())?;
        let mut q = Self::packet_for(rays.len())?;
        q.load(rays);
        self.closest_hits(&mut q, |i, h| hits[i] = h);
        Ok(())
    }

    /// Occlusion of up to `PACKET_MAX` rays traced together as a packet.
    pub fn occluded_packet(&self, rays: &[Ray], out: &mut [bool]) -> Result<()> {
        check_lengths(rays.len(), out.len())?;
        let mut q = Self::packet_for(rays.len())?;
        q.load(rays);
        self.occlusion(&mut q, |i, o| out[i] = o);
        Ok(())
    }

    /// [`Frame::intersect_packet`] on a packet in structure-of-arrays form, the form the
    /// traversal works in: results `0..rays.count` are written.
    pub fn intersect_packet_soa(&self, rays: &PacketRays, hits: &mut PacketHits) -> Result<()> {
        let mut q = Self::packet_for(rays.count)?;
        q.load_soa(rays);
        self.closest_hits(&mut q, |i, h| hits.set(i, &h));
        Ok(())
    }

    /// [`Frame::occluded_packet`] on a packet in structure-of-arrays form; `out` holds at
    /// least `rays.count` entries.
    pub fn occluded_packet_soa(&self, rays: &PacketRays, out: &mut [bool]) -> Result<()> {
        let mut q = Self::packet_for(rays.count)?;
        if out.len() < rays.count {
            return Err(Error::invalid_argument(format!(
                "{} rays but room for {} results",
                rays.count,
                out.len()
            )));
        }
        q.load_soa(rays);
        self.occlusion(&mut q, |i, o| out[i] = o);
        Ok(())
    }
}

/// Rays grouped per sort by `intersect_coherent`: large enough that a batch of pixel rows
/// makes square-ish packets, small enough that the sort stays cheap.
pub(crate) const COHERENT_BATCH: usize = 4096;

thread_local! {
    /// Each thread's sort keys for [`coherent_order`] (`COHERENT_BATCH` of them, 32 KB,
    /// reserved by the thread's first coherent call): later calls allocate nothing.
    static ORDER_KEYS: RefCell<Vec<u64>> = const { RefCell::new(Vec::new()) };
}

/// Traces rays `0..n` (ray `i` is `ray(i)`) as packets of neighbouring directions: each batch
/// of up to [`COHERENT_BATCH`] rays is sorted by [`coherent_order`], and each run of up to
/// `PACKET_MAX` of the sorted rays is loaded into one packet and handed to `trace` with the
/// indices of its lanes' rays. Allocates nothing after the thread's first call; fails only
/// with `OutOfMemory`, when that first call cannot reserve the sort keys.
fn coherent_packets(
    n: usize,
    ray: impl Fn(usize) -> Ray,
    mut trace: impl FnMut(&mut PacketQuery, &[u32]),
) -> Result<()> {
    if n == 0 {
        return Ok(());
    }
    // Taken out of the thread's slot for the call (a nested call, or one during thread
    // teardown, would just use a buffer of its own) and put back after.
    let mut keys = ORDER_KEYS.try_with(|k| k.take()).unwrap_or_default();
    // The whole batch's worth on the first call, whatever `n`: a later, larger call must not
    // grow it.
    keys.clear();
    keys.try_reserve_exact(COHERENT_BATCH)?;
    let mut q = PooledPacket::take();
    let mut rays = [Ray::new(Vec3::ZERO, Vec3::Z); PACKET_MAX];
    let mut lanes = [0u32; PACKET_MAX];
    for start in (0..n).step_by(COHERENT_BATCH) {
        let len = COHERENT_BATCH.min(n - start);
        coherent_order(len, |i| ray(start + i), &mut keys);
        for group in keys.chunks(PACKET_MAX) {
            for ((r, l), &k) in rays.iter_mut().zip(lanes.iter_mut()).zip(group) {
                let i = start + (k & 0xFFF) as usize;
                *r = ray(i);
                *l = i as u32;
            }
            let m = group.len();
            q.load(&rays[..m]);
            trace(&mut q, &lanes[..m]);
        }
    }
    let _ = ORDER_KEYS.try_with(|k| *k.borrow_mut() = keys);
    Ok(())
}

/// Sorts rays `0..len` (ray `i` is `ray(i)`, `len` at most `COHERENT_BATCH`) by the Morton
/// code of their directions on the octahedron, quantized over the batch's own range, so runs
/// of the result are bundles of nearby directions. Untraceable rays sort last; packets skip
/// them. `keys` gets one key per ray, in sorted order, whose low 12 bits are the ray's index;
/// it must have room for `len` keys (it is not grown).
fn coherent_order(len: usize, ray: impl Fn(usize) -> Ray, keys: &mut Vec<u64>) {
    debug_assert!(len <= COHERENT_BATCH && keys.capacity() >= len);
    fn spread(x: u32) -> u64 {
        let mut x = x as u64 & 0xFFFF;
        x = (x | (x << 8)) & 0x00FF_00FF;
        x = (x | (x << 4)) & 0x0F0F_0F0F;
        x = (x | (x << 2)) & 0x3333_3333;
        (x | (x << 1)) & 0x5555_5555
    }
    /// No octahedral point (a zero or non-finite direction): both halves are NaN bits, which
    /// no point has.
    const NONE: u64 = u64::MAX;
    // First pass: the octahedral map of each direction onto [-1, 1]^2 (the lower hemisphere
    // folded outwards), its two coordinates' bits held in the key's place, and their range.
    keys.clear();
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for i in 0..len {
        let d = ray(i).dir;
        let l1 = d.x.abs() + d.y.abs() + d.z.abs();
        keys.push(if l1 > 0.0 && l1.is_finite() {
            let (u, v) = (d.x / l1, d.y / l1);
            let p = if d.z < 0.0 {
                [(1.0 - v.abs()) * u.signum(), (1.0 - u.abs()) * v.signum()]
            } else {
                [u, v]
            };
            for a in 0..2 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
            ((p[0].to_bits() as u64) << 32) | p[1].to_bits() as u64
        } else {
            NONE
        });
    }
    let scale = [0, 1].map(|a| {
        if hi[a] > lo[a] {
            65535.0 / (hi[a] - lo[a])
        } else {
            0.0
        }
    });
    // Second pass: the quantized Morton code above the index.
    for (i, k) in keys.iter_mut().enumerate() {
        let code = if *k == NONE {
            u32::MAX as u64
        } else {
            let p = [f32::from_bits((*k >> 32) as u32), f32::from_bits(*k as u32)];
            let q = |a: usize| (((p[a] - lo[a]) * scale[a]) as u32).min(65535);
            spread(q(0)) | (spread(q(1)) << 1)
        };
        *k = (code << 12) | i as u64;
    }
    keys.sort_unstable();
}

fn check_lengths(rays: usize, out: usize) -> Result<()> {
    if rays != out {
        return Err(Error::invalid_argument(format!(
            "{rays} rays but room for {out} results"
        )));
    }
    Ok(())
}

/// The latest committed frame, shared between the editing thread and any number of tracing
/// threads. Loading is lock-free (`arc-swap`), so tracing never waits for a commit, and a
/// loaded frame stays alive as long as the caller holds it.
#[derive(Clone)]
pub struct FrameSource {
    slot: Arc<ArcSwap<Frame>>,
}

impl FrameSource {
    pub(crate) fn new() -> Self {
        Self {
            slot: Arc::new(ArcSwap::from_pointee(Frame::empty())),
        }
    }

    /// The latest frame; hold it to trace several calls against the same frame.
    pub fn current(&self) -> Arc<Frame> {
        self.slot.load_full()
    }

    /// Runs `f` on the latest frame without touching reference counts.
    pub fn with<R>(&self, f: impl FnOnce(&Frame) -> R) -> R {
        f(&self.slot.load())
    }

    pub(crate) fn publish(&self, frame: Frame) {
        self.slot.store(Arc::new(frame));
    }
}
