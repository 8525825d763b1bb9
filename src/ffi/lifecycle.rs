//! The context's life and its messages: `rta_context_new`, `rta_context_free`, `rta_last_error`.

use std::ffi::c_char;

use super::context::RtaContext;
use super::guard::{with_context, without_context};
use super::messages::contextless_error_ptr;
use crate::error::Result;
use crate::scene::Scene;

/// Creates a context whose builds run on `build_threads` threads of its own (0: one per core).
/// Returns NULL on failure; `rta_last_error(NULL)` then says why.
#[no_mangle]
pub extern "C" fn rta_context_new(build_threads: u32) -> *mut RtaContext {
    without_context(|| -> Result<*mut RtaContext> {
        let scene = Scene::new(build_threads)?;
        Ok(Box::into_raw(Box::new(RtaContext::new(scene))))
    })
    .unwrap_or(std::ptr::null_mut())
}

/// Frees a context and everything in it. NULL is a no-op. No call may use `ctx` during or after,
/// and none may still be running on another thread when it starts: tracing calls included
/// (stop and join the threads that trace first; the library cannot detect a race with this
/// call). Every committed frame goes with the context. An asynchronous rebuild still running
/// on the context's background thread finishes there and its result is dropped.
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
/// Valid until the next failing call on this thread through the same context (with `ctx`
/// NULL: the next failing call on this thread without a context), the thread's exit, or the
/// context's free. A context keeps one message per thread that failed through it and drops it
/// when that thread exits, so threads that come and go leave nothing behind.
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
