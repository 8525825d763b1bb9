//! Gives the shared library its SONAME on Linux, `librtanim.so.MAJOR`: programs linked against
//! it record the major version, within which the C API only grows, and `make install` lays out
//! the versioned names (`librtanim.so.MAJOR.MINOR.PATCH`, `.so.MAJOR`, `.so`).

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
        let major = std::env::var("CARGO_PKG_VERSION_MAJOR").unwrap_or_else(|_| "0".into());
        println!("cargo:rustc-cdylib-link-arg=-Wl,-soname,librtanim.so.{major}");
    }
}
