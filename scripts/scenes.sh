#!/bin/sh
# Print (on stdout, one line, absolute path) a directory holding the test
# scenes bunny.off, armadillo.off, camel.off and faerie.md2.
#
# Resolution order:
#   1. $RTANIM_SCENES, if set (it must hold all four files, else this fails);
#   2. <repo>/../shared/scenes, if it holds all four files;
#   3. the cache ${XDG_CACHE_HOME:-$HOME/.cache}/rtanim/scenes, if complete;
#   4. otherwise, on a system with apt-get and dpkg (Debian, Ubuntu), fetch them
#      from the packages libcgal-demo and assimp-testmodels into that cache,
#      verify them, and use the cache. Elsewhere it fails and says where the
#      files come from, so that they can be put in place by hand.
#
# POSIX sh (no bash features), so it runs on any Unix; the lookup needs only
# test, cd and pwd. Everything except the final path goes to stderr.
# Idempotent, and safe to run concurrently where flock(1) exists.
#
# Usage in a test command:  RTANIM_SCENES="$(scripts/scenes.sh)" cargo test
set -eu

FILES="bunny.off armadillo.off camel.off faerie.md2"

# Expected size and SHA-256 of each file, as laid in shared/scenes (CGAL 5.5.1
# demo data, Debian libcgal-demo 5.5.1-2; assimp 5.2.5 test models, Debian
# assimp-testmodels 5.2.5~ds0-1).
expected() {
    case $1 in
        bunny.off) echo "2613072 ab651cb04955c161efaeb079035a1e5e1f0e0d1f816a2df67beaea68f393ff2b" ;;
        armadillo.off) echo "1622939 6f7f3ca1abc506569466b72f2f59d49493a284e7376d7a7e23c08115ec8cec4e" ;;
        camel.off) echo "632052 9ac960a9fee27e6fcc6baaa2340260834625084ee20f4a97194212404e650a22" ;;
        faerie.md2) echo "320996 269c88ae49b744d571941ed6065fc8de598954d20fee5d532e8b12790daec779" ;;
    esac
}

# Where each CGAL mesh lives in the tarball libcgal-demo ships.
CGAL_PKG=libcgal-demo
CGAL_TARBALL=usr/share/doc/libcgal-dev/data.tar.gz
cgal_member() {
    case $1 in
        bunny.off) echo data/meshes/bunny00.off ;;
        *) echo "data/meshes/$1" ;;
    esac
}
ASSIMP_PKG=assimp-testmodels
ASSIMP_DIR=usr/share/assimp/models/MD2
# faerie-source.txt carries the model's licence; it is copied alongside.

log() { printf 'scenes.sh: %s\n' "$*" >&2; }
die() { log "error: $*"; exit 1; }

WHERE="the CGAL 5.5.1 demo data (data/meshes/bunny00.off as bunny.off, armadillo.off, camel.off) and the assimp 5.2.5 test models (models/MD2/faerie.md2)"

# Absolute, symlink-free path of an existing directory.
abs_dir() { (cd -P -- "$1" 2>/dev/null && pwd -P); }

# Names of the required files missing (or empty) in directory $1.
missing_in() {
    out=""
    for f in $FILES; do
        [ -s "$1/$f" ] || out="$out${out:+ }$f"
    done
    printf '%s' "$out"
}

is_complete() { [ -d "$1" ] && [ -z "$(missing_in "$1")" ]; }

repo_root=$(abs_dir "$(dirname -- "$0")/..")

# 1. Explicit override: use it or fail, never fall back silently.
if [ -n "${RTANIM_SCENES+set}" ]; then
    [ -n "$RTANIM_SCENES" ] || die "RTANIM_SCENES is set but empty; unset it or point it at a scenes directory"
    [ -d "$RTANIM_SCENES" ] || die "RTANIM_SCENES=$RTANIM_SCENES is not a directory"
    miss=$(missing_in "$RTANIM_SCENES")
    [ -z "$miss" ] || die "RTANIM_SCENES=$RTANIM_SCENES lacks: $miss (unset RTANIM_SCENES to use the shared dir or fetch into the cache)"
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
if [ -z "$cache_base" ]; then
    [ -n "${HOME:-}" ] || die "neither XDG_CACHE_HOME nor HOME is set; cannot place the scenes cache"
    cache_base="$HOME/.cache"
fi
mkdir -p -- "$cache_base/rtanim/scenes"
cache=$(abs_dir "$cache_base/rtanim/scenes")
stamp="$cache/.complete"

cache_ok() { [ -f "$stamp" ] && is_complete "$cache"; }

if cache_ok; then
    printf '%s\n' "$cache"
    exit 0
