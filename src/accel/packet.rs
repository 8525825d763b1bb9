use crate::math::RayPre;

use super::NO_PRIM;

/// Largest packet, as `RTA_PACKET_MAX` in the C API.
pub const PACKET_MAX: usize = 256;

/// A packet being traced through one space (world or one object's). Per ray: precomputed ray,
/// `tnear`, and the closest hit so far (`t` doubles as `tfar`; `t = -inf` marks an inactive ray).
pub struct PacketQuery {
    pub len: usize,
    pub rays: [RayPre; PACKET_MAX],
    pub tnear: [f32; PACKET_MAX],
    pub t: [f32; PACKET_MAX],
    pub u: [f32; PACKET_MAX],
    pub v: [f32; PACKET_MAX],
    pub prim: [u32; PACKET_MAX],
}

impl PacketQuery {
    pub fn new() -> Box<Self> {
        let r = RayPre::new(glam::Vec3::ZERO, glam::Vec3::X);
        Box::new(Self {
            len: 0,
            rays: [r; PACKET_MAX],
            tnear: [0.0; PACKET_MAX],
            t: [f32::NEG_INFINITY; PACKET_MAX],
            u: [0.0; PACKET_MAX],
            v: [0.0; PACKET_MAX],
            prim: [NO_PRIM; PACKET_MAX],
        })
    }

    #[inline]
    pub fn active(&self, i: usize) -> bool {
        self.t[i] > self.tnear[i]
    }

    #[inline]
    pub fn record(&mut self, i: usize, t: f32, u: f32, v: f32, prim: u32) {
        self.t[i] = t;
        self.u[i] = u;
        self.v[i] = v;
        self.prim[i] = prim;
    }
}
