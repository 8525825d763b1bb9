//! `RtaContext`: a scene behind a mutex for the editing calls, the lock-free frame source for
//! the tracing calls, and per-thread error messages.

use std::cell::RefCell;
use std::collections::HashMap;
use std::ffi::{c_char, CString};
use std::sync::{Arc, Mutex, MutexGuard, Weak};
use std::thread::ThreadId;

use super::guard::{contextless_error_ptr, to_cstring, with_context, without_context};
use crate::error::{Error, Result};
use crate::scene::{FrameSource, Scene};

/// A context's last error message per thread that failed through it. An entry lives until the
/// thread's next failure through the context replaces it, the thread exits ([`Departures`]
/// removes it) or the context is freed, so the map holds at most one message per live thread.
type Messages = Mutex<HashMap<ThreadId, CString>>;

/// Opaque handle. Editing calls serialise on the scene's mutex; tracing calls only load the
/// committed frame (lock-free), so they run concurrently with edits and commits.
pub struct RtaContext {
    scene: Mutex<Scene>,
    pub(crate) frames: FrameSource,
    /// Touched only on failure, by `rta_last_error` and when a thread that failed exits.
    errors: Arc<Messages>,
}

// Every entry point takes the context by shared reference from any thread, and tracing runs
// concurrently with edits: that is sound only because the context is `Send + Sync`.
const _: fn() = || {
    fn check<T: Send + Sync>() {}
    check::<RtaContext>();
};

/// The message maps of the contexts this thread has a message in, weakly (a context may be
/// freed first). Dropped when the thread exits, which removes the thread's messages from the
/// contexts still alive: a host that runs each task on a new thread leaves nothing behind.
struct Departures {
    thread: ThreadId,
    left_in: RefCell<Vec<Weak<Messages>>>,
}

impl Drop for Departures {
    fn drop(&mut self) {
        for m in self.left_in.get_mut().drain(..) {
            if let Some(m) = m.upgrade() {
                m.lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .remove(&self.thread);
            }
        }
    }
}

thread_local! {
    static DEPARTURES: Departures = Departures {
        thread: std::thread::current().id(),
        left_in: RefCell::new(Vec::new()),
    };
}

impl RtaContext {
    /// The scene for an editing call. A panic caught earlier may have poisoned the mutex; every
    /// edit validates before it mutates, so the scene is still consistent and we go on.
    pub(crate) fn scene(&self) -> MutexGuard<'_, Scene> {
        self.scene.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub(crate) fn set_error(&self, e: &Error) {
        let thread = std::thread::current().id();
        let first = self
            .errors
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(thread, to_cstring(&e.message))
            .is_none();
        if first {
            // The thread's first message here: have its exit remove it, forgetting contexts
            // freed since (so the list is bounded by the live contexts). During the thread's
            // teardown the list may be gone already; the message then stays until the
            // context is freed.
            let _ = DEPARTURES.try_with(|d| {
                let mut l = d.left_in.borrow_mut();
                l.retain(|m| m.strong_count() > 0);
                l.push(Arc::downgrade(&self.errors));
            });
        }
    }

    fn error_ptr(&self) -> *const c_char {
        let map = self.errors.lock().unwrap_or_else(|e| e.into_inner());
        // The CString's buffer does not move when the map rehashes, and only this thread
        // replaces or removes this entry, so the pointer stays valid until this thread's next
        // failure through this context, its exit or the context's free.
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
            errors: Arc::new(Mutex::new(HashMap::new())),
        })))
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
