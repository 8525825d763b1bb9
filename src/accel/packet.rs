use crate::math::RayPre;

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
    /// A packet with `len = 0`. Lanes are zero: callers set every lane below the `len` they
    /// use. Allocated zeroed in place (a 20 KB value built on the stack would be copied).
    pub fn new() -> Box<Self> {
        // SAFETY: every field is a number or an array of numbers (RayPre: floats and bytes),
        // for which all-zero bits are a valid value.
        unsafe { Box::<Self>::new_zeroed().assume_init() }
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
