#!/usr/bin/env bash
# CI check of the packaging: installs rtanim into a temporary prefix with scripts/install.sh,
# checks the versioned names, the SONAME and the absence of debug information, then, against
# that prefix only:
#   1. pkg-config: builds and runs c_examples/minimal.c with `cc $(pkg-config --cflags --libs
#      rtanim)` (shared), and again against librtanim.a with `pkg-config --static` (Libs.private);
#   2. CMake: configures, builds and runs bindings/cpp/cmake_example (find_package(rtanim),
#      rtanim::rtanim and rtanim::rtanim_static);
#   3. a staged install (DESTDIR) with LIBDIR=lib64: the files, rtanim.pc, and the CMake package
#      found from the staged tree;
#   4. the C++ wrapper: every function of rtanim.h wrapped in rtanim.hpp
#      (bindings/cpp/check_api_coverage.sh, itself shown to fail on a header with one function
#      more), and the tests bindings/cpp/test_rtanim.cpp, built with g++ -std=c++17 -Wall
#      -Wextra -Werror and again with -std=c++20 when g++ supports it, which need bunny.off
#      ($RTANIM_SCENES, else found or fetched by scripts/scenes.sh, as `make test` does).
# Installs pkg-config, cmake and g++ from Debian if missing (needs root for that).
# Exits non-zero on any failure. Usage: bash scripts/check-packaging.sh
set -euo pipefail
cd "$(dirname -- "${BASH_SOURCE[0]}")/.."
root=$(pwd -P)

step() { printf '\n== %s\n' "$*"; }
die() { printf 'check-packaging: FAIL: %s\n' "$*" >&2; exit 1; }

