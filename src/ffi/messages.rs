//! Per-thread messages of the calls that failed without a usable context (`rta_last_error(NULL)`),
//! and the conversion of messages to C strings.

use std::cell::RefCell;
use std::ffi::CString;

use crate::error::Error;

thread_local! {
    /// Last failure of a call made without a usable context, per thread (like errno).
    static CONTEXTLESS_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

pub(crate) fn to_cstring(msg: &str) -> CString {
    CString::new(msg.replace('\0', " ")).unwrap_or_default()
}

/// Records `e` for `rta_last_error(NULL)` on this thread (nothing during the thread's
/// teardown, once the storage is gone: never a panic).
pub(crate) fn set_contextless_error(e: &Error) {
    let _ = CONTEXTLESS_ERROR.try_with(|c| *c.borrow_mut() = to_cstring(&e.message));
}

/// Pointer to this thread's last context-less message; valid until the next such failure on
/// this thread ("" during the thread's teardown).
pub(crate) fn contextless_error_ptr() -> *const std::ffi::c_char {
    CONTEXTLESS_ERROR
        .try_with(|c| c.borrow().as_ptr())
        .unwrap_or(c"".as_ptr())
}
