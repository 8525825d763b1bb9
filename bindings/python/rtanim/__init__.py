"""rtanim: Python bindings (ctypes + NumPy) for librtanim, the ray tracing engine for animated
scenes. See bindings/python/README.md; the C contract is include/rtanim.h.

    import numpy as np, rtanim
    with rtanim.Context() as ctx:
        tri = ctx.add_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
        ctx.translate(0, 0, -3)
        ctx.instantiate(tri)
        ctx.end_frame()
        hits = ctx.trace([[0.25, 0.25, 0]], [[0, 0, -1]])
        print(hits.t, hits.prim_id, hits.normal)

The shared library is the one a wheel bundles (``pip install bindings/python`` builds it); without
one (a source checkout), $RTANIM_LIB, then <repo>/target/{release,debug}, then
ctypes.util.find_library("rtanim") and the system loader. ``rtanim.library_path`` says which.

:class:`RayMeshIntersector` offers trimesh-style queries (``intersects_first``,
``intersects_any``, ``intersects_location``) over one mesh.
"""

from . import _lib
from ._lib import lib, library_path
from .arrays import (
    HIT_DTYPE,
    INVALID_ID,
    PACKET_MAX,
    RAY_DTYPE,
    Hits,
    as_rays,
    make_rays,
)
from .context import (
    C_API,
    Accel,
    Build,
    BuiltSoFar,
    Context,
    ErrorFn,
    FilterFn,
    FrameStats,
    GridFlags,
    Instance,
    Motion,
    Object,
    ObjectStats,
    Update,
)
from .errors import (
    Internal,
    InvalidArgument,
    InvalidOperation,
    OutOfMemory,
    RtaError,
    Status,
    UnknownId,
)
from .intersector import RayMeshIntersector
from .off import read_off

#: Version of these bindings, which mirror include/rtanim.h of this version.
__version__ = f"{_lib.RTA_VERSION_MAJOR}.{_lib.RTA_VERSION_MINOR}.{_lib.RTA_VERSION_PATCH}"

VERSION_MAJOR = _lib.RTA_VERSION_MAJOR
VERSION_MINOR = _lib.RTA_VERSION_MINOR
VERSION_PATCH = _lib.RTA_VERSION_PATCH
TRACE_COHERENT = _lib.RTA_TRACE_COHERENT
PACKET_COMMON_ORIGIN = _lib.RTA_PACKET_COMMON_ORIGIN


def version() -> str:
    """The loaded library's version, from ``rta_version()`` ("MAJOR.MINOR.PATCH")."""
    raw: bytes = _lib.lib.rta_version()
    return raw.decode("ascii", "replace")


__all__ = [
    "Accel",
    "Build",
    "BuiltSoFar",
    "C_API",
    "Context",
    "ErrorFn",
    "FilterFn",
    "FrameStats",
    "GridFlags",
    "HIT_DTYPE",
    "Hits",
    "INVALID_ID",
    "Instance",
    "Internal",
    "InvalidArgument",
    "InvalidOperation",
    "Motion",
    "Object",
    "ObjectStats",
    "OutOfMemory",
    "PACKET_COMMON_ORIGIN",
    "PACKET_MAX",
    "RAY_DTYPE",
    "RayMeshIntersector",
    "RtaError",
    "Status",
    "TRACE_COHERENT",
    "UnknownId",
    "Update",
    "VERSION_MAJOR",
    "VERSION_MINOR",
    "VERSION_PATCH",
    "as_rays",
    "lib",
    "library_path",
    "make_rays",
    "read_off",
    "version",
]
