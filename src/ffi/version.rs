//! Library version, for run-time checks against the header a program was compiled with.

use std::ffi::c_char;

pub const RTA_VERSION_MAJOR: u32 = 0;
pub const RTA_VERSION_MINOR: u32 = 1;
pub const RTA_VERSION_PATCH: u32 = 0;

/// The library's version as "MAJOR.MINOR.PATCH" (static storage; never NULL). Compare with the
/// `RTA_VERSION_*` macros to detect a header/library mismatch.
#[no_mangle]
pub extern "C" fn rta_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr() as *const c_char
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn macros_match_the_crate_version() {
        let v = format!("{RTA_VERSION_MAJOR}.{RTA_VERSION_MINOR}.{RTA_VERSION_PATCH}");
        assert_eq!(v, env!("CARGO_PKG_VERSION"));
        let s = unsafe { std::ffi::CStr::from_ptr(rta_version()) };
        assert_eq!(s.to_str().unwrap(), v);
    }
}
