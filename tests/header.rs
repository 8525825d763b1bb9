//! `include/rtanim.h` must be exactly what cbindgen generates from the sources now.
//! Regenerate with `RTANIM_BLESS=1 cargo test --test header`.

use std::path::Path;

#[test]
fn header_is_current() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(root.join("cbindgen.toml")).expect("cbindgen.toml");
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_src(root.join("src/ffi/mod.rs"))
        .with_config(config)
        .generate()
        .expect("cbindgen failed")
        .write(&mut generated);
    let path = root.join("include/rtanim.h");
    if std::env::var_os("RTANIM_BLESS").is_some() {
        std::fs::write(&path, &generated).expect("write header");
        return;
    }
    let committed = std::fs::read(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "include/rtanim.h is stale: regenerate it with `RTANIM_BLESS=1 cargo test --test header` and commit it"
    );
}

/// Only the C API's names reach the header: internal Rust constants must not leak as macros
/// that would clash in users' code (as `WIDTH` once did with a C example).
#[test]
fn header_exports_only_prefixed_names() {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("include/rtanim.h"))
            .unwrap();
    for line in text.lines() {
        let name = if let Some(rest) = line.strip_prefix("#define ") {
            rest.split_whitespace().next()
        } else if let Some(pointer) = line
            .strip_prefix("typedef")
            .and_then(|l| l.split_once("(*"))
        {
            // A function pointer type: `typedef R (*Name)(args);`.
            pointer.1.split(')').next()
        } else if line.starts_with("typedef") {
            line.trim_end_matches(';').split_whitespace().last()
        } else {
            None
        };
        if let Some(n) = name.filter(|n| !n.is_empty() && *n != "{" && *n != "RTANIM_H") {
            assert!(
                n.starts_with("RTA_") || n.starts_with("Rta"),
                "unprefixed name in the header: {line}"
            );
        }
    }
}
