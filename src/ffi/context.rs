//! `RtaContext`: a scene behind a mutex for the editing calls, the lock-free frame source for
//! the tracing calls, and per-thread error messages.

use std::collections::HashMap;
use std::ffi::{c_char, CString};
use std::sync::{Mutex, MutexGuard};
use std::thread::ThreadId;

use super::guard::{contextless_error_ptr, to_cstring, with_context, without_context};
use crate::error::{Error, Result};
use crate::scene::{FrameSource, Scene};

/// Opaque handle. Editing calls serialise on the scene's mutex; tracing calls only load the
/// committed frame (lock-free), so they run concurrently with edits and commits.
pub struct RtaContext {
    scene: Mutex<Scene>,
    pub(crate) frames: FrameSource,
    /// Last error message per calling thread. Touched only on failure and by `rta_last_error`.
    errors: Mutex<HashMap<ThreadId, CString>>,
}

// Every entry point takes the context by shared reference from any thread, and tracing runs
// concurrently with edits: that is sound only because the context is `Send + Sync`.
const _: fn() = || {
    fn check<T: Send + Sync>() {}
    check::<RtaContext>();
};

impl RtaContext {
    /// The scene for an editing call. A panic caught earlier may have poisoned the mutex; every
    /// edit validates before it mutates, so the scene is still consistent and we go on.
    pub(crate) fn scene(&self) -> MutexGuard<'_, Scene> {
        self.scene.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub(crate) fn set_error(&self, e: &Error) {
        let mut map = self.errors.lock().unwrap_or_else(|e| e.into_inner());
        map.insert(std::thread::current().id(), to_cstring(&e.message));
    }

    fn error_ptr(&self) -> *const c_char {
        let map = self.errors.lock().unwrap_or_else(|e| e.into_inner());
        // The CString's buffer does not move when the map rehashes, and only this thread
        // replaces this entry, so the pointer stays valid until this thread's next failure.
        map.get(&std::thread::current().id())
            .map_or(c"".as_ptr(), |s| s.as_ptr())
    }
}

/// Creates a context whose builds run on `build_threads` threads of its own (0: one per core).
/// Returns NULL on failure; `rta_last_error(NULL)` then says why.
#[no_mangle]
pub extern "C" fn rta_context_new(build_threads: u32) -> *mut RtaContext {
    without_context(|| -> Result<*mut RtaContext> {
        let scene = Scene::new(build_threads)?;
        let frames = scene.frames().clone();
        Ok(Box::into_raw(Box::new(RtaContext {
            scene: Mutex::new(scene),
            frames,
            errors: Mutex::new(HashMap::new()),
        })))
    })
    .unwrap_or(std::ptr::null_mut())
}

/// Frees a context and everything in it. NULL is a no-op. No call may use `ctx` during or after.
///
/// # Safety
/// `ctx` is NULL or came from `rta_context_new` and was not freed yet.
#[no_mangle]
pub unsafe extern "C" fn rta_context_free(ctx: *mut RtaContext) {
    if ctx.is_null() {
        return;
    }
    // SAFETY: per the contract, `ctx` is a live pointer from `Box::into_raw`.
    let b = unsafe { Box::from_raw(ctx) };
    // Dropping runs Rust destructors only; a panic there must not unwind into C.
    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || drop(b)));
}

/// Message of the last failed call made on this thread through `ctx` (with `ctx` NULL: of the
/// last failed call on this thread that had no context). Never NULL; "" when there was none.
/// Valid until the next failing call on this thread through the same context, or its free.
///
/// # Safety
/// `ctx` is NULL or a live context.
#[no_mangle]
pub unsafe extern "C" fn rta_last_error(ctx: *const RtaContext) -> *const c_char {
    if ctx.is_null() {
        return contextless_error_ptr();
    }
    let mut out = c"".as_ptr();
    with_context(ctx, |c| {
        out = c.error_ptr();
        Ok(())
    });
    out
}
