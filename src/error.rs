//! Errors of the safe API. Each carries the status the C API returns and a readable message.

use std::fmt;

/// Outcome class of a failed call; the numbering is the C API's `RtaStatus`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Status {
    InvalidArgument = 1,
    InvalidOperation = 2,
    OutOfMemory = 3,
    UnknownId = 4,
    Internal = 5,
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Error {
    pub status: Status,
    pub message: String,
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn new(status: Status, message: impl Into<String>) -> Self {
        Self {
            status,
            message: message.into(),
        }
    }
    pub fn invalid_argument(message: impl Into<String>) -> Self {
        Self::new(Status::InvalidArgument, message)
    }
    pub fn invalid_operation(message: impl Into<String>) -> Self {
        Self::new(Status::InvalidOperation, message)
    }
    pub fn out_of_memory(message: impl Into<String>) -> Self {
        Self::new(Status::OutOfMemory, message)
    }
    pub fn unknown_id(message: impl Into<String>) -> Self {
        Self::new(Status::UnknownId, message)
    }

    /// The `Internal` error for a panic caught in `what` (its payload's text when it has one).
    pub(crate) fn from_panic(what: &str, payload: Box<dyn std::any::Any + Send>) -> Self {
        let text = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".into());
        Self::new(
            Status::Internal,
            format!("internal error in {what} (please report): {text}"),
        )
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}: {}", self.status, self.message)
    }
}

impl std::error::Error for Error {}

impl From<std::collections::TryReserveError> for Error {
    fn from(e: std::collections::TryReserveError) -> Self {
        Self::out_of_memory(format!("allocation failed: {e}"))
    }
}

// ----- fallible allocation -----------------------------------------------------------------
//
// Every buffer whose size grows with the input (builds, refits, frames) is allocated through
// these, so that a failed allocation becomes `Status::OutOfMemory` at the entry point instead of
// aborting the process. Small fixed-size allocations stay infallible.

/// An empty vector with room for exactly `n` elements.
pub(crate) fn try_vec<T>(n: usize) -> Result<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(n)?;
    Ok(v)
}

/// `v` holding `n` copies of `x`, in the memory it has (grown fallibly when too small):
/// buffers reused from one build to the next.
pub(crate) fn try_refill<T: Copy>(v: &mut Vec<T>, n: usize, x: T) -> Result<()> {
    v.clear();
    v.try_reserve(n)?;
    v.resize(n, x);
    Ok(())
}

/// A copy of `s` (exact capacity).
pub(crate) fn try_copy<T: Clone>(s: &[T]) -> Result<Vec<T>> {
    let mut v = try_vec(s.len())?;
    v.extend_from_slice(s);
    Ok(v)
}

/// `v.push(x)`, growing the vector fallibly (amortised doubling, as `push`).
#[inline]
pub(crate) fn try_push<T>(v: &mut Vec<T>, x: T) -> Result<()> {
    if v.len() == v.capacity() {
        v.try_reserve(1)?;
    }
    v.push(x);
    Ok(())
}
