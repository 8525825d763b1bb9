#!/usr/bin/env bash
# Install librtanim into PREFIX (LIBDIR is PREFIX/lib unless set):
#
#   LIBDIR/librtanim.so.X.Y.Z          shared library (SONAME librtanim.so.X), with the links
#   LIBDIR/librtanim.so.X              librtanim.so.X -> .so.X.Y.Z (what programs load) and
#   LIBDIR/librtanim.so                librtanim.so -> .so.X (what -lrtanim finds)
#   LIBDIR/librtanim.a                 static library (link with -lpthread -ldl -lm)
#   PREFIX/include/rtanim.h            C header
#   PREFIX/include/rtanim.hpp          header-only C++17 wrapper (bindings/cpp)
#   LIBDIR/pkgconfig/rtanim.pc         pkg-config file
#   LIBDIR/cmake/rtanim/               CMake package: rtanim::rtanim, rtanim::rtanim_static
#
# Usage: scripts/install.sh PREFIX      (or: make install PREFIX=... [LIBDIR=...] [DESTDIR=...])
#
# Builds the release library first (cargo build --release --lib --no-default-features: the C
# API needs none of the program's or the loaders' dependencies; a no-op when it is up to
# date). Without cargo, installs existing target/release artifacts. $DESTDIR, if set, is
# prepended to every installed path (staged installs) but not to the paths written into
# rtanim.pc. $LIBDIR is absolute, or relative to PREFIX (lib64, lib/x86_64-linux-gnu). The
# libraries are installed without debug information unless RTANIM_INSTALL_DEBUG=1.
set -euo pipefail

die() { printf 'install.sh: error: %s\n' "$*" >&2; exit 1; }
log() { printf 'install.sh: %s\n' "$*" >&2; }

