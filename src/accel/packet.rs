use std::cell::RefCell;
use std::ops::{Deref, DerefMut};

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

thread_local! {
    /// Packets reused by this thread's calls: a frame's packet call needs two (world and
    /// object space), and allocating and clearing 20 KB each per call would cost more than
    /// tracing a small object.
    static POOL: RefCell<Vec<Box<PacketQuery>>> = const { RefCell::new(Vec::new()) };
}

/// A packet borrowed from the thread's pool, returned on drop. Its lanes hold whatever the
/// previous user left: set every lane below the `len` you use.
pub struct PooledPacket(Option<Box<PacketQuery>>);

impl PooledPacket {
    pub fn take() -> Self {
        let q = POOL.with(|p| p.borrow_mut().pop());
        Self(Some(q.unwrap_or_else(PacketQuery::new)))
    }
}

impl Drop for PooledPacket {
    fn drop(&mut self) {
        if let Some(q) = self.0.take() {
            // `try_with`: during thread teardown the pool may be gone; then just free.
            let _ = POOL.try_with(|p| {
                let mut p = p.borrow_mut();
                if p.len() < 4 {
                    p.push(q);
                }
            });
        }
    }
}

impl Deref for PooledPacket {
    type Target = PacketQuery;
    fn deref(&self) -> &PacketQuery {
        self.0.as_deref().expect("present until drop")
    }
}

impl DerefMut for PooledPacket {
    fn deref_mut(&mut self) -> &mut PacketQuery {
        self.0.as_deref_mut().expect("present until drop")
    }
}
