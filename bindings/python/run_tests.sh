#!/usr/bin/env bash
# Tests of the Python bindings, against the package as pip installs it. CI:
# `bindings/python/run_tests.sh` (from any directory).
#
# 1. creates a venv (once) at $RTANIM_TEST_VENV, default $CARGO_TARGET_DIR/python-test-venv,
#    and runs `pip install ./bindings/python[test]` into it: setuptools-rust builds librtanim
#    with cargo into the wheel. CARGO_TARGET_DIR defaults to the repository's target/, so the
#    build reuses what `cargo build` compiled (only the rtanim crate itself is rebuilt when
#    the last build there had other flags, e.g. `cargo build --release --lib`);
# 2. points RTANIM_SCENES at the shared test meshes via scripts/scenes.sh when it is unset
#    (the bunny tests fail, by design, if the meshes cannot be found);
# 3. runs pytest on bindings/python/tests from an empty directory, without PYTHONPATH, so that
#    `import rtanim` can only find the installed copy; RTANIM_TEST_INSTALLED=1 makes a test
#    assert that (the package is not the source tree's and loads its bundled library).
# Exits non-zero on any failure, including pytest's "no tests collected" (exit code 5).
# Extra arguments go to pytest (e.g. `-k packets`). PYTHON chooses the venv's interpreter.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
cd "$repo"
py="${PYTHON:-python3}"

export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$repo/target}"
case "$CARGO_TARGET_DIR" in /*) ;; *) CARGO_TARGET_DIR="$repo/$CARGO_TARGET_DIR" ;; esac
venv="${RTANIM_TEST_VENV:-$CARGO_TARGET_DIR/python-test-venv}"
if [ ! -x "$venv/bin/python" ]; then
    echo "== creating the test venv $venv" >&2
    "$py" -m venv "$venv"
fi
vpy="$venv/bin/python"

echo "== pip install ./bindings/python[test] (builds librtanim into the wheel)" >&2
# Uninstall first so that a failed build cannot leave the previous run's package to be tested.
"$vpy" -m pip uninstall --quiet --yes rtanim >/dev/null 2>&1 || true
start=$SECONDS
"$vpy" -m pip install --quiet --disable-pip-version-check "$here[test]"
echo "== installed in $((SECONDS - start)) s" >&2

if [ -z "${RTANIM_SCENES:-}" ] && [ -x scripts/scenes.sh ]; then
    if dir="$(scripts/scenes.sh)"; then
        export RTANIM_SCENES="$dir"
    else
        echo "== warning: scripts/scenes.sh could not provide the test meshes" >&2
    fi
fi

work="$(mktemp -d "${TMPDIR:-/tmp}/rtanim-pytest.XXXXXX")"
trap 'rm -rf -- "$work"' EXIT
cd "$work"
export RTANIM_TEST_INSTALLED=1 PYTHONDONTWRITEBYTECODE=1
echo "== $("$vpy" --version) -m pytest -q bindings/python/tests (installed package)" >&2
set +e
env -u PYTHONPATH "$vpy" -m pytest -q -p no:cacheprovider --import-mode=importlib \
    -c "$here/pyproject.toml" --rootdir "$here" "$here/tests" "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
    echo "run_tests.sh: pytest collected no tests; counting that as a failure" >&2
    exit 1
fi
exit "$rc"
