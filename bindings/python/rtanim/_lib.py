"""Loading librtanim and declaring its C API (include/rtanim.h) for ctypes.

Everything here mirrors the header one to one: constants, the structs (same field order), and
for every function its exact argument and result types. Higher layers (context.py) never call
a function whose prototype is not declared here.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import importlib.machinery
import os
import sys
import warnings
from ctypes import POINTER, c_char_p, c_float, c_int, c_size_t, c_uint8, c_uint32
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Tuple

__all__ = [
    "lib",
    "library_path",
    "library_version",
    "RtaContext",
    "RtaRay",
    "RtaHit",
    "RtaPacket",
    "RtaPacketHit",
    "RtaFilterFn",
    "RtaErrorFn",
    "PROTOTYPES",
    "bundled_library",
]

# ----- constants (the #defines of include/rtanim.h) ---------------------------------------------

RTA_VERSION_MAJOR = 0
RTA_VERSION_MINOR = 1
RTA_VERSION_PATCH = 0

RTA_INVALID_ID = 0xFFFFFFFF  # UINT32_MAX
RTA_PACKET_MAX = 256
RTA_TRACE_COHERENT = 1
RTA_PACKET_COMMON_ORIGIN = 1

RTA_ACCEL_AUTO = 0
RTA_ACCEL_BVH = 1
RTA_ACCEL_KDTREE = 2
RTA_ACCEL_GRID = 3

RTA_MOTION_STATIC = 0
RTA_MOTION_DEFORMABLE = 1
RTA_MOTION_DYNAMIC = 2

RTA_BUILD_DEFAULT = 0
RTA_BUILD_SWEEP_SAH = 1
RTA_BUILD_BINNED_SAH = 2
RTA_BUILD_SPATIAL_MEDIAN = 3
RTA_BUILD_MORTON = 4
RTA_BUILD_KD_EXACT_SAH = 16
RTA_BUILD_KD_BINNED_SAH = 18
RTA_BUILD_GRID_BOUNDS = 32
RTA_BUILD_GRID_OVERLAP = 33

RTA_GRID_MACROCELLS = 1
RTA_GRID_MAILBOX = 2
RTA_GRID_DEFAULT = 3

RTA_UPDATE_DEFAULT = 0
RTA_UPDATE_REFIT = 1
RTA_UPDATE_REBUILD = 2
RTA_UPDATE_REFIT_OR_REBUILD = 3
RTA_UPDATE_ASYNC_REBUILD = 4

# ----- types --------------------------------------------------------------------------------------

RtaStatus = c_int  # a C enum: int-sized on every ABI librtanim targets
RtaAccel = c_uint32
RtaMotion = c_uint32
RtaBuild = c_uint32
RtaUpdate = c_uint32
RtaGridFlags = c_uint32
RtaObjectId = c_uint32
RtaInstanceId = c_uint32


class RtaContext(ctypes.Structure):
    """Opaque handle; only ever used through a pointer."""

    _fields_ = ()


class RtaRay(ctypes.Structure):
    _fields_ = [
        ("org_x", c_float),
        ("org_y", c_float),
        ("org_z", c_float),
        ("tnear", c_float),
        ("dir_x", c_float),
        ("dir_y", c_float),
        ("dir_z", c_float),
        ("tfar", c_float),
    ]


class RtaHit(ctypes.Structure):
    _fields_ = [
        ("t", c_float),
        ("u", c_float),
        ("v", c_float),
        ("ng_x", c_float),
        ("ng_y", c_float),
        ("ng_z", c_float),
        ("prim_id", c_uint32),
        ("object_id", c_uint32),
        ("instance_id", c_uint32),
    ]


_Lanes = c_float * RTA_PACKET_MAX
_ULanes = c_uint32 * RTA_PACKET_MAX


class RtaPacket(ctypes.Structure):
    _fields_ = [
        ("count", c_uint32),
        ("flags", c_uint32),
        ("org_x", _Lanes),
        ("org_y", _Lanes),
        ("org_z", _Lanes),
        ("dir_x", _Lanes),
        ("dir_y", _Lanes),
        ("dir_z", _Lanes),
        ("tnear", _Lanes),
        ("tfar", _Lanes),
    ]


class RtaPacketHit(ctypes.Structure):
    _fields_ = [
        ("t", _Lanes),
        ("u", _Lanes),
        ("v", _Lanes),
        ("ng_x", _Lanes),
        ("ng_y", _Lanes),
        ("ng_z", _Lanes),
        ("prim_id", _ULanes),
        ("object_id", _ULanes),
        ("instance_id", _ULanes),
    ]


class RtaObjectStats(ctypes.Structure):
    _fields_ = [
        ("accel", RtaAccel),
        ("build", RtaBuild),
        ("update", RtaUpdate),
        ("triangles", c_uint32),
        ("last_update_ms", ctypes.c_double),
        ("sah_cost", c_float),
        ("sah_cost_at_build", c_float),
        ("memory_bytes", ctypes.c_uint64),
    ]


class RtaFrameStats(ctypes.Structure):
    _fields_ = [
        ("frame", ctypes.c_uint64),
        ("update_ms", ctypes.c_double),
        ("top_level_ms", ctypes.c_double),
        ("commit_ms", ctypes.c_double),
        ("objects", c_uint32),
        ("built", c_uint32),
        ("rebuilt", c_uint32),
        ("refitted", c_uint32),
        ("swapped", c_uint32),
        ("unchanged", c_uint32),
        ("instances", ctypes.c_uint64),
        ("triangles", ctypes.c_uint64),
        ("memory_bytes", ctypes.c_uint64),
    ]


# The two callback types. ctypes takes the GIL around each call from C (whatever the thread),
# and a Python exception must never leave one: ctypes would only print it and return garbage.
RtaFilterFn = ctypes.CFUNCTYPE(c_uint32, ctypes.c_void_p, POINTER(RtaRay), POINTER(RtaHit))
RtaErrorFn = ctypes.CFUNCTYPE(None, ctypes.c_void_p, c_int, c_char_p)

_ctx_p = POINTER(RtaContext)
_f32_p = POINTER(c_float)
_u32_p = POINTER(c_uint32)
_u8_p = POINTER(c_uint8)

# name -> (restype, argtypes), in header order. `const T *` and `T *` are the same to ctypes.
PROTOTYPES: Dict[str, Tuple[Any, List[Any]]] = {
    "rta_context_new": (_ctx_p, [c_uint32]),
    "rta_context_free": (None, [_ctx_p]),
    "rta_last_error": (c_char_p, [_ctx_p]),
    "rta_object_set_filter": (RtaStatus, [_ctx_p, RtaObjectId, RtaFilterFn, ctypes.c_void_p]),
    "rta_set_error_callback": (RtaStatus, [_ctx_p, RtaErrorFn, ctypes.c_void_p]),
    "rta_end_frame": (RtaStatus, [_ctx_p]),
    "rta_trace": (RtaStatus, [_ctx_p, POINTER(RtaRay), POINTER(RtaHit), c_size_t, c_uint32]),
    "rta_trace_masked": (
        RtaStatus,
        [_ctx_p, POINTER(RtaRay), POINTER(RtaHit), c_size_t, c_uint32, c_uint32],
    ),
    "rta_occluded": (RtaStatus, [_ctx_p, POINTER(RtaRay), _u8_p, c_size_t, c_uint32]),
    "rta_occluded_masked": (
        RtaStatus,
        [_ctx_p, POINTER(RtaRay), _u8_p, c_size_t, c_uint32, c_uint32],
    ),
    "rta_trace_packet": (RtaStatus, [_ctx_p, POINTER(RtaPacket), POINTER(RtaPacketHit)]),
    "rta_trace_packet_masked": (
        RtaStatus,
        [_ctx_p, POINTER(RtaPacket), POINTER(RtaPacketHit), c_uint32],
    ),
    "rta_occluded_packet": (RtaStatus, [_ctx_p, POINTER(RtaPacket), _u8_p]),
    "rta_occluded_packet_masked": (RtaStatus, [_ctx_p, POINTER(RtaPacket), _u8_p, c_uint32]),
    "rta_begin_object": (RtaStatus, [_ctx_p, RtaAccel, RtaMotion, POINTER(RtaObjectId)]),
    "rta_push_triangles": (RtaStatus, [_ctx_p, _f32_p, c_uint32, _u32_p, c_uint32]),
    "rta_end_object": (RtaStatus, [_ctx_p]),
    "rta_update_vertices": (RtaStatus, [_ctx_p, RtaObjectId, _f32_p, c_uint32]),
    "rta_delete_object": (RtaStatus, [_ctx_p, RtaObjectId]),
    "rta_object_set_build": (RtaStatus, [_ctx_p, RtaObjectId, RtaBuild]),
    "rta_object_set_update": (RtaStatus, [_ctx_p, RtaObjectId, RtaUpdate]),
    "rta_object_set_rebuild_threshold": (RtaStatus, [_ctx_p, RtaObjectId, c_float]),
    "rta_object_stats": (RtaStatus, [_ctx_p, RtaObjectId, POINTER(RtaObjectStats)]),
    "rta_object_background_failures": (RtaStatus, [_ctx_p, RtaObjectId, POINTER(ctypes.c_uint64)]),
    "rta_object_set_lazy_build": (RtaStatus, [_ctx_p, RtaObjectId, c_uint32]),
    "rta_object_set_grid_options": (RtaStatus, [_ctx_p, RtaObjectId, c_float, RtaGridFlags]),
    "rta_object_built_so_far": (
        RtaStatus,
        [_ctx_p, RtaObjectId, POINTER(ctypes.c_uint64), POINTER(ctypes.c_uint64)],
    ),
    "rta_load_identity": (RtaStatus, [_ctx_p]),
    "rta_load_matrix": (RtaStatus, [_ctx_p, _f32_p]),
    "rta_mult_matrix": (RtaStatus, [_ctx_p, _f32_p]),
    "rta_translate": (RtaStatus, [_ctx_p, c_float, c_float, c_float]),
    "rta_rotate": (RtaStatus, [_ctx_p, c_float, c_float, c_float, c_float]),
    "rta_scale": (RtaStatus, [_ctx_p, c_float, c_float, c_float]),
    "rta_push_matrix": (RtaStatus, [_ctx_p]),
    "rta_pop_matrix": (RtaStatus, [_ctx_p]),
    "rta_instantiate": (RtaStatus, [_ctx_p, RtaObjectId, POINTER(RtaInstanceId)]),
    "rta_set_transform": (RtaStatus, [_ctx_p, RtaInstanceId, _f32_p]),
    "rta_set_instance_mask": (RtaStatus, [_ctx_p, RtaInstanceId, c_uint32]),
    "rta_set_instance_object": (RtaStatus, [_ctx_p, RtaInstanceId, RtaObjectId]),
    "rta_frame_stats": (RtaStatus, [_ctx_p, POINTER(RtaFrameStats)]),
    "rta_replace_triangles": (RtaStatus, [_ctx_p, RtaObjectId, _f32_p, c_uint32, _u32_p, c_uint32]),
    "rta_remove_instance": (RtaStatus, [_ctx_p, RtaInstanceId]),
    "rta_version": (c_char_p, []),
}

# ----- finding the library ------------------------------------------------------------------------

if sys.platform == "darwin":
    _FILE = "librtanim.dylib"
elif sys.platform == "win32":
    _FILE = "rtanim.dll"
else:
    _FILE = "librtanim.so"

# bindings/python/rtanim/_lib.py -> the repository root, when the package runs from a checkout
# (PYTHONPATH=bindings/python or `pip install -e bindings/python`).
_HERE = Path(__file__).resolve().parent
_REPO = _HERE.parent.parent.parent

#: Stem of the library a wheel bundles: setup.py builds it as the extension `rtanim._librtanim`,
#: so it is named like one (``_librtanim.cpython-311-x86_64-linux-gnu.so``), though it is a
#: plain C library loaded with ctypes, never imported.
BUNDLED_STEM = "_librtanim"


def bundled_library() -> Optional[Path]:
    """The librtanim a wheel installed next to this file, or None (a source checkout)."""
    found = sorted(
        p
        for p in _HERE.glob(BUNDLED_STEM + ".*")
        if p.suffix in (".so", ".dylib", ".pyd", ".dll") and p.is_file()
    )
    # The exact suffix of this interpreter first, should several have been installed.
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        for p in found:
            if p.name == BUNDLED_STEM + suffix:
                return p
    return found[0] if found else None


def _candidates() -> Iterator[Tuple[str, Optional[str], bool]]:
    """(description, what to pass to CDLL or None, final?) in the order they are tried."""
    bundled = bundled_library()
    if bundled is not None:
        # The library built with the package (a wheel): it matches these bindings by
        # construction, so nothing else is tried.
        yield f"the bundled {bundled}", str(bundled), True
        return
    env = os.environ.get("RTANIM_LIB")
    if env:
        p = Path(env).expanduser()
        if p.is_dir():
            p = p / _FILE
        # An explicit choice is final: falling back silently would hide a wrong setting.
        yield f"RTANIM_LIB={env}", str(p), True
        return
    if (_REPO / "Cargo.toml").is_file():
        # cargo's output directory: <repo>/target unless CARGO_TARGET_DIR moves it.
        target = _REPO / os.environ.get("CARGO_TARGET_DIR", "target")
        for profile in ("release", "debug"):
            p = target / profile / _FILE
            yield str(p), str(p) if p.is_file() else None, False
    else:
        yield "<repo>/target/{release,debug}", None, False  # installed outside a checkout
    found = ctypes.util.find_library("rtanim")
    yield 'ctypes.util.find_library("rtanim")', found, False
    # The library installed into this Python's own prefix (a venv or conda environment).
    p = Path(sys.prefix) / ("Library/bin" if sys.platform == "win32" else "lib") / _FILE
    yield str(p), str(p) if p.is_file() else None, False
    # Last resort: the dynamic loader's own search (LD_LIBRARY_PATH, rpath, ld.so.cache).
    yield f"the system loader ({_FILE})", _FILE, False


def _load() -> Tuple[ctypes.CDLL, str]:
    tried: List[str] = []
    for what, target, final in _candidates():
        if target is None:
            why = " (the package is not in a source checkout)" if what.startswith("<repo>") else ""
            tried.append(f"  {what}: not found{why}")
            continue
        try:
            return ctypes.CDLL(target), target
        except OSError as e:
            tried.append(f"  {what}: {e}")
            if final:
                break
    raise ImportError(
        "rtanim: cannot load the librtanim shared library. Tried, in order:\n"
        + "\n".join(tried)
        + "\nBuild it with `cargo build --release` in the rtanim repository, or set RTANIM_LIB "
        "to the path of librtanim.so."
    )


def _declare(handle: ctypes.CDLL, path: str) -> None:
    missing = [name for name in PROTOTYPES if not hasattr(handle, name)]
    if missing:
        raise ImportError(
            f"rtanim: {path} lacks {', '.join(missing)}; it is older or newer than these "
            f"bindings (header version {RTA_VERSION_MAJOR}.{RTA_VERSION_MINOR}."
            f"{RTA_VERSION_PATCH}). Rebuild it with `cargo build --release`."
        )
    for name, (restype, argtypes) in PROTOTYPES.items():
        f = getattr(handle, name)
        f.restype = restype
        f.argtypes = argtypes


def _check_version(handle: ctypes.CDLL, path: str) -> str:
    raw = handle.rta_version()
    text = raw.decode("ascii", "replace") if raw else ""
    try:
        major, minor, patch = (int(x) for x in text.split("-")[0].split("+")[0].split("."))
    except ValueError:
        raise ImportError(f"rtanim: {path} reports an unreadable version {text!r}") from None
    if major != RTA_VERSION_MAJOR:
        raise ImportError(
            f"rtanim: {path} is version {text}, but these bindings mirror the header of "
            f"{RTA_VERSION_MAJOR}.{RTA_VERSION_MINOR}.{RTA_VERSION_PATCH}; the major versions "
            "differ, so the C API is incompatible. Rebuild the library or update the bindings."
        )
    if minor < RTA_VERSION_MINOR or (major == 0 and minor != RTA_VERSION_MINOR):
        # An older library may lack what the bindings use; before 1.0 any minor step may
        # change the API. Patch levels never matter.
        warnings.warn(
            f"rtanim: library {path} is version {text}, bindings expect "
            f"{RTA_VERSION_MAJOR}.{RTA_VERSION_MINOR}.{RTA_VERSION_PATCH}",
            RuntimeWarning,
            stacklevel=3,
        )
    return text


lib, library_path = _load()
_declare(lib, library_path)
library_version = _check_version(lib, library_path)
