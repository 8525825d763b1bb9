//! `RtaContext`: a scene behind a mutex for the editing calls, the lock-free frame source for
//! the tracing calls, and per-thread error messages.

use std::cell::RefCell;
use std::collections::HashMap;
use std::ffi::{c_char, c_void, CString};
use std::sync::{Arc, Mutex, MutexGuard, Weak};
use std::thread::ThreadId;

use super::messages::to_cstring;
use super::status::RtaStatus;
use crate::error::Error;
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
    /// Called on failure (`rta_set_error_callback`).
    error_callback: Mutex<Option<ErrorCallback>>,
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
    /// A context around `scene`, with no message yet.
    pub(crate) fn new(scene: Scene) -> Self {
        let frames = scene.frames().clone();
        RtaContext {
            scene: Mutex::new(scene),
            frames,
            errors: Arc::new(Mutex::new(HashMap::new())),
            error_callback: Mutex::new(None),
        }
    }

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

    pub(crate) fn set_error_callback(&self, callback: Option<ErrorCallback>) {
        *self
            .error_callback
            .lock()
            .unwrap_or_else(|e| e.into_inner()) = callback;
    }

    /// Hands a failure to the error callback, if there is one; called once the failing call
    /// is done with the context (no lock held), after `set_error`.
    pub(crate) fn report(&self, status: RtaStatus) {
        let callback = *self
            .error_callback
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        if let Some(cb) = callback {
            cb.call(status, self.error_ptr());
        }
    }

    pub(crate) fn error_ptr(&self) -> *const c_char {
        let map = self.errors.lock().unwrap_or_else(|e| e.into_inner());
        // The CString's buffer does not move when the map rehashes, and only this thread
        // replaces or removes this entry, so the pointer stays valid until this thread's next
        // failure through this context, its exit or the context's free.
        map.get(&std::thread::current().id())
            .map_or(c"".as_ptr(), |s| s.as_ptr())
    }
}

/// The context's error callback and its user data.
#[derive(Clone, Copy)]
pub(crate) struct ErrorCallback {
    call: unsafe extern "C" fn(*mut c_void, RtaStatus, *const c_char),
    user_data: *mut c_void,
}

// SAFETY: `rta_set_error_callback`'s contract: callable from any thread with this user data.
unsafe impl Send for ErrorCallback {}

impl ErrorCallback {
    pub(crate) fn new(
        call: unsafe extern "C" fn(*mut c_void, RtaStatus, *const c_char),
        user_data: *mut c_void,
    ) -> Self {
        Self { call, user_data }
    }

    pub(crate) fn call(&self, status: RtaStatus, message: *const c_char) {
        // SAFETY: the host's callback, called as its contract says.
        unsafe { (self.call)(self.user_data, status, message) }
    }
}
