//! Tracing a committed frame: single rays, batches, coherent batches grouped into packets,
//! and packets, through the top level into each instance's object. A [`Tracer`] carries what
//! a call adds to its rays: the ray mask, against the instances' masks.

use super::coherent::coherent_packets;
use super::filter::HitFilter;
use super::frame::{Frame, Snapshot, ALL};
use super::frame_instance::FrameInstance;
use crate::accel::{ObjHit, PacketQuery, PooledPacket, RaySet, NO_PRIM, PACKET_MAX};
use crate::error::{Error, Result};
use crate::math::{Ray, RayPre};
use crate::types::{Hit, PacketHits, PacketRays};

/// A frame's tracing calls for rays of one mask ([`Frame::with_mask`]).
#[derive(Clone, Copy)]
pub struct Tracer<'f> {
    frame: &'f Snapshot,
    mask: u32,
    /// For a ray traced with its direction scaled by a power of two (`Ray::range_scale`):
    /// the scale and the ray as the caller gave it, so that filters see the caller's ray and
    /// distances (the scaled ray's interval is rounded inward, `Ray::scaled`).
    rescaled: Option<(f64, &'f Ray)>,
}

impl<'f> Tracer<'f> {
    pub(super) fn new(frame: &'f Snapshot, mask: u32) -> Self {
        Self {
            frame,
            mask,
            rescaled: None,
        }
    }