fi

if ! command -v apt-get >/dev/null 2>&1 || ! command -v dpkg >/dev/null 2>&1; then
    die "the test meshes ($FILES) are not in \$RTANIM_SCENES, $shared or $cache, and this system has no apt-get/dpkg to fetch them (Debian packages $CGAL_PKG, $ASSIMP_PKG). Put the files from $WHERE in one of those directories (or set RTANIM_SCENES) and rerun"
fi

# Serialise fetches where flock exists: whoever holds the lock fetches, the
# others wait and then find the cache complete.
if command -v flock >/dev/null 2>&1; then
    exec 9>"$cache/.lock"
    if ! flock -n 9; then
        log "another run is fetching the scenes; waiting for it"
        flock 9
    fi
    if cache_ok; then
        printf '%s\n' "$cache"
        exit 0
    fi
fi

sha256_of() {
    if command -v sha256sum >/dev/null 2>&1; then
        sha256sum -- "$1" | cut -d' ' -f1
    else
        shasum -a 256 -- "$1" | cut -d' ' -f1
    fi
}

tmp=$(mktemp -d "${TMPDIR:-/tmp}/rtanim-scenes.XXXXXX")
trap 'rm -rf -- "$tmp"' EXIT
# apt (as root) downloads as user _apt, which needs to reach this directory.
chmod 0755 "$tmp"
mkdir -p "$tmp/debs" "$tmp/root" "$tmp/out"
chmod 0777 "$tmp/debs"

download() { (cd "$tmp/debs" && apt-get download "$CGAL_PKG" "$ASSIMP_PKG") >&2; }

log "fetching $CGAL_PKG and $ASSIMP_PKG into $cache"
if ! download; then
    if [ "$(id -u)" -eq 0 ]; then
        log "apt-get download failed; running apt-get update and retrying"
        apt-get update >&2 || die "apt-get update failed"
        download || die "apt-get download $CGAL_PKG $ASSIMP_PKG failed even after apt-get update"
    else
        die "apt-get download $CGAL_PKG $ASSIMP_PKG failed; the package lists may be missing or stale: run 'sudo apt-get update' and rerun, or set RTANIM_SCENES to a directory holding $FILES"
    fi
fi

n=0
for deb in "$tmp"/debs/*.deb; do
    [ -f "$deb" ] || continue
    n=$((n + 1))
    log "unpacking $(basename -- "$deb")"
    dpkg -x "$deb" "$tmp/root"
done
[ "$n" -eq 2 ] || die "expected 2 .deb files, got $n"

[ -f "$tmp/root/$CGAL_TARBALL" ] || die "$CGAL_PKG no longer ships /$CGAL_TARBALL"
for f in bunny.off armadillo.off camel.off; do
    m=$(cgal_member "$f")
    tar -xzf "$tmp/root/$CGAL_TARBALL" -C "$tmp/root" "$m" || die "cannot extract $m from /$CGAL_TARBALL"
    cp -- "$tmp/root/$m" "$tmp/out/$f"
done
for f in faerie.md2 faerie-source.txt; do
    [ -f "$tmp/root/$ASSIMP_DIR/$f" ] || die "$ASSIMP_PKG no longer ships /$ASSIMP_DIR/$f"
    cp -- "$tmp/root/$ASSIMP_DIR/$f" "$tmp/out/$f"
done

# Verify before anything reaches the cache.
bad=0
for f in $FILES; do
    set -- $(expected "$f")
    size=$(wc -c <"$tmp/out/$f" | tr -d ' ')
    sum=$(sha256_of "$tmp/out/$f")
    if [ "$size" != "$1" ] || [ "$sum" != "$2" ]; then
        log "$f: $size bytes sha256 $sum, expected $1 bytes sha256 $2"
        bad=1
    fi
done
[ "$bad" -eq 0 ] || die "fetched files differ from those the tests expect (the packages may have changed version); set RTANIM_SCENES to a directory holding the original files"

# Install: copy each file under a temporary name, then rename into place.
rm -f -- "$stamp"
for f in $FILES faerie-source.txt; do
    cp -- "$tmp/out/$f" "$cache/.$f.part"
    mv -f -- "$cache/.$f.part" "$cache/$f"
done
{
    printf 'Fetched by scripts/scenes.sh on %s from:\n' "$(date -u +%Y-%m-%dT%H:%M:%SZ)"
    for deb in "$tmp"/debs/*.deb; do printf '  %s\n' "$(basename -- "$deb")"; done
} >"$cache/.complete.part"
mv -f -- "$cache/.complete.part" "$stamp"
log "scenes ready in $cache"

printf '%s\n' "$cache"
