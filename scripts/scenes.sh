#!/usr/bin/env bash
# Print (on stdout, one line, absolute path) a directory holding the test
# scenes bunny.off, armadillo.off, camel.off and faerie.md2.
#
# Resolution order:
#   1. $RTANIM_SCENES, if set (it must hold all four files, else this fails);
#   2. <repo>/../shared/scenes, if it holds all four files;
#   3. the cache ${XDG_CACHE_HOME:-$HOME/.cache}/rtanim/scenes, if complete;
#   4. otherwise fetch them from the Debian packages libcgal-demo and
#      assimp-testmodels into that cache, verify them, and use the cache.
#
# Everything except the final path goes to stderr. Safe to run concurrently
# (flock on a lock file in the cache dir) and idempotent.
#
# Usage in a test command:  RTANIM_SCENES="$(scripts/scenes.sh)" cargo test
set -euo pipefail

FILES=(bunny.off armadillo.off camel.off faerie.md2)

# Expected size and SHA-256 of each file, as laid in shared/scenes
# (CGAL 5.5.1 demo data, Debian libcgal-demo 5.5.1-2; assimp 5.2.5 test
# models, Debian assimp-testmodels 5.2.5~ds0-1).
declare -A SIZE=(
    [bunny.off]=2613072
    [armadillo.off]=1622939
    [camel.off]=632052
    [faerie.md2]=320996
)
declare -A SHA256=(
    [bunny.off]=ab651cb04955c161efaeb079035a1e5e1f0e0d1f816a2df67beaea68f393ff2b
    [armadillo.off]=6f7f3ca1abc506569466b72f2f59d49493a284e7376d7a7e23c08115ec8cec4e
    [camel.off]=9ac960a9fee27e6fcc6baaa2340260834625084ee20f4a97194212404e650a22
    [faerie.md2]=269c88ae49b744d571941ed6065fc8de598954d20fee5d532e8b12790daec779
)
# Second line of each OFF file: "vertices faces edges".
declare -A OFF_COUNTS=(
    [bunny.off]="37706 75408 0"
    [armadillo.off]="26002 52000 0"
    [camel.off]="9770 19536 0"
)

# Where each file lives once the packages are unpacked with dpkg -x.
# The CGAL meshes sit inside a tarball shipped by libcgal-demo.
CGAL_PKG=libcgal-demo
CGAL_TARBALL=usr/share/doc/libcgal-dev/data.tar.gz
declare -A CGAL_MEMBER=(
    [bunny.off]=data/meshes/bunny00.off
    [armadillo.off]=data/meshes/armadillo.off
    [camel.off]=data/meshes/camel.off
)
ASSIMP_PKG=assimp-testmodels
ASSIMP_DIR=usr/share/assimp/models/MD2
# faerie-source.txt carries the model's licence; it is copied alongside.

log() { printf 'scenes.sh: %s\n' "$*" >&2; }
die() { log "error: $*"; exit 1; }

# Absolute, symlink-free path of an existing directory.
abs_dir() { (cd -P -- "$1" 2>/dev/null && pwd -P); }

# Names of the required files missing (or empty) in directory $1.
missing_in() {
    local dir=$1 f out=""
    for f in "${FILES[@]}"; do
        [[ -f "$dir/$f" && -s "$dir/$f" ]] || out+="${out:+ }$f"
    done
    printf '%s' "$out"
}

is_complete() { [[ -d "$1" && -z "$(missing_in "$1")" ]]; }

script_path=$(readlink -f -- "${BASH_SOURCE[0]}")
repo_root=$(abs_dir "$(dirname -- "$script_path")/..")

# 1. Explicit override: use it or fail, never fall back silently.
if [[ -n "${RTANIM_SCENES+set}" ]]; then
    [[ -n "$RTANIM_SCENES" ]] || die "RTANIM_SCENES is set but empty; unset it or point it at a scenes directory"
    [[ -d "$RTANIM_SCENES" ]] || die "RTANIM_SCENES=$RTANIM_SCENES is not a directory"
    miss=$(missing_in "$RTANIM_SCENES")
    [[ -z "$miss" ]] || die "RTANIM_SCENES=$RTANIM_SCENES lacks: $miss (unset RTANIM_SCENES to use the shared dir or fetch into the cache)"
    abs_dir "$RTANIM_SCENES"
    exit 0
fi

# 2. The shared directory beside the repository.
shared="$repo_root/../shared/scenes"
if is_complete "$shared"; then
    abs_dir "$shared"
    exit 0
fi

# 3./4. The per-user cache, filled on first use.
cache_base=${XDG_CACHE_HOME:-}
if [[ -z "$cache_base" ]]; then
    [[ -n "${HOME:-}" ]] || die "neither XDG_CACHE_HOME nor HOME is set; cannot place the scenes cache"
    cache_base="$HOME/.cache"
fi
mkdir -p -- "$cache_base/rtanim/scenes"
cache=$(abs_dir "$cache_base/rtanim/scenes")
stamp="$cache/.complete"

cache_ok() { [[ -f "$stamp" ]] && is_complete "$cache"; }

if cache_ok; then
    printf '%s\n' "$cache"
    exit 0
fi

