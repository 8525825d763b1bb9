"""NumPy layouts of the C structs and the conversions used at the C boundary.

The rule everywhere: an array that already has the layout the C function reads (C-contiguous,
the right dtype, aligned) is passed by pointer as it is; anything else is converted exactly
once, with ``np.ascontiguousarray`` or by packing into the struct dtype.
"""

from __future__ import annotations

import ctypes

from typing import Any, Iterator, Mapping, Optional, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike, DTypeLike, NDArray

from . import _lib
from .errors import InvalidArgument

__all__ = [
    "RAY_DTYPE",
    "HIT_DTYPE",
    "INVALID_ID",
    "PACKET_MAX",
    "make_rays",
    "as_rays",
    "as_vertices",
    "as_triangles",
    "as_matrix",
    "Hits",
]

INVALID_ID = _lib.RTA_INVALID_ID
PACKET_MAX = _lib.RTA_PACKET_MAX

_U32_MAX = 0xFFFFFFFF

#: Layout of ``RtaRay``: origin, tnear, direction, tfar; 32 bytes.
RAY_DTYPE = np.dtype(
    [
        ("org_x", np.float32),
        ("org_y", np.float32),
        ("org_z", np.float32),
        ("tnear", np.float32),
        ("dir_x", np.float32),
        ("dir_y", np.float32),
        ("dir_z", np.float32),
        ("tfar", np.float32),
    ],
    align=True,
)

#: Layout of ``RtaHit``; 36 bytes.
HIT_DTYPE = np.dtype(
    [
        ("t", np.float32),
        ("u", np.float32),
        ("v", np.float32),
        ("ng_x", np.float32),
        ("ng_y", np.float32),
        ("ng_z", np.float32),
        ("prim_id", np.uint32),
        ("object_id", np.uint32),
        ("instance_id", np.uint32),
    ],
    align=True,
)


def _same_as_struct(dt: "np.dtype[Any]", st: Any) -> bool:
    names = dt.names or ()
    if dt.itemsize != ctypes.sizeof(st) or list(names) != [f[0] for f in st._fields_]:
        return False
    fields: Mapping[str, Any] = dt.fields or {}
    return all(fields[name][1] == getattr(st, name).offset for name in names)


# The NumPy layouts must be the C ones, or zero-copy passing would be wrong.
assert _same_as_struct(RAY_DTYPE, _lib.RtaRay)
assert _same_as_struct(HIT_DTYPE, _lib.RtaHit)

_RAY_NAMES: Tuple[str, ...] = RAY_DTYPE.names or ()


def _aligned(a: NDArray[Any], alignment: int = 4) -> bool:
    return a.ctypes.data % alignment == 0


def _fits_u32(n: int, what: str) -> int:
    if n > _U32_MAX:
        raise InvalidArgument(f"{what}: {n} exceeds the C API's limit of 2^32 - 1")
    return n


def as_vertices(vertices: ArrayLike, what: str = "vertices") -> NDArray[np.float32]:
    """``vertices`` as a C-contiguous (N, 3) float32 array, the input itself when it already is.

    Accepts any real array of shape (N, 3), or a flat one of 3N values.
    """
    a = np.asarray(vertices)
    if a.dtype.kind not in "fiu":
        raise InvalidArgument(f"{what} must be real numbers, not dtype {a.dtype}")
    if a.ndim == 1 and a.size % 3 == 0:
        a = a.reshape(-1, 3)
    if a.ndim != 2 or a.shape[1] != 3:
        raise InvalidArgument(f"{what} must have shape (N, 3), not {a.shape}")
    a = np.ascontiguousarray(a, dtype=np.float32)
    if not _aligned(a):
        a = a.copy()
    _fits_u32(a.shape[0], f"{what} count")
    return a


def as_triangles(triangles: ArrayLike, what: str = "triangles") -> NDArray[np.uint32]:
    """``triangles`` as a C-contiguous (M, 3) uint32 array, the input itself when it already is.

    Accepts any integer array of shape (M, 3) (or 3M flat); values must lie in 0..2^32-1.
    """
    a = np.asarray(triangles)
    if a.dtype.kind not in "iu":
        raise InvalidArgument(f"{what} must be integers, not dtype {a.dtype}")
    if a.ndim == 1 and a.size % 3 == 0:
        a = a.reshape(-1, 3)
    if a.ndim != 2 or a.shape[1] != 3:
        raise InvalidArgument(f"{what} must have shape (M, 3), not {a.shape}")
    if a.dtype != np.uint32 and a.size:
        lo, hi = int(a.min()), int(a.max())
        if lo < 0 or hi > _U32_MAX:
            raise InvalidArgument(f"{what} has index {lo if lo < 0 else hi}, not a uint32")
    a = np.ascontiguousarray(a, dtype=np.uint32)
    if not _aligned(a):
        a = a.copy()
    _fits_u32(a.shape[0], f"{what} count")
    return a


