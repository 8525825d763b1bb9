#!/usr/bin/env bash
# Tests of the Python bindings. CI: `bindings/python/run_tests.sh` (from any directory).
#
# 1. builds librtanim with `cargo build --release` if target/release/librtanim.so (under
#    $CARGO_TARGET_DIR if set) is missing or older than the Rust sources; skipped when
#    RTANIM_LIB names a library to use instead;
# 2. installs numpy and pytest with pip if python3 cannot import them;
# 3. points RTANIM_SCENES at the shared test meshes via scripts/scenes.sh when it is unset
#    (the bunny test fails, by design, if the meshes cannot be found);
# 4. runs `python3 -m pytest -q bindings/python/tests` with PYTHONPATH=bindings/python.
# Exits non-zero on any failure, including pytest's "no tests collected" (exit code 5).
# Extra arguments go to pytest (e.g. `-k packets`). PYTHON overrides the interpreter.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
cd "$repo"
py="${PYTHON:-python3}"

if [ -z "${RTANIM_LIB:-}" ]; then
    lib="${CARGO_TARGET_DIR:-target}/release/librtanim.so"
    if [ ! -f "$lib" ]; then
        echo "== $lib is missing: cargo build --release" >&2
        cargo build --release
    elif [ -n "$(find src Cargo.toml Cargo.lock -newer "$lib" -print -quit 2>/dev/null)" ]; then
        echo "== $lib is older than the sources: cargo build --release" >&2
        cargo build --release
    fi
fi

if ! "$py" -c 'import numpy, pytest' 2>/dev/null; then
    echo "== installing numpy and pytest" >&2
    "$py" -m pip install --quiet numpy pytest
fi

if [ -z "${RTANIM_SCENES:-}" ] && [ -x scripts/scenes.sh ]; then
    if dir="$(scripts/scenes.sh)"; then
        export RTANIM_SCENES="$dir"
    else
        echo "== warning: scripts/scenes.sh could not provide the test meshes" >&2
    fi
fi

export PYTHONPATH="$here${PYTHONPATH:+:$PYTHONPATH}"
export PYTHONDONTWRITEBYTECODE=1
echo "== $("$py" --version) -m pytest -q bindings/python/tests" >&2
set +e
"$py" -m pytest -q -p no:cacheprovider bindings/python/tests "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
    echo "run_tests.sh: pytest collected no tests; counting that as a failure" >&2
    exit 1
fi
exit "$rc"
