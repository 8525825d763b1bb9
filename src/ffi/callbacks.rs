//! Callbacks into the host: per-object hit filters (`rta_object_set_filter`) and the
//! context's error callback (`rta_set_error_callback`).

use std::ffi::{c_char, c_void};
use std::sync::Arc;

use super::context::{ErrorCallback, RtaContext};
use super::guard::with_context;
use super::status::RtaStatus;
use super::types::{RtaHit, RtaObjectId, RtaRay};
use crate::scene::HitFilter;
use crate::{Hit, Ray};

/// A hit filter: returns non-zero to accept the candidate `hit` of `ray`, 0 to reject it (the
/// triangle is then as if absent for this ray). `ray` is the ray as traced, in world space,
/// with `tfar` set to the candidate's distance; `hit` is the candidate as the call would
/// report it. Called for closest-hit and occlusion rays and packets, from every thread that
/// traces, concurrently; a candidate may be offered more than once, so the answer must
/// depend only on the arguments and `user_data`. A filter may trace (nested `rta_trace`
/// calls on any context); it must not free the context it is called from.
pub type RtaFilterFn = Option<
    unsafe extern "C" fn(user_data: *mut c_void, ray: *const RtaRay, hit: *const RtaHit) -> u32,
>;

/// Called with the status and message of every call on the context that fails, on the
/// failing call's thread, once the call is done with the context (so it may call rtanim,
/// `rta_last_error` included; one that fails calls the callback again). `message` is valid
/// during the callback only.
pub type RtaErrorFn =
    Option<unsafe extern "C" fn(user_data: *mut c_void, status: RtaStatus, message: *const c_char)>;

/// A C filter and its user data, as the scene holds filters.
struct CFilter {
    call: unsafe extern "C" fn(*mut c_void, *const RtaRay, *const RtaHit) -> u32,
    user_data: *mut c_void,
}

// SAFETY: `rta_object_set_filter`'s contract: the callback may be called from any thread,
// concurrently, with this user data.
unsafe impl Send for CFilter {}
unsafe impl Sync for CFilter {}

impl HitFilter for CFilter {
    fn accept(&self, ray: &Ray, hit: &Hit) -> bool {
        let (r, h) = (RtaRay::from(ray), RtaHit::from(hit));
        // SAFETY: the host's callback, called as its contract says.
        unsafe { (self.call)(self.user_data, &r, &h) != 0 }
    }
}

/// Gives `object` a hit filter (`RtaFilterFn`), or removes it (`filter` NULL). Frames from the
/// next `rta_end_frame` on use it; frames committed before keep the filter they had. Applies
/// to every instance of the object, for single rays, packets and occlusion alike. Rays
/// through a filtered object are traced one by one inside it (each candidate is a call).
///
/// # Safety
/// `ctx` is a live context; `filter`, if not NULL, may be called with `user_data` from any
/// thread until no frame committed with it is traced any more.
#[no_mangle]
pub unsafe extern "C" fn rta_object_set_filter(
    ctx: *mut RtaContext,
    object: RtaObjectId,
    filter: RtaFilterFn,
    user_data: *mut c_void,
) -> RtaStatus {
    with_context(ctx, |c| {
        let filter = filter.map(|call| Arc::new(CFilter { call, user_data }) as Arc<dyn HitFilter>);
        c.scene().set_filter(object, filter)
    })
}

/// Sets the context's error callback (`RtaErrorFn`), or removes it (`callback` NULL): from
/// now on, every call on the context that fails calls it with its status and message (which
/// `rta_last_error` keeps as well).
///
/// # Safety
/// `ctx` is a live context; `callback`, if not NULL, may be called with `user_data` from any
/// thread that calls into the context.
#[no_mangle]
pub unsafe extern "C" fn rta_set_error_callback(
    ctx: *mut RtaContext,
    callback: RtaErrorFn,
    user_data: *mut c_void,
) -> RtaStatus {
    with_context(ctx, |c| {
        c.set_error_callback(callback.map(|call| ErrorCallback::new(call, user_data)));
        Ok(())
    })
}
