//! Compiles the C examples in `c_examples/` against librtanim and runs them.
//!
//! Each example checks its own results and exits non-zero on a mismatch, so
//! this test only has to build it, run it and look at the exit status.
//!
//! Which library: `cargo test` builds the package's lib target with every
//! crate type in Cargo.toml, so `librtanim.a` exists, but as a dependency
//! of the tests it is left in `target/<profile>/deps/` and not copied up to
//! `target/<profile>/` (only `cargo build` does that).  The test links that
//! `deps/librtanim.a`, which this very run compiled from the current
//! sources.  If it is missing, the test runs `cargo build --lib` for the
//! same profile directory and links `target/<profile>/librtanim.a`.
//!
//! The mesh runs read `bunny.off` and `armadillo.off` from `$RTANIM_SCENES`,
//! default `../shared/scenes` beside the crate; a missing mesh fails the test.

#![cfg(unix)]

use std::collections::HashMap;
use std::ffi::OsString;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Mutex, OnceLock};
use std::thread;
use std::time::{Duration, Instant};

/// The flags the examples promise to build with.
const CFLAGS: &[&str] = &["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2"];
/// What a Rust staticlib needs from the C runtime on Unix.
const LIBS: &[&str] = &["-lpthread", "-ldl", "-lm"];
/// Far above the examples' run times (about 2 s), to turn a hang into a failure.
const RUN_TIMEOUT: Duration = Duration::from_secs(300);

fn crate_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `target/<profile>`: this executable is `target/<profile>/deps/c_examples-<hash>`.
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("path of the test executable");
    exe.parent()
        .and_then(Path::parent)
        .unwrap_or_else(|| panic!("unexpected test executable location {}", exe.display()))
        .to_path_buf()
}

/// Scratch space for executables, outputs and logs, under `target/tmp`.
fn work_dir() -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("c_examples");
    fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    dir
}

fn static_lib() -> &'static Path {
    static LIB: OnceLock<PathBuf> = OnceLock::new();
    LIB.get_or_init(|| {
        let profile = profile_dir();
        let fresh = profile.join("deps").join("librtanim.a");
        if fresh.is_file() {
            return fresh;
        }
        // Not built by this run (another cargo layout?): build it ourselves.
        // Cargo does not hold its build lock while tests run, so this is safe.
        let cargo = std::env::var_os("CARGO").unwrap_or_else(|| OsString::from("cargo"));
        let mut cmd = Command::new(cargo);
        cmd.current_dir(crate_root()).args(["build", "--lib"]);
        match profile.file_name().and_then(|n| n.to_str()) {
            Some("debug") => {}
            Some("release") => {
                cmd.arg("--release");
            }
            Some(other) => {
                cmd.args(["--profile", other]);
            }
            None => panic!("cannot tell the profile from {}", profile.display()),
        }
        let status = cmd.status().expect("running cargo build --lib");
        assert!(status.success(), "cargo build --lib failed: {status}");
        let built = profile.join("librtanim.a");
        assert!(
            built.is_file(),
            "cargo build --lib did not produce {}",
            built.display()
        );
        built
    })
}

/// The host triple, which the `cc` crate needs outside a build script.
fn host_triple() -> Option<String> {
    let rustc = std::env::var_os("RUSTC").unwrap_or_else(|| OsString::from("rustc"));
    let out = Command::new(rustc).arg("-vV").output().ok()?;
    String::from_utf8(out.stdout)
        .ok()?
        .lines()
        .find_map(|l| l.strip_prefix("host: ").map(str::to_owned))
}

/// The system C compiler as the `cc` crate finds it (honouring CC and
/// CFLAGS), or plain `cc` if that fails.
fn c_compiler() -> Command {
    let tool = host_triple().and_then(|host| {
        cc::Build::new()
            .target(&host)
            .host(&host)
            .opt_level(2)
            .debug(false)
            .cargo_metadata(false)
            .cargo_warnings(false)
            .out_dir(work_dir())
            .try_get_compiler()
            .ok()
    });
    match tool {
        Some(tool) => tool.to_command(),
        None => Command::new("cc"),
    }
}

