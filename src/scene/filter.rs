//! Hit filters: a per-object callback that accepts or rejects each candidate hit (alpha-tested
//! leaves, transparent shadows), Embree's intersection filter. A frame keeps the filter an
//! object had when the frame was committed.

use crate::math::Ray;
use crate::types::Hit;

/// Decides whether a candidate hit counts. Called from every thread that traces, concurrently,
/// for closest-hit and occlusion rays and packets alike; a candidate may be offered more than
/// once (a triangle referenced by several leaves or cells), so the answer must depend on its
/// arguments only. `ray` is the ray as traced, in world space, with `tfar` at the candidate's
/// distance; `hit` is the candidate as it would be reported.
pub trait HitFilter: Send + Sync {
    fn accept(&self, ray: &Ray, hit: &Hit) -> bool;
}

impl<F: Fn(&Ray, &Hit) -> bool + Send + Sync> HitFilter for F {
    fn accept(&self, ray: &Ray, hit: &Hit) -> bool {
        self(ray, hit)
    }
}