[[ $# -eq 1 && -n "$1" ]] || die "usage: scripts/install.sh PREFIX"
prefix=$1
case "$prefix" in
    /*) ;;
    *) prefix="$PWD/$prefix" ;;
esac
prefix=${prefix%/}
[[ -n "$prefix" ]] || prefix=/
case "$prefix" in
    *[[:space:]]*) die "PREFIX must not contain whitespace (pkg-config cannot quote it): '$prefix'" ;;
esac

root=$(cd -P -- "$(dirname -- "${BASH_SOURCE[0]}")/.." && pwd -P)
cd "$root"

# Version of the package, from the [package] section of Cargo.toml.
version=$(awk '
    /^\[/ { in_pkg = ($0 ~ /^\[package\][[:space:]]*$/) }
    in_pkg && /^[[:space:]]*version[[:space:]]*=/ {
        sub(/^[^=]*=[[:space:]]*"/, ""); sub(/".*$/, ""); print; exit
    }' Cargo.toml)
[[ "$version" =~ ^[0-9]+\.[0-9]+\.[0-9]+ ]] || die "cannot read the version from Cargo.toml (got '$version')"
major=${version%%.*}

target_dir=${CARGO_TARGET_DIR:-$root/target}
[[ "$target_dir" == /* ]] || target_dir="$root/$target_dir"
release="$target_dir/release"
if command -v cargo >/dev/null; then
    log "building the release library (cargo build --release --lib --no-default-features)"
    cargo build --release --lib --no-default-features >&2 || die "cargo build --release --lib failed"
elif [[ -f "$release/librtanim.so" && -f "$release/librtanim.a" ]]; then
    log "cargo not found; installing the existing $release artifacts"
else
    die "cargo not found and $release has no librtanim.so / librtanim.a"
fi
for f in "$release/librtanim.so" "$release/librtanim.a" include/rtanim.h bindings/cpp/rtanim.hpp; do
    [[ -f "$f" ]] || die "missing $f"
done

# The library directory as installed (without DESTDIR): absolute, or relative to the prefix.
lib_rel=${LIBDIR:-lib}
case "$lib_rel" in
    /*) lib_abs=${lib_rel%/} ;;
    *) lib_abs="${prefix%/}/${lib_rel%/}" ;;
esac
case "$lib_abs" in
    *[[:space:]]*) die "LIBDIR must not contain whitespace: '$lib_abs'" ;;
esac

dest="${DESTDIR:-}$prefix"
[[ "$dest" == / ]] && dest=""
libdir="${DESTDIR:-}$lib_abs"
incdir="$dest/include"
pcdir="$libdir/pkgconfig"
cmakedir="$libdir/cmake/rtanim"

so_full="librtanim.so.$version"
so_major="librtanim.so.$major"
install -d "$libdir" "$incdir" "$pcdir" "$cmakedir"
install -m 0755 "$release/librtanim.so" "$libdir/$so_full"
install -m 0644 "$release/librtanim.a" "$libdir/librtanim.a"
if [[ "${RTANIM_INSTALL_DEBUG:-0}" != 1 ]]; then
    if command -v strip >/dev/null; then
        strip --strip-debug "$libdir/$so_full" "$libdir/librtanim.a"
    else
        log "strip not found: the libraries keep their debug information"
    fi
fi
ln -sfn "$so_full" "$libdir/$so_major"
ln -sfn "$so_major" "$libdir/librtanim.so"
install -m 0644 include/rtanim.h "$incdir/rtanim.h"
install -m 0644 bindings/cpp/rtanim.hpp "$incdir/rtanim.hpp"

# pkg-config. The private libraries are what a Rust staticlib needs from the C runtime.
pc_tmp=$(mktemp "$pcdir/.rtanim.pc.XXXXXX")
cat >"$pc_tmp" <<EOF
prefix=$prefix
exec_prefix=\${prefix}
libdir=$lib_abs
includedir=\${prefix}/include

Name: rtanim
Description: Embeddable ray tracing engine for animated scenes (C API; C++17 wrapper rtanim.hpp)
Version: $version
Libs: -L\${libdir} -lrtanim
Libs.private: -lpthread -ldl -lm
Cflags: -I\${includedir}
EOF
chmod 0644 "$pc_tmp"
mv -f "$pc_tmp" "$pcdir/rtanim.pc"

# CMake package config. Paths are computed from the config file's own location, so the
# installed tree can be moved.
# From the config file's folder (LIBDIR/cmake/rtanim) to the prefix: relative when LIBDIR lies
# under the prefix (the tree can then be moved), else absolute.
case "$lib_abs" in
    "${prefix%/}"/*)
        up="../.."
        rest=${lib_abs#"${prefix%/}"/}
        while [[ -n "$rest" ]]; do
            up="$up/.."
            if [[ "$rest" == */* ]]; then rest=${rest#*/}; else rest=""; fi
        done
        prefix_expr="\${CMAKE_CURRENT_LIST_DIR}/$up"
        ;;
    *) prefix_expr=$prefix ;;
esac
cat >"$cmakedir/rtanimConfig.cmake" <<'EOF'
# CMake package configuration for rtanim (installed by scripts/install.sh).
#
#   find_package(rtanim REQUIRED)
#   target_link_libraries(app PRIVATE rtanim::rtanim)          # shared librtanim.so
#   target_link_libraries(app PRIVATE rtanim::rtanim_static)   # static librtanim.a
#
# Both targets carry the include directory (rtanim.h and the C++ wrapper rtanim.hpp).
# Sets rtanim_VERSION, rtanim_INCLUDE_DIR, rtanim_LIBRARY, rtanim_STATIC_LIBRARY.

get_filename_component(_rtanim_prefix "@PREFIX_EXPR@" ABSOLUTE)
get_filename_component(_rtanim_libdir "${CMAKE_CURRENT_LIST_DIR}/../.." ABSOLUTE)
set(rtanim_INCLUDE_DIR "${_rtanim_prefix}/include")
set(rtanim_LIBRARY "${_rtanim_libdir}/@SO_MAJOR@")
set(rtanim_STATIC_LIBRARY "${_rtanim_libdir}/librtanim.a")

