//! The closest hit inside one object as engines report it.

/// Closest hit found so far inside one object. `t` doubles as the ray's current `tfar`.
#[derive(Clone, Copy, Debug)]
pub struct ObjHit {
    pub t: f32,
    pub u: f32,
    pub v: f32,
    pub prim: u32,
}

/// `prim` of a ray that has no hit yet.
pub(crate) const NO_PRIM: u32 = u32::MAX;

impl ObjHit {
    pub fn miss(tfar: f32) -> Self {
        Self {
            t: tfar,
            u: 0.0,
            v: 0.0,
            prim: NO_PRIM,
        }
    }
}
