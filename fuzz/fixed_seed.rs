//! CI's fuzz step: a fixed number of inputs from a fixed seed, the same inputs on every run.
//!
//! libFuzzer with `-seed` and `-runs` is not deterministic for this target: its coverage
//! guidance keeps the inputs that reach new code, and the library's thread pools (rayon's
//! work stealing, asynchronous rebuilds finishing before or after the next frame) reach
//! different code from run to run, so the same seed grows a different corpus (measured: the
//! five seed inputs alone gave 2,857 and 2,860 coverage points in two runs). This runner
//! needs no coverage: it replays the seed corpus and the campaign corpus (inputs kept from
//! long libFuzzer campaigns, which carry their coverage), then mutates them with its own
//! seeded generator (bit flips, interesting bytes, inserts, erases, splices). A red run
//! always means a regression; a green one always means the same inputs passed.
//!
//! usage: fixed_seed SEED RUNS FILE_OR_DIR...   (a file `*.pack` holds length-prefixed inputs)
//!        fixed_seed --pack OUT.pack FILE_OR_DIR...  (writes such a pack; for the campaign)
//!
//! A failing input is written to `target/fuzz/artifacts/c_api/fixed-SEED-RUN` and named.

#[allow(dead_code)] // the libFuzzer target and the tests use other parts
#[path = "program.rs"]
mod program;

use std::panic;
use std::path::{Path, PathBuf};

use program::Rng;

/// Longest input the mutator makes (libFuzzer grows its own to a few hundred bytes).
const MAX_LEN: usize = 4096;

/// Bytes the decoder gives meaning to: small counts and op codes, the ends of the ranges,
/// and the special floats (208 + index, see `program::decode`).
const INTERESTING: [u8; 12] = [0, 1, 2, 3, 0x7f, 0x80, 0xfe, 0xff, 208, 210, 215, 230];

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() >= 3 && args[1] == "--pack" {
        let mut pool = Vec::new();
        for a in &args[3..] {
            read_inputs(Path::new(a), &mut pool);
        }
        let mut out = Vec::new();
        for input in &pool {
            out.extend_from_slice(&(input.len() as u32).to_le_bytes());
            out.extend_from_slice(input);
        }
        std::fs::write(&args[2], out).unwrap_or_else(|e| panic!("{}: {e}", args[2]));
        println!("{} inputs packed into {}", pool.len(), args[2]);
        return;
    }
    if args.len() < 4 {
        eprintln!("usage: {} SEED RUNS FILE_OR_DIR...", args[0]);
        std::process::exit(2);
    }
    let (Ok(seed), Ok(runs)) = (args[1].parse::<u64>(), args[2].parse::<u64>()) else {
        eprintln!("SEED and RUNS are numbers");
        std::process::exit(2);
    };
    let mut pool = Vec::new();
    for a in &args[3..] {
        read_inputs(Path::new(a), &mut pool);
    }
    if pool.is_empty() {
        eprintln!("no inputs in {:?}", &args[3..]);
        std::process::exit(2);
    }
    // A panic is reported once, with its input, below.
    panic::set_hook(Box::new(|info| eprintln!("{info}")));
    let mut total = program::Stats::default();
    for (i, input) in pool.iter().enumerate() {
        total += &check(input, &format!("corpus-{i}"));
    }
    let mut rng = Rng(seed);
    for run in 0..runs {
        let input = mutate(&pool, &mut rng);
        total += &check(&input, &format!("{seed}-{run}"));
    }
    println!(
        "executions: {} ({} corpus inputs, {runs} mutated from seed {seed})",
        pool.len() as u64 + runs,
        pool.len()
    );
    // What the inputs reached, so that a run shows the checks had something to check.
    println!("{total:?}");
}

