//! `RtaStatus`: the outcome of every C API call, from the safe API's `Status`.

use crate::error::Status;

/// Outcome of a C API call.
#[allow(non_camel_case_types)]
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RtaStatus {
    RTA_OK = 0,
    RTA_ERROR_INVALID_ARGUMENT = 1,
    RTA_ERROR_INVALID_OPERATION = 2,
    RTA_ERROR_OUT_OF_MEMORY = 3,
    RTA_ERROR_UNKNOWN_ID = 4,
    RTA_ERROR_INTERNAL = 5,
}

impl From<Status> for RtaStatus {
    fn from(s: Status) -> Self {
        match s {
            Status::InvalidArgument => RtaStatus::RTA_ERROR_INVALID_ARGUMENT,
            Status::InvalidOperation => RtaStatus::RTA_ERROR_INVALID_OPERATION,
            Status::OutOfMemory => RtaStatus::RTA_ERROR_OUT_OF_MEMORY,
            Status::UnknownId => RtaStatus::RTA_ERROR_UNKNOWN_ID,
            Status::Internal => RtaStatus::RTA_ERROR_INTERNAL,
        }
    }
}
