#!/usr/bin/env bash
# Benchmark rtanim against Intel Embree 3 on the same rays: bench/embree_vs_rtanim.c.
#
# Usage: scripts/bench-embree.sh [--quick] [extra args for the bench program]
#   --quick   3 runs, 256x256 image, 4 bunny copies: under a minute on the 2-core machines
#   extra     passed on, e.g. --runs 9, --only bunny,tiled, --accel bvh,kd,grid (any of bvh, kd,
#             grid; default bvh,kd), --robust, --verbose, --ppm DIR (bench/README.md lists them)
#
# Installs Debian's libembree-dev (Embree 3.13.5) when /usr/include/embree3/rtcore.h is missing
# (needs root, as on the project machines), builds the release library, compiles the bench
# against target/release/librtanim.a, finds the meshes with scripts/scenes.sh and runs it.
# rtanim's rows come in groups, BVH, kd-tree and (with --accel bvh,kd,grid) grid, on the same
# rays as one Embree measurement; the grid adds rows without macrocells and without mailboxing.
# The Markdown tables go to stdout and to target/bench/embree-vs-rtanim[-quick].md; progress
# goes to stderr. CARGO_TARGET_DIR, when set, replaces target/ in these paths. A benchmark, never a test: it exits non-zero only if something fails to
# build or run, never because of a timing.
set -euo pipefail
cd "$(dirname "$0")/.."

log() { printf 'bench-embree.sh: %s\n' "$*" >&2; }

need_apt=()
[[ -f /usr/include/embree3/rtcore.h ]] || need_apt+=(libembree-dev)
command -v cc >/dev/null || need_apt+=(gcc)
if [[ ${#need_apt[@]} -gt 0 ]]; then
    if [[ $(id -u) -ne 0 ]]; then
        log "error: ${need_apt[*]} missing and not root; install them (apt-get install -y ${need_apt[*]})"
        exit 1
    fi
    log "installing ${need_apt[*]}"
    apt-get update >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y "${need_apt[@]}" >&2
fi

log "building the release library"
cargo build --release >&2

# Where cargo put the library: linking a stale target/ while cargo builds elsewhere would
# benchmark old code.
tdir=${CARGO_TARGET_DIR:-target}
mkdir -p "$tdir/bench"
bin=$tdir/bench/embree_vs_rtanim
# x86-64-v2 only: nothing here may assume AVX; Embree picks its own ISA at run time.
cc -std=c11 -O3 -march=x86-64-v2 -Wall -Wextra -I include bench/embree_vs_rtanim.c \
    "$tdir/release/librtanim.a" -lembree3 -lpthread -ldl -lm -o "$bin"

scenes=$(scripts/scenes.sh)

out=$tdir/bench/embree-vs-rtanim.md
for a in "$@"; do [[ $a == --quick ]] && out=$tdir/bench/embree-vs-rtanim-quick.md; done

log "running $bin --scenes $scenes $* (load average now: $(cut -d' ' -f1-3 /proc/loadavg))"
start=$(date +%s)
"$bin" --scenes "$scenes" "$@" | tee "$out.part"
mv -f -- "$out.part" "$out"
log "done in $(( $(date +%s) - start )) s (load average now: $(cut -d' ' -f1-3 /proc/loadavg)); tables in $out"
