#!/usr/bin/env bash
# CI's fuzz step: a fixed seed and a fixed number of executions, the same inputs on every run
# (fuzz/fixed_seed.rs says why libFuzzer's -seed and -runs are not enough for this target).
#
# usage: scripts/fuzz-fixed.sh [RUNS] [SEED]     (defaults 20000 and 1: about a minute here)
#
# Replays the seed corpus (fuzz/corpus/c_api/) and the campaign corpus
# (fuzz/corpus/campaign.pack, the inputs kept by scripts/fuzz-campaign.sh), then RUNS inputs
# mutated from them with SEED; every input runs the checked program of fuzz/program.rs, with
# debug assertions on. Exits non-zero on the first broken invariant and names its input
# (written to target/fuzz/artifacts/c_api/).
set -euo pipefail

runs=${1:-20000}
seed=${2:-1}
[[ "$runs" =~ ^[0-9]+$ && "$seed" =~ ^[0-9]+$ ]] || { echo "usage: $0 [RUNS] [SEED]" >&2; exit 2; }

root=$(cd -- "$(dirname -- "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"

if ! command -v c++ >/dev/null && ! command -v g++ >/dev/null; then
    # libfuzzer-sys, a dependency of the fuzz crate, compiles libFuzzer (C++).
    command -v apt-get >/dev/null || { echo "fuzz-fixed.sh: no C++ compiler" >&2; exit 1; }
    apt-get update -qq && apt-get install -y -qq g++ >&2
fi
cargo build --release --manifest-path fuzz/Cargo.toml --bin fixed_seed >&2
inputs=(fuzz/corpus/c_api)
[[ -f fuzz/corpus/campaign.pack ]] && inputs+=(fuzz/corpus/campaign.pack)
fuzz/target/release/fixed_seed "$seed" "$runs" "${inputs[@]}"