/// Runs one input; on a broken invariant writes it out, says how to replay it, and exits 1.
fn check(input: &[u8], name: &str) -> program::Stats {
    if let Ok(stats) = panic::catch_unwind(|| program::run_bytes(input)) {
        return stats;
    }
    let dir = PathBuf::from("target/fuzz/artifacts/c_api");
    let path = dir.join(format!("fixed-{name}"));
    let written = std::fs::create_dir_all(&dir).and_then(|_| std::fs::write(&path, input));
    match written {
        Ok(()) => eprintln!(
            "fixed_seed: input {name} broke an invariant: {} (replay: cargo fuzz run \
             --sanitizer none -a --target-dir target/fuzz c_api {})",
            path.display(),
            path.display()
        ),
        Err(e) => eprintln!("fixed_seed: input {name} broke an invariant ({e} writing it)"),
    }
    std::process::exit(1);
}

/// The inputs of a file, a `.pack` of length-prefixed inputs, or a directory of files (in
/// name order, so that the pool is the same everywhere).
fn read_inputs(path: &Path, out: &mut Vec<Vec<u8>>) {
    if path.is_dir() {
        let mut names: Vec<PathBuf> = std::fs::read_dir(path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        names.sort();
        for n in names {
            read_inputs(&n, out);
        }
        return;
    }
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    if path.extension().is_some_and(|x| x == "pack") {
        out.extend(unpack(&bytes));
    } else {
        out.push(bytes);
    }
}

/// Inputs stored as a 4-byte little-endian length followed by that many bytes, repeated.
fn unpack(mut bytes: &[u8]) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    while bytes.len() >= 4 {
        let n = u32::from_le_bytes(bytes[..4].try_into().unwrap()) as usize;
        let body = &bytes[4..];
        let n = n.min(body.len());
        out.push(body[..n].to_vec());
        bytes = &body[n..];
    }
    out
}

/// A corpus input with one to four mutations.
fn mutate(pool: &[Vec<u8>], rng: &mut Rng) -> Vec<u8> {
    let pick = |rng: &mut Rng, n: usize| (rng.u64() % n.max(1) as u64) as usize;
    let mut x = pool[pick(rng, pool.len())].clone();
    for _ in 0..1 + pick(rng, 4) {
        let len = x.len();
        match pick(rng, 8) {
            0 if len > 0 => {
                let i = pick(rng, len);
                x[i] ^= 1 << pick(rng, 8);
            }
            1 if len > 0 => {
                let i = pick(rng, len);
                x[i] = rng.u64() as u8;
            }
            2 if len > 0 => {
                let i = pick(rng, len);
                x[i] = INTERESTING[pick(rng, INTERESTING.len())];
            }
            3 if len > 0 => {
                let i = pick(rng, len);
                x[i] = x[i].wrapping_add(pick(rng, 9) as u8).wrapping_sub(4);
            }
            4 => {
                let at = pick(rng, len + 1);
                let n = 1 + pick(rng, 8);
                let run: Vec<u8> = (0..n).map(|_| rng.u64() as u8).collect();
                x.splice(at..at, run);
            }
            5 if len > 1 => {
                let at = pick(rng, len);
                let n = (1 + pick(rng, 16)).min(len - at);
                x.drain(at..at + n);
            }
            6 => {
                // Splice: a chunk of another input, inserted or written over.
                let other = &pool[pick(rng, pool.len())];
                if !other.is_empty() {
                    let from = pick(rng, other.len());
                    let n = (1 + pick(rng, 64)).min(other.len() - from);
                    let at = pick(rng, len + 1);
                    let chunk = other[from..from + n].to_vec();
                    if rng.u64() & 1 == 0 {
                        x.splice(at..at, chunk);
                    } else {
                        let end = (at + n).min(len);
                        x.splice(at..end, chunk);
                    }
                }
            }
            _ if len > 1 => {
                // Duplicate a chunk of the input itself (repeats an operation).
                let from = pick(rng, len);
                let n = (1 + pick(rng, 32)).min(len - from);
                let chunk = x[from..from + n].to_vec();
                let at = pick(rng, len + 1);
                x.splice(at..at, chunk);
            }
            _ => x.push(rng.u64() as u8),
        }
        x.truncate(MAX_LEN);
    }
    x
}