step "tools"
need_apt=()
command -v pkg-config >/dev/null || need_apt+=(pkg-config)
command -v cmake >/dev/null || need_apt+=(cmake)
command -v g++ >/dev/null || need_apt+=(g++)
command -v cc >/dev/null || need_apt+=(gcc)
if [ ${#need_apt[@]} -gt 0 ]; then
    [ "$(id -u)" -eq 0 ] || die "missing ${need_apt[*]} and not root; install them first"
    echo "installing ${need_apt[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_apt[@]}"
fi
printf '%s\n' "pkg-config $(pkg-config --version)" "$(cmake --version | head -n 1)" \
    "$(g++ --version | head -n 1)" "cc: $(cc --version | head -n 1)"

tmp=$(mktemp -d "${TMPDIR:-/tmp}/rtanim-packaging.XXXXXX")
trap 'rm -rf -- "$tmp"' EXIT
prefix="$tmp/prefix"

step "install into $prefix (scripts/install.sh)"
scripts/install.sh "$prefix"
cargo_version=$(awk '/^\[/{p=($0 ~ /^\[package\]/)} p && /^version *=/{gsub(/.*= *"|".*/,""); print; exit}' Cargo.toml)
major=${cargo_version%%.*}
for f in "lib/librtanim.so.$cargo_version" lib/librtanim.a include/rtanim.h include/rtanim.hpp \
         lib/pkgconfig/rtanim.pc lib/cmake/rtanim/rtanimConfig.cmake lib/cmake/rtanim/rtanimConfigVersion.cmake; do
    [ -f "$prefix/$f" ] || die "install did not create $f"
done
# Versioned names: the SONAME, and the links to the library.
[ "$(readlink "$prefix/lib/librtanim.so.$major")" = "librtanim.so.$cargo_version" ] ||
    die "lib/librtanim.so.$major is not a link to librtanim.so.$cargo_version"
[ "$(readlink "$prefix/lib/librtanim.so")" = "librtanim.so.$major" ] ||
    die "lib/librtanim.so is not a link to librtanim.so.$major"
readelf -d "$prefix/lib/librtanim.so.$cargo_version" | grep -qF "Library soname: [librtanim.so.$major]" ||
    die "the installed library's SONAME is not librtanim.so.$major"
# No debug information unless asked for (RTANIM_INSTALL_DEBUG=1).
for f in "lib/librtanim.so.$cargo_version" lib/librtanim.a; do
    if readelf -S "$prefix/$f" 2>/dev/null | grep -q '\.debug_info'; then
        die "$f was installed with debug information"
    fi
done
echo "installed: $(du -k "$prefix/lib/librtanim.so.$cargo_version" | cut -f1) KiB shared, $(du -k "$prefix/lib/librtanim.a" | cut -f1) KiB static"
cmp -s include/rtanim.h "$prefix/include/rtanim.h" || die "installed rtanim.h differs from include/rtanim.h"
cmp -s bindings/cpp/rtanim.hpp "$prefix/include/rtanim.hpp" || die "installed rtanim.hpp differs"

step "pkg-config"
export PKG_CONFIG_PATH="$prefix/lib/pkgconfig"
pc_version=$(pkg-config --modversion rtanim)
echo "rtanim.pc: version $pc_version; cflags: $(pkg-config --cflags rtanim); libs: $(pkg-config --libs rtanim)"
[ "$pc_version" = "$cargo_version" ] || die "rtanim.pc version $pc_version, Cargo.toml $cargo_version"
[ "$(pkg-config --variable=prefix rtanim)" = "$prefix" ] || die "rtanim.pc prefix is not $prefix"
pkg-config --exists "rtanim >= $cargo_version" || die "pkg-config --exists 'rtanim >= $cargo_version' fails"

# Shared: the linker prefers librtanim.so; the program records its SONAME and loads it through
# LD_LIBRARY_PATH.
# shellcheck disable=SC2046  # word splitting of pkg-config output is intended
cc -std=c99 -Wall -Wextra -Werror -O2 c_examples/minimal.c $(pkg-config --cflags --libs rtanim) -o "$tmp/minimal"
deps=$(LD_LIBRARY_PATH="$prefix/lib" ldd "$tmp/minimal")
grep -qF "librtanim.so.$major => $prefix/lib/librtanim.so.$major" <<<"$deps" ||
    die "minimal does not load librtanim.so.$major from the prefix: $deps"
LD_LIBRARY_PATH="$prefix/lib" "$tmp/minimal"

# Static: librtanim.a plus Libs.private from pkg-config --static.
static_libs=$(pkg-config --static --libs rtanim)
static_libs=${static_libs/-lrtanim/$prefix/lib/librtanim.a}
# shellcheck disable=SC2046,SC2086
cc -std=c99 -Wall -Wextra -Werror -O2 c_examples/minimal.c $(pkg-config --cflags rtanim) $static_libs \
    -o "$tmp/minimal-static"
if readelf -d "$tmp/minimal-static" | grep 'librtanim' >/dev/null; then
    die "minimal-static depends on a shared librtanim"
fi
"$tmp/minimal-static"

step "CMake: find_package(rtanim) (bindings/cpp/cmake_example)"
cmake -S bindings/cpp/cmake_example -B "$tmp/cmake-build" -DCMAKE_PREFIX_PATH="$prefix" \
    -DCMAKE_BUILD_TYPE=Release
cmake --build "$tmp/cmake-build" --parallel 2
# The shared build finds librtanim.so through the build tree's rpath: no LD_LIBRARY_PATH.
env -u LD_LIBRARY_PATH "$tmp/cmake-build/rtanim_example"
if readelf -d "$tmp/cmake-build/rtanim_example_static" | grep 'librtanim' >/dev/null; then
    die "rtanim_example_static depends on a shared librtanim"
fi
"$tmp/cmake-build/rtanim_example_static"

step "staged install with a custom libdir (DESTDIR, LIBDIR=lib64)"
stage="$tmp/stage"
prefix2="$tmp/prefix2"
DESTDIR="$stage" LIBDIR=lib64 scripts/install.sh "$prefix2"
for f in "lib64/librtanim.so.$cargo_version" lib64/librtanim.so lib64/librtanim.a include/rtanim.h \
         lib64/pkgconfig/rtanim.pc lib64/cmake/rtanim/rtanimConfig.cmake; do
    [ -e "$stage$prefix2/$f" ] || die "the staged install did not create $f"
done
[ ! -e "$prefix2" ] || die "the staged install wrote outside DESTDIR"
grep -qx "libdir=$prefix2/lib64" "$stage$prefix2/lib64/pkgconfig/rtanim.pc" ||
    die "rtanim.pc of the staged install does not name libdir $prefix2/lib64"
# The CMake package is relocatable: used from the staged tree itself (named with rtanim_DIR:
# Debian's CMake does not search lib64).
cmake -S bindings/cpp/cmake_example -B "$tmp/cmake-build2" \
    -Drtanim_DIR="$stage$prefix2/lib64/cmake/rtanim" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$tmp/cmake-build2" --parallel 2 >/dev/null
env -u LD_LIBRARY_PATH "$tmp/cmake-build2/rtanim_example"

step "C++ wrapper tests (bindings/cpp/test_rtanim.cpp)"
if [ -z "${RTANIM_SCENES+set}" ]; then
    RTANIM_SCENES=$(scripts/scenes.sh) || die "no test scenes (scripts/scenes.sh failed)"
fi
export RTANIM_SCENES
echo "RTANIM_SCENES=$RTANIM_SCENES"
bindings/cpp/check_api_coverage.sh include/rtanim.h bindings/cpp/rtanim.hpp
# The check must be able to fail: a header with one function more than the wrapper wraps.
sed 's/^const char \*rta_version(void);/&\nRtaStatus rta_not_wrapped(RtaContext *ctx);/' include/rtanim.h >"$tmp/more.h"
grep -q rta_not_wrapped "$tmp/more.h" || die "could not make the coverage check's test header"
if bindings/cpp/check_api_coverage.sh "$tmp/more.h" bindings/cpp/rtanim.hpp 2>/dev/null; then
    die "check_api_coverage.sh passes a header with a function rtanim.hpp lacks"
fi
standards=(c++17)
if echo 'int main() {}' | g++ -std=c++20 -x c++ - -o /dev/null 2>/dev/null; then
    standards+=(c++20)
else
    echo "g++ has no -std=c++20: the std::span overloads are not tested"
fi
for std in "${standards[@]}"; do
    echo "-- -std=$std"
    # shellcheck disable=SC2046
    g++ -std="$std" -Wall -Wextra -Werror -O2 "$root/bindings/cpp/test_rtanim.cpp" $(pkg-config --cflags rtanim) \
        $(pkg-config --libs rtanim) -Wl,-rpath,"$prefix/lib" -o "$tmp/test_rtanim_$std"
    "$tmp/test_rtanim_$std"
done

step "packaging checks passed"