    /// This tracer for `caller`'s ray traced with its direction scaled by `s` (`Ray::scaled`).
    fn rescaled<'a>(&self, s: f64, caller: &'a Ray) -> Tracer<'a>
    where
        'f: 'a,
    {
        Tracer {
            frame: self.frame,
            mask: self.mask,
            rescaled: Some((s, caller)),
        }
    }

    /// Whether the ray mask lets rays meet instance `fi`.
    #[inline(always)]
    fn sees(&self, fi: &FrameInstance) -> bool {
        fi.mask & self.mask != 0
    }

    /// Offers the candidate `c` of instance `inst` to its filter: `ray` is the traced ray
    /// (world space; the caller's unless this tracer rescaled it).
    fn offer(&self, filter: &dyn HitFilter, inst: usize, ray: &Ray, c: &ObjHit) -> bool {
        let mut hit = self.frame.make_hit(inst, c);
        let mut r = *ray;
        if let Some((s, caller)) = self.rescaled {
            hit.t = (hit.t as f64 * s) as f32;
            r = *caller;
        }
        r.tfar = hit.t;
        filter.accept(&r, &hit)
    }

    /// Closest hit inside instance `fi` (slot `ii`) for `r` (its object-space ray) with
    /// `tnear < t < h.t`, through the object's filter if it has one.
    #[inline(always)]
    fn closest_in(
        &self,
        (ii, fi): (usize, &FrameInstance),
        ray: &Ray,
        r: &RayPre,
        h: &mut ObjHit,
    ) -> bool {
        let (accel, mesh) = (&fi.geom.accel, &fi.geom.mesh);
        match &fi.filter {
            None => accel.intersect(mesh, r, ray.tnear, h),
            Some(f) => accel
                .intersect_filtered(mesh, r, ray.tnear, h, &mut |c| self.offer(&**f, ii, ray, c)),
        }
    }

    /// Whether instance `fi` (slot `ii`) blocks `r` (its object-space ray) within
    /// `(tnear, tfar)`, through the object's filter if it has one.
    #[inline(always)]
    fn blocks_in(&self, (ii, fi): (usize, &FrameInstance), ray: &Ray, r: &RayPre) -> bool {
        let (accel, mesh) = (&fi.geom.accel, &fi.geom.mesh);
        match &fi.filter {
            None => accel.occluded(mesh, r, ray.tnear, ray.tfar),
            Some(f) => accel.occluded_filtered(mesh, r, ray.tnear, ray.tfar, &mut |c| {
                self.offer(&**f, ii, ray, c)
            }),
        }
    }

    /// Closest hit of one ray.
    pub fn intersect(&self, ray: &Ray) -> Hit {
        if !ray.is_traceable() || self.frame.instances.is_empty() {
            return Hit::MISS;
        }
        let pre = RayPre::new(ray.org, ray.dir);
        if !pre.direction_in_range() {
            return self.intersect_rescaled(ray);
        }
        if let Some(fi) = self.frame.instances.single() {
            if !self.sees(fi) {
                return Hit::MISS;
            }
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
            return if self.closest_in((0, fi), ray, r, &mut h) {
                self.frame.make_hit(0, &h)
            } else {
                Hit::MISS
            };
        }
        let mut best: Option<(usize, ObjHit)> = None;
        let mut tfar = ray.tfar;
        let visit = |ii: usize, tfar: &mut f32| {
            let fi = self.frame.instances.get(ii);
            if !self.sees(fi) {
                return;
            }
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
            if self.closest_in((ii, fi), ray, &opre, &mut h) {
                *tfar = h.t;
                best = Some((ii, h));
            }
        };
        self.frame.top.closest(&pre, ray.tnear, &mut tfar, visit);
        match best {
            Some((inst, h)) => self.frame.make_hit(inst, &h),
            None => Hit::MISS,
        }
    }

    /// Whether anything lies on the ray within `(tnear, tfar)`.
    pub fn occluded(&self, ray: &Ray) -> bool {
        if !ray.is_traceable() || self.frame.instances.is_empty() {
            return false;
        }
        let pre = RayPre::new(ray.org, ray.dir);
        if !pre.direction_in_range() {
            // (`range_scale` is then `Some`: the same test of the same component.)
            let s = ray.range_scale().unwrap_or(1.0);
            return self.rescaled(s, ray).occluded(&ray.scaled(s));
        }
        let blocks = |ii: usize| {
            let fi = self.frame.instances.get(ii);
            self.sees(fi)
                && fi
                    .object_ray(ray, &pre)
                    .is_some_and(|opre| self.blocks_in((ii, fi), ray, &opre))
        };
        if self.frame.instances.len() == 1 {
            return blocks(0); // as in `intersect`
        }
        self.frame.top.any(&pre, ray.tnear, ray.tfar, blocks)
    }

    /// A ray with a tiny or huge direction, traced with its direction scaled by a power of
    /// two (the same rounding, in range; `Ray::range_scale`) and its `t` scaled back. A
    /// distance beyond single precision is no hit.
    #[cold]
    #[inline(never)]
    fn intersect_rescaled(&self, ray: &Ray) -> Hit {
        // (`range_scale` is `Some`: the caller found the direction out of range.)
        let s = ray.range_scale().unwrap_or(1.0);
        let mut h = self.rescaled(s, ray).intersect(&ray.scaled(s));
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
                    self.frame.make_hit(inst as usize, &oh)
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
        if self.frame.instances.is_empty() {
            return;
        }
        // `world`: the packet in world space, when `q` is not.
        let trace = |ii: usize, q: &mut PacketQuery, world: Option<&PacketQuery>, rfirst| {
            let fi = self.frame.instances.get(ii);
            if let Some(f) = &fi.filter {
                self.filtered_packet(ii, &**f, q, world, rfirst, any_hit);
            } else if any_hit {
                fi.geom.accel.occluded_packet(&fi.geom.mesh, q, rfirst);
            } else {
                fi.geom.accel.intersect_packet(&fi.geom.mesh, q, rfirst);
            }
            let stats = std::mem::take(&mut q.stats);
            if let Some(c) = &self.frame.packet_stats {
                c.add(&stats);
            }
        };
        if let Some(only) = self.frame.instances.single().filter(|fi| fi.identity) {
            // A lone instance needs no top level (see `intersect`), and without a transform
            // the packet goes to the object as it is.
            if !self.sees(only) {
                return;
            }
            q.prim[..q.len].fill(NO_PRIM);
            trace(0, q, None, 0);
            for (inst, &p) in inst_of.iter_mut().zip(&q.prim[..q.len]) {
                if p != NO_PRIM {
                    *inst = 0;
                }
            }
            return;
        }
        let mut oq = PooledPacket::take();
        let mut through = |q: &mut PacketQuery, ii: u32, rays: Option<&RaySet>, rfirst: usize| {
            let fi = self.frame.instances.get(ii as usize);
            if !self.sees(fi) {
                return;
            }
            let moved = (!fi.identity).then_some(&fi.to_object);
            // A ray the transform overflowed (`object_ray`) stays out of this instance.
            let loaded = oq.load_moved(q, rfirst, rays, moved);
            if loaded.first == PACKET_MAX {
                return;
            }
            // As in `intersect`: ties go to the lowest instance.
            loaded.for_each(|i| {
                if inst_of[i] != u32::MAX && ii < inst_of[i] {
                    oq.t[i] = q.t[i].next_up();
                }
            });
            oq.precompute_set(&loaded);
            trace(ii as usize, &mut oq, Some(q), loaded.first);
            loaded.for_each(|i| {
                if oq.prim[i] != NO_PRIM {
                    q.record(i, oq.t[i], oq.u[i], oq.v[i], oq.prim[i]);
                    inst_of[i] = ii;
                }
            });
        };
        if self.frame.instances.len() == 1 {
            through(q, 0, None, 0);
            return;
        }
        self.frame.top.packet(q, any_hit, through);
    }

    /// The active rays `rfirst..` of `q` through instance `ii`, whose object has the filter
    /// `f`, one by one (each candidate is a call into the filter, which outweighs what a
    /// packet traversal would save). `world`: the packet in world space, when `q` is not.
    fn filtered_packet(
        &self,
        ii: usize,
        f: &dyn HitFilter,
        q: &mut PacketQuery,
        world: Option<&PacketQuery>,
        rfirst: usize,
        any_hit: bool,
    ) {
        let fi = self.frame.instances.get(ii);
        let (accel, mesh) = (&fi.geom.accel, &fi.geom.mesh);
        for i in rfirst..q.len {
            if !q.active(i) {
                continue;
            }
            let (org, dir) = world.unwrap_or(q).org_dir(i);
            let ray = Ray {
                org,
                dir,
                tnear: q.tnear[i],
                tfar: q.t[i],
            };
            let mut offer = |c: &ObjHit| self.offer(f, ii, &ray, c);
            if any_hit {
                q.occluded_alone(i, |r, tnear, tfar| {
                    accel.occluded_filtered(mesh, r, tnear, tfar, &mut offer)
                });
            } else {
                q.closest_alone(i, |r, tnear, h| {
                    accel.intersect_filtered(mesh, r, tnear, h, &mut offer)
                });
            }
        }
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

fn check_lengths(rays: usize, out: usize) -> Result<()> {
    if rays != out {
        return Err(Error::invalid_argument(format!(
            "{rays} rays but room for {out} results"
        )));
    }
    Ok(())
}

// The frame's tracing calls, here beside the `Tracer` they forward to.
impl Frame {
    /// The frame's tracing calls for rays of mask `mask`: an instance is skipped by a ray
    /// when `mask & instance_mask == 0` (every instance's mask is all ones unless set).
    #[inline]
    pub fn with_mask(&self, mask: u32) -> Tracer<'_> {
        Tracer::new(&self.snapshot, mask)
    }

    /// Closest hit of one ray.
    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Hit {
        self.with_mask(ALL).intersect(ray)
    }

    /// Whether anything lies on the ray within `(tnear, tfar)`.
    #[inline]
    pub fn occluded(&self, ray: &Ray) -> bool {
        self.with_mask(ALL).occluded(ray)
    }

    /// Closest hits of many rays, one by one.
    pub fn intersect_many(&self, rays: &[Ray], hits: &mut [Hit]) -> Result<()> {
        self.with_mask(ALL).intersect_many(rays, hits)
    }

    /// Occlusion of many rays, one by one.
    pub fn occluded_many(&self, rays: &[Ray], out: &mut [bool]) -> Result<()> {
        self.with_mask(ALL).occluded_many(rays, out)
    }

    /// Closest hits of many coherent rays, grouped into packets ([`Tracer::intersect_coherent`]).
    pub fn intersect_coherent(&self, rays: &[Ray], hits: &mut [Hit]) -> Result<()> {
        self.with_mask(ALL).intersect_coherent(rays, hits)
    }

    /// Occlusion of many coherent rays, grouped into packets.
    pub fn occluded_coherent(&self, rays: &[Ray], out: &mut [bool]) -> Result<()> {
        self.with_mask(ALL).occluded_coherent(rays, out)
    }

    /// Closest hits of up to `PACKET_MAX` rays traced together as a packet.
    pub fn intersect_packet(&self, rays: &[Ray], hits: &mut [Hit]) -> Result<()> {
        self.with_mask(ALL).intersect_packet(rays, hits)
    }

    /// Occlusion of up to `PACKET_MAX` rays traced together as a packet.
    pub fn occluded_packet(&self, rays: &[Ray], out: &mut [bool]) -> Result<()> {
        self.with_mask(ALL).occluded_packet(rays, out)
    }

    /// [`Frame::intersect_packet`] on a packet in structure-of-arrays form.
    pub fn intersect_packet_soa(&self, rays: &PacketRays, hits: &mut PacketHits) -> Result<()> {
        self.with_mask(ALL).intersect_packet_soa(rays, hits)
    }

    /// [`Frame::occluded_packet`] on a packet in structure-of-arrays form.
    pub fn occluded_packet_soa(&self, rays: &PacketRays, out: &mut [bool]) -> Result<()> {
        self.with_mask(ALL).occluded_packet_soa(rays, out)
    }
}
