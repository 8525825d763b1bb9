#!/usr/bin/env bash
# Fails unless every function declared in rtanim.h is called somewhere in rtanim.hpp.
# Comments are stripped from both files first (by the C++ preprocessor), so a function merely
# mentioned in prose counts as neither declared nor wrapped.
# Usage: check_api_coverage.sh [rtanim.h [rtanim.hpp]]   (defaults: the repository's)
set -euo pipefail
here=$(cd "$(dirname -- "${BASH_SOURCE[0]}")" && pwd)
header=${1:-$here/../../include/rtanim.h}
wrapper=${2:-$here/rtanim.hpp}
strip_comments() { g++ -x c++ -fpreprocessed -dD -E -P "$1"; }
mapfile -t functions < <(strip_comments "$header" | grep -oE '\brta_[a-z0-9_]+[[:space:]]*\(' | tr -d '( ' | sort -u)
[ "${#functions[@]}" -ge 30 ] || { echo "check_api_coverage: only ${#functions[@]} functions in $header?" >&2; exit 1; }
code=$(strip_comments "$wrapper")
missing=()
for f in "${functions[@]}"; do
    grep -qE "\\b$f[[:space:]]*\\(" <<<"$code" || missing+=("$f")
done
if [ "${#missing[@]}" -gt 0 ]; then
    echo "check_api_coverage: rtanim.hpp does not wrap: ${missing[*]}" >&2
    exit 1
fi
echo "rtanim.hpp wraps all ${#functions[@]} functions of $(basename "$header")"
