//! Fuzz target: bytes become a sequence of C API calls (`fuzz/program.rs` decodes and runs
//! them with invariant checks); any broken invariant panics, which libFuzzer reports as a crash.
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "../program.rs"]
mod program;

fuzz_target!(|data: &[u8]| {
    program::run_bytes(data);
});
