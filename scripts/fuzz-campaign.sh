#!/usr/bin/env bash
# A long libFuzzer campaign outside CI: many seeds, a fixed number of executions each, the
# corpora merged into fuzz/corpus/campaign.pack (which CI's fixed-seed step replays).
#
# usage: scripts/fuzz-campaign.sh FIRST_SEED LAST_SEED [RUNS_PER_SEED]   (default 100000)
#
# Each seed starts from the seed corpus; its crash inputs go to target/fuzz/campaign/art-SEED/
# and its log to target/fuzz/campaign/log-SEED.txt. A summary line per seed (status,
# executions) goes to target/fuzz/campaign/summary.txt; the total is printed at the end.
# Turn each crash into a test in tests/fuzz_regressions.rs, fix it, and run again.
set -euo pipefail

[[ $# -ge 2 && "$1" =~ ^[0-9]+$ && "$2" =~ ^[0-9]+$ ]] ||
    { echo "usage: $0 FIRST_SEED LAST_SEED [RUNS_PER_SEED]" >&2; exit 2; }
first=$1 last=$2 runs=${3:-100000}

root=$(cd -- "$(dirname -- "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
out="$root/target/fuzz/campaign"
mkdir -p "$out/merged"
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked >&2
cargo fuzz build --sanitizer none -a --target-dir target/fuzz c_api >&2
bin="$root/target/fuzz/x86_64-unknown-linux-gnu/release/c_api"

total=0 crashes=0
for s in $(seq "$first" "$last"); do
    corpus="$out/corpus-$s"
    mkdir -p "$corpus" "$out/art-$s"
    set +e
    "$bin" "$corpus" fuzz/corpus/c_api -seed="$s" -runs="$runs" -timeout=30 \
        -print_final_stats=1 -artifact_prefix="$out/art-$s/" >"$out/log-$s.txt" 2>&1
    status=$?
    set -e
    execs=$(grep -Eo 'stat::number_of_executed_units: *[0-9]+' "$out/log-$s.txt" |
        grep -Eo '[0-9]+$' || echo 0)
    total=$((total + execs))
    [[ $status -eq 0 ]] || crashes=$((crashes + 1))
    echo "seed $s status $status executions $execs" | tee -a "$out/summary.txt"
    "$bin" -merge=1 "$out/merged" "$corpus" >"$out/merge-$s.txt" 2>&1
    rm -rf "$corpus"
done
cargo build --release --manifest-path fuzz/Cargo.toml --bin fixed_seed >&2
fuzz/target/release/fixed_seed --pack fuzz/corpus/campaign.pack "$out/merged"
echo "campaign: seeds $first..$last, $total executions, $crashes seeds with a crash"