def as_matrix(m: ArrayLike, what: str = "matrix") -> NDArray[np.float32]:
    """A 3x4 row-major affine matrix as 12 contiguous float32 (translation in m[3], m[7], m[11]).

    Accepts shape (3, 4), (12,), or (4, 4) whose last row is (0, 0, 0, 1).
    """
    a = np.asarray(m)
    if a.dtype.kind not in "fiu":
        raise InvalidArgument(f"{what} must be real numbers, not dtype {a.dtype}")
    if a.shape == (4, 4):
        if not np.array_equal(a[3], [0, 0, 0, 1]):
            raise InvalidArgument(f"{what} is 4x4 but not affine (last row must be 0 0 0 1)")
        a = a[:3]
    if a.shape not in ((3, 4), (12,)):
        raise InvalidArgument(f"{what} must have shape (3, 4), (12,) or (4, 4), not {a.shape}")
    return np.ascontiguousarray(a, dtype=np.float32).reshape(12)


def _real(x: ArrayLike, what: str) -> NDArray[Any]:
    a = np.asarray(x)
    if a.dtype.kind not in "fiu":
        raise InvalidArgument(f"{what} must be real numbers, not dtype {a.dtype}")
    return a


def make_rays(
    origins: ArrayLike, directions: ArrayLike, tnear: ArrayLike = 0.0, tfar: ArrayLike = np.inf
) -> NDArray[Any]:
    """Packs rays into a new array of :data:`RAY_DTYPE`.

    ``origins`` and ``directions`` have shape (..., 3) and broadcast against each other and
    against ``tnear`` and ``tfar`` (scalars or arrays of the leading shape). The result has the
    broadcast leading shape, e.g. (H, W) for one ray per pixel.
    """
    o = _real(origins, "origins")
    d = _real(directions, "directions")
    if o.ndim < 1 or o.shape[-1] != 3:
        raise InvalidArgument(f"origins must have shape (..., 3), not {o.shape}")
    if d.ndim < 1 or d.shape[-1] != 3:
        raise InvalidArgument(f"directions must have shape (..., 3), not {d.shape}")
    tn = _real(tnear, "tnear")
    tf = _real(tfar, "tfar")
    try:
        shape = np.broadcast_shapes(o.shape[:-1], d.shape[:-1], tn.shape, tf.shape)
    except ValueError:
        raise InvalidArgument(
            f"ray arrays do not broadcast: origins {o.shape}, directions {d.shape}, "
            f"tnear {tn.shape}, tfar {tf.shape}"
        ) from None
    rays = np.empty(shape, RAY_DTYPE)
    for i, axis in enumerate("xyz"):
        rays["org_" + axis] = o[..., i]
        rays["dir_" + axis] = d[..., i]
    rays["tnear"] = tn
    rays["tfar"] = tf
    return rays


def as_rays(rays: ArrayLike) -> NDArray[Any]:
    """``rays`` as a C-contiguous, aligned array of :data:`RAY_DTYPE`; the input itself when it
    already is one (zero copy). Other structured arrays with the same field names are copied
    field by field (by name, whatever their order or float type)."""
    a = np.asarray(rays)
    if a.dtype == RAY_DTYPE:
        if a.flags.c_contiguous and _aligned(a):
            return a
        return np.array(a, dtype=RAY_DTYPE, order="C", copy=True)
    if a.dtype.names is None or not set(_RAY_NAMES) <= set(a.dtype.names):
        raise InvalidArgument(
            "rays must be a structured array with fields "
            f"{', '.join(_RAY_NAMES)} (see rtanim.RAY_DTYPE), or pass origins and "
            f"directions separately; got dtype {a.dtype}"
        )
    out = np.empty(a.shape, RAY_DTYPE)
    for name in _RAY_NAMES:
        out[name] = a[name]
    return out


