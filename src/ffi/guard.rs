//! The panic boundary and error reporting shared by every entry point.

use std::panic::{catch_unwind, AssertUnwindSafe};

use super::context::RtaContext;
use super::messages::set_contextless_error;
use super::status::RtaStatus;
use crate::error::{Error, Result};

/// Runs an entry point's body: resolves `ctx` (NULL is an error), catches panics, and records
/// the message of any failure where `rta_last_error` finds it.
pub(crate) fn with_context(
    ctx: *const RtaContext,
    body: impl FnOnce(&RtaContext) -> Result<()>,
) -> RtaStatus {
    // SAFETY: a non-null `ctx` must come from `rta_context_new` and not be freed yet (the C
    // API's contract); that cannot be checked, only NULL can.
    let Some(c) = (unsafe { ctx.as_ref() }) else {
        set_contextless_error(&Error::invalid_argument("context is NULL"));
        return RtaStatus::RTA_ERROR_INVALID_ARGUMENT;
    };
    let outcome = catch_unwind(AssertUnwindSafe(|| body(c)))
        .unwrap_or_else(|p| Err(Error::from_panic("the call", p)));
    match outcome {
        Ok(()) => RtaStatus::RTA_OK,
        Err(e) => {
            // Inside the boundary too: recording the message touches thread-locals, which a
            // call made during the thread's teardown may find gone.
            let _ = catch_unwind(AssertUnwindSafe(|| c.set_error(&e)));
            let status = e.status.into();
            c.report(status);
            status
        }
    }
}

/// Runs a body that has no context (context creation), with the same panic boundary.
pub(crate) fn without_context<T>(body: impl FnOnce() -> Result<T>) -> Option<T> {
    let outcome = catch_unwind(AssertUnwindSafe(body))
        .unwrap_or_else(|p| Err(Error::from_panic("the call", p)));
    outcome.map_err(|e| set_contextless_error(&e)).ok()
}

/// Fails with a message naming `what` when `p` is NULL.
pub(crate) fn non_null<T>(p: *const T, what: &str) -> Result<()> {
    if p.is_null() {
        Err(Error::invalid_argument(format!("{what} is NULL")))
    } else {
        Ok(())
    }
}

/// Checks a C array of `count` elements: non-null, aligned for `T`, and a byte size the
/// address space can hold.
pub(crate) fn check_array<T>(p: *const T, count: usize, what: &str) -> Result<()> {
    if count == 0 {
        return Ok(());
    }
    non_null(p, what)?;
    check_size::<T>(count, what)?;
    if !(p as usize).is_multiple_of(std::mem::align_of::<T>()) {
        return Err(Error::invalid_argument(format!(
            "{what} is not aligned for its element type"
        )));
    }
    Ok(())
}

/// Fails when the byte ranges of an input and an output array overlap: Rust may not hold a
/// shared and a mutable view of the same memory. Call before making the slices.
pub(crate) fn check_disjoint<A, B>(
    a: *const A,
    na: usize,
    b: *const B,
    nb: usize,
    what: &str,
) -> Result<()> {
    let (a0, b0) = (a as usize, b as usize);
    let a1 = a0.saturating_add(na.saturating_mul(std::mem::size_of::<A>()));
    let b1 = b0.saturating_add(nb.saturating_mul(std::mem::size_of::<B>()));
    if na > 0 && nb > 0 && a0 < b1 && b0 < a1 {
        return Err(Error::invalid_argument(format!("{what} overlap")));
    }
    Ok(())
}

/// A slice of `count` elements from C, after [`check_array`]. `count == 0` gives an empty
/// slice whatever the pointer.
///
/// # Safety
/// A non-null `p` must point to `count` readable, initialised elements that stay valid and
/// unmodified for the returned lifetime.
pub(crate) unsafe fn c_slice<'a, T>(p: *const T, count: usize, what: &str) -> Result<&'a [T]> {
    if count == 0 {
        return Ok(&[]);
    }
    check_array(p, count, what)?;
    // SAFETY: non-null, aligned, size representable; validity is the caller's contract.
    Ok(unsafe { std::slice::from_raw_parts(p, count) })
}

/// Mutable counterpart of [`c_slice`].
///
/// # Safety
/// As [`c_slice`], and the memory must be writable and not aliased during the call.
pub(crate) unsafe fn c_slice_mut<'a, T>(
    p: *mut T,
    count: usize,
    what: &str,
) -> Result<&'a mut [T]> {
    if count == 0 {
        return Ok(&mut []);
    }
    check_array(p as *const T, count, what)?;
    // SAFETY: as above.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, count) })
}

fn check_size<T>(count: usize, what: &str) -> Result<()> {
    match count.checked_mul(std::mem::size_of::<T>()) {
        Some(b) if b <= isize::MAX as usize => Ok(()),
        _ => Err(Error::invalid_argument(format!(
            "{what}: count {count} overflows the address space"
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlapping_arrays_are_rejected() {
        let buf = [0u32; 16];
        let p = buf.as_ptr();
        assert!(check_disjoint(p, 8, unsafe { p.add(8) }, 8, "x").is_ok());
        assert!(check_disjoint(p, 9, unsafe { p.add(8) }, 8, "x").is_err());
        assert!(check_disjoint(unsafe { p.add(4) }, 2, p, 16, "x").is_err());
        assert!(check_disjoint(p, 0, p, 16, "x").is_ok());
    }

    #[test]
    fn arrays_are_checked_for_null_alignment_and_size() {
        assert!(check_array::<u32>(std::ptr::null(), 1, "a").is_err());
        let buf = [0u32; 4];
        let odd = (buf.as_ptr() as usize + 1) as *const u32;
        assert!(check_array(odd, 1, "a").is_err());
        assert!(check_array(buf.as_ptr(), usize::MAX / 2, "a").is_err());
        assert!(check_array(buf.as_ptr(), 4, "a").is_ok());
    }
}
