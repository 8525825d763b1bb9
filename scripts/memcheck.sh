#!/usr/bin/env bash
# Runs the C examples and the C++ wrapper's tests under valgrind memcheck, linked against the
# release build of librtanim (static, the way c_examples/README.md builds them), and fails on
# any memory error or any definitely or indirectly lost block.
#
# usage: scripts/memcheck.sh            (about 2.5 minutes on 2 cores, plus the release build)
#
# Programs: c_examples/minimal.c, render.c on the built-in scene and on bunny.off, animate.c,
# and bindings/cpp/test_rtanim.cpp when present. The meshes come from $RTANIM_SCENES, else
# scripts/scenes.sh (../shared/scenes, or fetched into a cache). Installs valgrind with apt-get
# if missing. Logs go to target/memcheck/<run>.log.
#
# "Possibly lost" and "still reachable" blocks are not errors: Rust's runtime and rayon keep
# thread-locals and pools alive until exit. scripts/valgrind.supp lists the suppressions in use
# (see there why each one is needed).
set -euo pipefail

root=$(cd -- "$(dirname -- "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
out="$root/target/memcheck"
mkdir -p "$out"

log() { printf 'memcheck.sh: %s\n' "$*" >&2; }

need_apt=()
command -v valgrind >/dev/null || need_apt+=(valgrind)
command -v cc >/dev/null || need_apt+=(gcc)
if [[ -f bindings/cpp/test_rtanim.cpp ]] && ! command -v g++ >/dev/null; then need_apt+=(g++); fi
if [[ ${#need_apt[@]} -gt 0 ]]; then
    log "installing ${need_apt[*]}"
    apt-get update -qq && apt-get install -y -qq "${need_apt[@]}" >&2
fi

scenes=$(scripts/scenes.sh)
log "$(valgrind --version); scenes in $scenes"

# Without default features, as make install builds it (the C API needs nothing more).
log "cargo build --release --lib --no-default-features"
cargo build --release --lib --no-default-features >&2
lib="$root/target/release/librtanim.a"
libs=(-lpthread -ldl -lm)

# -g for line numbers in valgrind's reports. No -Werror: tests/c_examples.rs checks warnings;
# here only memory matters.
for ex in minimal render animate; do
    cc -std=c99 -Wall -Wextra -O2 -g -I include "c_examples/$ex.c" "$lib" "${libs[@]}" \
        -o "$out/$ex"
done
cpp=""
if [[ -f bindings/cpp/test_rtanim.cpp ]]; then
    cpp="$out/test_rtanim_cpp"
    g++ -std=c++17 -Wall -Wextra -O2 -g -I include -I bindings/cpp \
        bindings/cpp/test_rtanim.cpp "$lib" "${libs[@]}" -o "$cpp"
fi

vg=(valgrind --tool=memcheck --error-exitcode=99 --leak-check=full
    --errors-for-leak-kinds=definite,indirect --show-leak-kinds=definite,indirect
    --suppressions="$root/scripts/valgrind.supp" --num-callers=30)

# run NAME PROGRAM [ARGS...]: the program must exit 0 and valgrind report nothing. Writes one
# line of result to $out/NAME.result ("ok ..." or "FAIL ...").
run() {
    local name=$1
    shift
    local start=$SECONDS status=0
    RTANIM_SCENES="$scenes" "${vg[@]}" --log-file="$out/$name.log" "$@" \
        >"$out/$name.stdout" 2>"$out/$name.stderr" || status=$?
    local errors leaks
    errors=$(grep -Eo 'ERROR SUMMARY: [0-9]+' "$out/$name.log" | tail -n 1 | grep -Eo '[0-9]+$' || echo '?')
    leaks=$(grep -Eo '(definitely|indirectly) lost: [0-9,]+ bytes' "$out/$name.log" |
        sed 's/ lost://' | paste -sd, - || true)
    if [[ $status -eq 0 && "$errors" == 0 ]]; then
        printf '%-15s ok   %4d s  0 errors; %s\n' "$name" $((SECONDS - start)) \
            "${leaks:-no leaks}" >"$out/$name.result"
    else
        printf '%-15s FAIL %4d s  exit %d, %s errors; %s (see %s)\n' "$name" $((SECONDS - start)) \
            "$status" "$errors" "${leaks:-no leak summary}" "$out/$name.log" >"$out/$name.result"
    fi
}

cd "$out"
rm -f ./*.result
# Valgrind runs one thread at a time: the C++ tests (the longest run) go alongside the C
# examples, which keeps the whole script to about 2.5 minutes on 2 cores.
names=(minimal render_builtin render_bunny animate)
pid=""
if [[ -n "$cpp" ]]; then
    names+=(cpp_wrapper)
    # A quarter of the rays (test_rtanim.cpp's ray_count): the same calls in less time.
    RTANIM_TEST_QUICK=1 run cpp_wrapper "$cpp" &
    pid=$!
fi
run minimal ./minimal
run render_builtin ./render --builtin render_builtin.ppm
run render_bunny ./render "$scenes/bunny.off" render_bunny.ppm
run animate ./animate
[[ -z "$pid" ]] || wait "$pid"

failed=0
for name in "${names[@]}"; do
    cat "$out/$name.result"
    grep -q '^[^ ]* *ok ' "$out/$name.result" || failed=1
done
if [[ $failed -ne 0 ]]; then
    log "memcheck found errors or leaks"
    exit 1
fi
log "no memory errors, no definite or indirect leaks"