def check_hits_out(out: Union[NDArray[Any], Hits], n: int) -> NDArray[Any]:
    """Validates a caller-provided hits array that the C call fills in place."""
    if isinstance(out, Hits):
        out = out.array
    if not isinstance(out, np.ndarray) or out.dtype != HIT_DTYPE:
        raise InvalidArgument("out must be a NumPy array of rtanim.HIT_DTYPE")
    if not (out.flags.c_contiguous and out.flags.writeable and _aligned(out)):
        raise InvalidArgument("out must be C-contiguous, writeable and 4-byte aligned")
    if out.size != n:
        raise InvalidArgument(f"out holds {out.size} hits for {n} rays")
    return out


def check_flags_out(out: NDArray[Any], n: int) -> NDArray[np.uint8]:
    """Validates a caller-provided bool/uint8 array for occlusion results; returns a uint8 view."""
    if not isinstance(out, np.ndarray) or out.dtype not in (np.bool_, np.uint8):
        raise InvalidArgument("out must be a NumPy array of dtype bool or uint8")
    if not (out.flags.c_contiguous and out.flags.writeable):
        raise InvalidArgument("out must be C-contiguous and writeable")
    if out.size != n:
        raise InvalidArgument(f"out holds {out.size} results for {n} rays")
    return out.view(np.uint8)


class Hits:
    """Results of a trace: a structured array of :data:`HIT_DTYPE` (``.array``, the very memory
    the C call wrote) with convenience accessors. Every accessor is a view, not a copy.

    ``np.asarray(hits)`` gives the structured array; indexing with a field name or an index
    works as on it (slices give :class:`Hits` again).
    """

    __slots__ = ("array",)

    def __init__(self, array: NDArray[Any]) -> None:
        if not isinstance(array, np.ndarray) or array.dtype != HIT_DTYPE:
            raise InvalidArgument("Hits wraps an array of rtanim.HIT_DTYPE")
        self.array = array

    # --- array protocol
    def __array__(self, dtype: Optional[DTypeLike] = None, copy: Optional[bool] = None) -> NDArray[Any]:
        if dtype is None or np.dtype(dtype) == self.array.dtype:
            return self.array.copy() if copy else self.array
        return self.array.astype(dtype)

    def __len__(self) -> int:
        return len(self.array)

    def __getitem__(self, key: Any) -> Any:
        r = self.array[key]
        if isinstance(r, np.ndarray) and r.dtype == HIT_DTYPE:
            return Hits(r)
        return r

    def __iter__(self) -> Iterator[Any]:
        return iter(self.array)

    def __repr__(self) -> str:
        return f"Hits(shape={self.shape}, hits={self.count})"

    @property
    def shape(self) -> Tuple[int, ...]:
        return self.array.shape

    @property
    def size(self) -> int:
        return self.array.size

    # --- fields
    @property
    def t(self) -> NDArray[Any]:
        """Distance in units of the ray direction; ``inf`` for misses."""
        return self.array["t"]

    @property
    def u(self) -> NDArray[Any]:
        return self.array["u"]

    @property
    def v(self) -> NDArray[Any]:
        return self.array["v"]

    def _vec(self, first: str, n: int) -> NDArray[Any]:
        base = self.array[first]
        view: NDArray[Any] = np.lib.stride_tricks.as_strided(
            base, shape=base.shape + (n,), strides=base.strides + (4,)
        )
        return view

    @property
    def uv(self) -> NDArray[Any]:
        """Barycentrics (..., 2): ``p = (1-u-v) v0 + u v1 + v v2``."""
        return self._vec("u", 2)

    @property
    def normal(self) -> NDArray[Any]:
        """Unit geometric normals (..., 3) of the world-space triangles."""
        return self._vec("ng_x", 3)

    @property
    def prim_id(self) -> NDArray[Any]:
        return self.array["prim_id"]

    @property
    def object_id(self) -> NDArray[Any]:
        return self.array["object_id"]

    @property
    def instance_id(self) -> NDArray[Any]:
        return self.array["instance_id"]

    # --- derived
    @property
    def mask(self) -> NDArray[Any]:
        """True where the ray hit something (a new bool array)."""
        hit: NDArray[np.bool_] = self.array["instance_id"] != INVALID_ID
        return hit

    @property
    def count(self) -> int:
        """Number of rays that hit."""
        return int(np.count_nonzero(self.mask))

    def points(self, rays: ArrayLike) -> NDArray[np.float32]:
        """Hit points ``org + t * dir`` (..., 3) in float32 for the rays these hits belong to
        (NaN for misses)."""
        r = np.asarray(rays)
        t = np.where(self.mask, self.t, np.nan).astype(np.float32)
        return np.stack(
            [r["org_" + a] + t * r["dir_" + a] for a in "xyz"], axis=-1
        ).astype(np.float32, copy=False)