/// Compiles `c_examples/<name>.c` once per test run and returns the executable.
fn example(name: &str) -> PathBuf {
    static BUILT: OnceLock<Mutex<HashMap<String, PathBuf>>> = OnceLock::new();
    let mut built = BUILT
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    if let Some(exe) = built.get(name) {
        return exe.clone();
    }
    let root = crate_root();
    let header = root.join("include").join("rtanim.h");
    assert!(header.is_file(), "{} is missing", header.display());
    let lib = static_lib();
    let exe = work_dir().join(name);
    let mut cmd = c_compiler();
    cmd.args(CFLAGS)
        .arg("-I")
        .arg(root.join("include"))
        .arg(root.join("c_examples").join(format!("{name}.c")))
        .arg(lib)
        .args(LIBS)
        .arg("-o")
        .arg(&exe);
    // Program and arguments only: the Debug form would also list the environment.
    let line = std::iter::once(cmd.get_program())
        .chain(cmd.get_args())
        .map(|a| a.to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join(" ");
    println!("compiling {name}: {line}");
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run the C compiler ({line}): {e}"));
    assert!(
        out.status.success(),
        "compiling {name}.c failed ({}):\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    built.insert(name.to_owned(), exe.clone());
    exe
}

/// Runs an example with a time limit, prints its output and fails the test
/// on a non-zero exit status.  `tag` names the run's log files.
fn run(name: &str, tag: &str, args: &[&Path]) {
    let exe = example(name);
    let dir = work_dir();
    let out_path = dir.join(format!("{tag}.stdout"));
    let err_path = dir.join(format!("{tag}.stderr"));
    // Output goes to files: nothing to drain while waiting on the child.
    let mut child = Command::new(&exe)
        .args(args)
        .current_dir(&dir)
        .stdin(Stdio::null())
        .stdout(fs::File::create(&out_path).expect("stdout log"))
        .stderr(fs::File::create(&err_path).expect("stderr log"))
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {}: {e}", exe.display()));
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("waiting for the example") {
            break status;
        }
        if start.elapsed() > RUN_TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{tag}: no exit after {RUN_TIMEOUT:?}; killed");
        }
        thread::sleep(Duration::from_millis(20));
    };
    let stdout = fs::read_to_string(&out_path).unwrap_or_default();
    let stderr = fs::read_to_string(&err_path).unwrap_or_default();
    println!(
        "---- {tag} ({:.2} s) ----\n{stdout}{stderr}",
        start.elapsed().as_secs_f64()
    );
    assert!(
        status.success(),
        "{tag} failed ({status}):\n{stdout}{stderr}"
    );
}

fn scene(file: &str) -> PathBuf {
    let dir = std::env::var_os("RTANIM_SCENES")
        .map(PathBuf::from)
        .unwrap_or_else(|| crate_root().join("..").join("shared").join("scenes"));
    let path = dir.join(file);
    assert!(
        path.is_file(),
        "{} not found: this test needs the shared meshes. Run it as c_examples/README.md says: \
         RTANIM_SCENES=/path/to/scenes cargo test --test c_examples -- --nocapture \
         (default path: ../shared/scenes beside the crate)",
        path.display()
    );
    path
}

/// Checks that `path` is a binary PPM of the examples' fixed size.
fn check_ppm(path: &Path) {
    let data = fs::read(path).unwrap_or_else(|e| panic!("{} was not written: {e}", path.display()));
    let header = b"P6\n512 512\n255\n";
    assert!(
        data.starts_with(header),
        "{} has an unexpected header",
        path.display()
    );
    assert_eq!(
        data.len(),
        header.len() + 3 * 512 * 512,
        "{} has the wrong size",
        path.display()
    );
}

fn render(tag: &str, mesh: Option<&Path>) {
    let ppm = work_dir().join(format!("{tag}.ppm"));
    let _ = fs::remove_file(&ppm);
    let builtin = Path::new("--builtin");
    run("render", tag, &[mesh.unwrap_or(builtin), &ppm]);
    check_ppm(&ppm);
}

#[test]
fn minimal() {
    run("minimal", "minimal", &[]);
}

#[test]
fn render_builtin_scene() {
    render("render_builtin", None);
}

#[test]
fn render_bunny() {
    render("render_bunny", Some(&scene("bunny.off")));
}

#[test]
fn render_armadillo() {
    render("render_armadillo", Some(&scene("armadillo.off")));
}

#[test]
fn animate() {
    run("animate", "animate", &[]);
}
