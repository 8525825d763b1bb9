#!/usr/bin/env bash
# Fuzzes the C API for a bounded time with cargo-fuzz and libFuzzer, on the stable toolchain.
#
# usage: scripts/fuzz.sh [SECONDS]        (default 60; the first build adds ~4 minutes)
#
# The target (fuzz/fuzz_targets/c_api.rs) turns bytes into a sequence of rta_* calls and checks
# invariants on every result (fuzz/program.rs says which). This script:
# - installs cargo-fuzz (`cargo install cargo-fuzz --locked`) and a C++ compiler (libFuzzer is
#   C++, built by the libfuzzer-sys crate) if they are missing;
# - builds with `--sanitizer none`: the sanitizers need a nightly compiler, but libFuzzer's
#   coverage instrumentation (`-Cpasses=sancov-module`) is a stable codegen option, so no
#   nightly and no RUSTC_BOOTSTRAP are needed; debug assertions are on (`-a`), so overflow in
#   the library panics and is found;
# - seeds libFuzzer with fuzz/corpus/c_api/ (read only) and lets the corpus grow in a
#   temporary directory ($FUZZ_CORPUS instead, to keep it between runs), never in the repo;
# - writes crash inputs to target/fuzz/artifacts/c_api/, prints the number of executions from
#   libFuzzer's final statistics, and exits non-zero on a crash. Turn a crash into a test in
#   tests/fuzz_regressions.rs (RTANIM_FUZZ_LOG=1 on a replay prints its calls).
#
# Environment: RTANIM_FUZZ_IGNORE=check,... skips named checks while a reported bug is open
# (see fuzz/program.rs); FUZZ_ARGS adds libFuzzer options (say, "-seed=1").
set -euo pipefail

seconds=${1:-60}
[[ "$seconds" =~ ^[0-9]+$ && "$seconds" -gt 0 ]] || { echo "usage: $0 [SECONDS]" >&2; exit 2; }

root=$(cd -- "$(dirname -- "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
target=c_api
target_dir="$root/target/fuzz"
artifacts="$target_dir/artifacts/$target/"
seeds="$root/fuzz/corpus/$target"

log() { printf 'fuzz.sh: %s\n' "$*" >&2; }

if ! command -v c++ >/dev/null && ! command -v g++ >/dev/null; then
    command -v apt-get >/dev/null || { log "no C++ compiler and no apt-get to install one"; exit 1; }
    log "installing g++ (libFuzzer is C++)"
    apt-get update -qq && apt-get install -y -qq g++ >&2
fi
if ! cargo fuzz --version >/dev/null 2>&1; then
    log "installing cargo-fuzz"
    cargo install cargo-fuzz --locked >&2
fi
log "$(rustc --version), $(cargo fuzz --version)"

work=$(mktemp -d "${TMPDIR:-/tmp}/fuzz-corpus.XXXXXX")
trap 'rm -rf -- "$work"' EXIT
corpus=${FUZZ_CORPUS:-$work/corpus}
mkdir -p "$corpus" "$artifacts"

log "building $target"
cargo fuzz build --sanitizer none -a --target-dir "$target_dir" "$target" >&2

log "running $target for $seconds s (corpus $corpus, seeds $seeds)"
set +e
# shellcheck disable=SC2086 # FUZZ_ARGS is a list of options
cargo fuzz run --sanitizer none -a --target-dir "$target_dir" "$target" "$corpus" "$seeds" -- \
    -max_total_time="$seconds" -timeout=30 -print_final_stats=1 \
    -artifact_prefix="$artifacts" ${FUZZ_ARGS:-} 2>&1 | tee "$work/log" | grep -E '^(#[0-9]+ +(INITED|DONE|pulse))|panicked|^op [0-9]+:|Test unit written|SUMMARY' >&2
status=${PIPESTATUS[0]}
set -e

execs=$(grep -Eo 'stat::number_of_executed_units: *[0-9]+' "$work/log" | tail -n 1 | grep -Eo '[0-9]+$' || true)
echo "executions: ${execs:-unknown}"
if [[ $status -ne 0 ]]; then
    crash=$(grep -Eo 'Test unit written to .*' "$work/log" | tail -n 1 | sed 's/Test unit written to //')
    log "libFuzzer found a crash (exit status $status)${crash:+: $crash}"
    log "replay: cargo fuzz run --sanitizer none -a --target-dir $target_dir $target ${crash:-<input>}"
    exit 1
fi
log "no crash"