# Serialise fetches: whoever holds the lock fetches, the others wait and
# then find the cache complete.
exec 9>"$cache/.lock"
if ! flock -n 9; then
    log "another run is fetching the scenes; waiting for it"
    flock 9
fi
if cache_ok; then
    printf '%s\n' "$cache"
    exit 0
fi

command -v apt-get >/dev/null || die "scenes not found and apt-get is unavailable; set RTANIM_SCENES to a directory holding ${FILES[*]} (from Debian packages $CGAL_PKG and $ASSIMP_PKG)"
command -v dpkg >/dev/null || die "dpkg is needed to unpack $CGAL_PKG and $ASSIMP_PKG"

tmp=$(mktemp -d "${TMPDIR:-/tmp}/rtanim-scenes.XXXXXX")
trap 'rm -rf -- "$tmp"' EXIT
# apt (as root) downloads as user _apt, which needs to reach this directory.
chmod 0755 "$tmp"
mkdir -p "$tmp/debs" "$tmp/root" "$tmp/out"
chmod 0777 "$tmp/debs"

download() { (cd "$tmp/debs" && apt-get download "$CGAL_PKG" "$ASSIMP_PKG") >&2; }

log "fetching $CGAL_PKG and $ASSIMP_PKG into $cache"
if ! download; then
    if [[ $(id -u) -eq 0 ]]; then
        log "apt-get download failed; running apt-get update and retrying"
        apt-get update >&2 || die "apt-get update failed"
        download || die "apt-get download $CGAL_PKG $ASSIMP_PKG failed even after apt-get update"
    else
        die "apt-get download $CGAL_PKG $ASSIMP_PKG failed; the package lists may be missing or stale: run 'sudo apt-get update' and rerun, or set RTANIM_SCENES to a directory holding ${FILES[*]}"
    fi
fi

shopt -s nullglob
debs=("$tmp"/debs/*.deb)
shopt -u nullglob
[[ ${#debs[@]} -eq 2 ]] || die "expected 2 .deb files, got ${#debs[@]}"
for deb in "${debs[@]}"; do
    log "unpacking $(basename -- "$deb")"
    dpkg -x "$deb" "$tmp/root"
done

[[ -f "$tmp/root/$CGAL_TARBALL" ]] || die "$CGAL_PKG no longer ships /$CGAL_TARBALL"
tar -xzf "$tmp/root/$CGAL_TARBALL" -C "$tmp/root" "${CGAL_MEMBER[@]}" \
    || die "cannot extract ${CGAL_MEMBER[*]} from /$CGAL_TARBALL"
for f in "${!CGAL_MEMBER[@]}"; do
    cp -- "$tmp/root/${CGAL_MEMBER[$f]}" "$tmp/out/$f"
done
for f in faerie.md2 faerie-source.txt; do
    [[ -f "$tmp/root/$ASSIMP_DIR/$f" ]] || die "$ASSIMP_PKG no longer ships /$ASSIMP_DIR/$f"
    cp -- "$tmp/root/$ASSIMP_DIR/$f" "$tmp/out/$f"
done

# Verify before anything reaches the cache.
bad=0
for f in "${!OFF_COUNTS[@]}"; do
    hdr=$(head -n 1 -- "$tmp/out/$f" | tr -d '\r')
    counts=$(sed -n '2p' -- "$tmp/out/$f" | tr -d '\r' | tr -s ' \t' ' ' | sed 's/^ //; s/ $//')
    if [[ "$hdr" != OFF || "$counts" != "${OFF_COUNTS[$f]}" ]]; then
        log "$f: header '$hdr' / '$counts', expected 'OFF' / '${OFF_COUNTS[$f]}'"
        bad=1
    fi
done
if [[ $(head -c 4 -- "$tmp/out/faerie.md2") != IDP2 ]]; then
    log "faerie.md2 does not begin with the MD2 magic IDP2"
    bad=1
fi
for f in "${FILES[@]}"; do
    size=$(stat -c %s -- "$tmp/out/$f")
    sum=$(sha256sum -- "$tmp/out/$f" | cut -d' ' -f1)
    if [[ "$size" != "${SIZE[$f]}" || "$sum" != "${SHA256[$f]}" ]]; then
        log "$f: $size bytes sha256 $sum, expected ${SIZE[$f]} bytes sha256 ${SHA256[$f]}"
        bad=1
    fi
done
[[ $bad -eq 0 ]] || die "fetched files differ from those the tests expect (the packages may have changed version); set RTANIM_SCENES to a directory holding the original files"

# Install: copy each file under a temporary name, then rename into place.
rm -f -- "$stamp"
for f in "${FILES[@]}" faerie-source.txt; do
    cp -- "$tmp/out/$f" "$cache/.$f.part"
    mv -f -- "$cache/.$f.part" "$cache/$f"
done
{
    printf 'Fetched by scripts/scenes.sh on %s from:\n' "$(date -u +%Y-%m-%dT%H:%M:%SZ)"
    for deb in "${debs[@]}"; do printf '  %s\n' "$(basename -- "$deb")"; done
} >"$cache/.complete.part"
mv -f -- "$cache/.complete.part" "$stamp"
log "scenes ready in $cache"

printf '%s\n' "$cache"