foreach(_rtanim_file IN ITEMS "${rtanim_INCLUDE_DIR}/rtanim.h" "${rtanim_LIBRARY}" "${rtanim_STATIC_LIBRARY}")
  if(NOT EXISTS "${_rtanim_file}")
    set(rtanim_FOUND FALSE)
    set(rtanim_NOT_FOUND_MESSAGE "rtanim: ${_rtanim_file} is missing")
    unset(_rtanim_file)
    unset(_rtanim_prefix)
    unset(_rtanim_libdir)
    return()
  endif()
endforeach()
unset(_rtanim_file)

include(CMakeFindDependencyMacro)
set(THREADS_PREFER_PTHREAD_FLAG ON)
find_dependency(Threads)

if(NOT TARGET rtanim::rtanim)
  add_library(rtanim::rtanim SHARED IMPORTED)
  set_target_properties(rtanim::rtanim PROPERTIES
    IMPORTED_LOCATION "${rtanim_LIBRARY}"
    # Executables record the SONAME and find it via rpath or LD_LIBRARY_PATH.
    IMPORTED_SONAME "@SO_MAJOR@"
    INTERFACE_INCLUDE_DIRECTORIES "${rtanim_INCLUDE_DIR}")
endif()

if(NOT TARGET rtanim::rtanim_static)
  add_library(rtanim::rtanim_static STATIC IMPORTED)
  set_target_properties(rtanim::rtanim_static PROPERTIES
    IMPORTED_LOCATION "${rtanim_STATIC_LIBRARY}"
    IMPORTED_LINK_INTERFACE_LANGUAGES "C"
    INTERFACE_INCLUDE_DIRECTORIES "${rtanim_INCLUDE_DIR}"
    INTERFACE_LINK_LIBRARIES "Threads::Threads;${CMAKE_DL_LIBS};m")
endif()

unset(_rtanim_prefix)
unset(_rtanim_libdir)
EOF
sed -i -e "s|@PREFIX_EXPR@|$prefix_expr|g" -e "s|@SO_MAJOR@|$so_major|g" "$cmakedir/rtanimConfig.cmake"

ptr_bytes=$(( $(getconf LONG_BIT) / 8 ))
cat >"$cmakedir/rtanimConfigVersion.cmake" <<EOF
# Version of the installed rtanim; compatible with requests for the same major version that
# are not newer (the C API only grows within a major version).
set(PACKAGE_VERSION "$version")

if(PACKAGE_FIND_VERSION VERSION_GREATER PACKAGE_VERSION)
  set(PACKAGE_VERSION_COMPATIBLE FALSE)
elseif(NOT PACKAGE_FIND_VERSION_MAJOR STREQUAL "$major")
  set(PACKAGE_VERSION_COMPATIBLE FALSE)
else()
  set(PACKAGE_VERSION_COMPATIBLE TRUE)
  if(PACKAGE_FIND_VERSION STREQUAL PACKAGE_VERSION)
    set(PACKAGE_VERSION_EXACT TRUE)
  endif()
endif()

# The library was built for $ptr_bytes-byte pointers.
if(CMAKE_SIZEOF_VOID_P AND NOT CMAKE_SIZEOF_VOID_P STREQUAL "$ptr_bytes")
  math(EXPR _rtanim_bits "$ptr_bytes * 8")
  set(PACKAGE_VERSION "\${PACKAGE_VERSION} (\${_rtanim_bits}-bit)")
  set(PACKAGE_VERSION_UNSUITABLE TRUE)
  unset(_rtanim_bits)
endif()
EOF
chmod 0644 "$cmakedir/rtanimConfig.cmake" "$cmakedir/rtanimConfigVersion.cmake"

log "installed rtanim $version into ${dest:-/} (libraries in $libdir)"
for f in "$libdir/$so_full" "$libdir/$so_major" "$libdir/librtanim.so" "$libdir/librtanim.a" \
         "$incdir/rtanim.h" "$incdir/rtanim.hpp" "$pcdir/rtanim.pc" \
         "$cmakedir/rtanimConfig.cmake" "$cmakedir/rtanimConfigVersion.cmake"; do
    log "  $f"
done
