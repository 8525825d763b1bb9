"""The Pythonic layer: :class:`Context`, :class:`Object`, :class:`Instance`."""

from __future__ import annotations

import contextlib
import ctypes
import enum
import operator
from typing import Optional, Union

import numpy as np

from . import _lib
from .arrays import (
    HIT_DTYPE,
    PACKET_MAX,
    Hits,
    as_matrix,
    as_rays,
    as_triangles,
    as_vertices,
    check_flags_out,
    check_hits_out,
    make_rays,
)
from .errors import InvalidArgument, InvalidOperation, RtaError, error_for_status

__all__ = ["Accel", "Motion", "Context", "Object", "Instance"]

_U32_MAX = 0xFFFFFFFF

_f32_p = ctypes.POINTER(ctypes.c_float)
_u32_p = ctypes.POINTER(ctypes.c_uint32)
_u8_p = ctypes.POINTER(ctypes.c_uint8)
_ray_p = ctypes.POINTER(_lib.RtaRay)
_hit_p = ctypes.POINTER(_lib.RtaHit)


class Accel(enum.IntEnum):
    """``RTA_ACCEL_*``: the engine of an object."""

    AUTO = _lib.RTA_ACCEL_AUTO
    BVH = _lib.RTA_ACCEL_BVH
    KDTREE = _lib.RTA_ACCEL_KDTREE
    GRID = _lib.RTA_ACCEL_GRID


class Motion(enum.IntEnum):
    """``RTA_MOTION_*``: STATIC (never updated), DEFORMABLE (refitted), DYNAMIC (rebuilt)."""

    STATIC = _lib.RTA_MOTION_STATIC
    DEFORMABLE = _lib.RTA_MOTION_DEFORMABLE
    DYNAMIC = _lib.RTA_MOTION_DYNAMIC


def _enum_value(enum_cls, value, what: str) -> int:
    if isinstance(value, str):
        key = value.strip().upper().replace("-", "").replace("_", "")
        try:
            return int(enum_cls[key])
        except KeyError:
            names = ", ".join(repr(m.name.lower()) for m in enum_cls)
            raise InvalidArgument(f"unknown {what} {value!r}; expected one of {names}") from None
    return _u32(value, what)  # plain integers go to the library, which rejects unknown ones


def _u32(value, what: str) -> int:
    try:
        v = operator.index(value)
    except TypeError:
        raise InvalidArgument(f"{what} must be an integer, not {type(value).__name__}") from None
    if not 0 <= v <= _U32_MAX:
        raise InvalidArgument(f"{what} {v} is not a uint32")
    return v


def _floats(values, n: int, what: str):
    """A tuple of ``n`` Python floats from a scalar sequence."""
    a = np.asarray(values, dtype=np.float64).reshape(-1)
    if a.size != n:
        raise InvalidArgument(f"{what} needs {n} numbers, got {a.size}")
    return tuple(float(x) for x in a)


class Object:
    """An object (a triangle mesh with its acceleration structure) of a :class:`Context`.

    Compares and hashes by (context, id); ``int(obj)`` is the library's id. Invisible until
    instantiated.
    """

    __slots__ = ("context", "id", "accel", "motion", "vertex_count", "triangle_count")

    def __init__(self, context: "Context", id: int, accel: int, motion: int):
        self.context = context
        self.id = id
        self.accel = Accel(accel) if accel in Accel._value2member_map_ else accel
        self.motion = Motion(motion) if motion in Motion._value2member_map_ else motion
        self.vertex_count = 0
        self.triangle_count = 0

    def __index__(self) -> int:
        return self.id

    __int__ = __index__

    def __eq__(self, other) -> bool:
        return isinstance(other, Object) and other.context is self.context and other.id == self.id

    def __hash__(self) -> int:
        return hash((id(self.context), "object", self.id))

    def __repr__(self) -> str:
        return (
            f"Object(id={self.id}, accel={getattr(self.accel, 'name', self.accel)}, "
            f"motion={getattr(self.motion, 'name', self.motion)}, "
            f"vertices={self.vertex_count}, triangles={self.triangle_count})"
        )

    def update_vertices(self, vertices) -> None:
        self.context.update_vertices(self, vertices)

    def instantiate(self, matrix=None) -> "Instance":
        return self.context.instantiate(self, matrix)

    def delete(self) -> None:
        self.context.delete_object(self)


class Instance:
    """A placement of an :class:`Object` in the scene; ``int(inst)`` is the library's id."""

    __slots__ = ("context", "id", "object")

    def __init__(self, context: "Context", id: int, obj: Optional[Object]):
        self.context = context
        self.id = id
        self.object = obj

    def __index__(self) -> int:
        return self.id

    __int__ = __index__

    def __eq__(self, other) -> bool:
        return (
            isinstance(other, Instance) and other.context is self.context and other.id == self.id
        )

    def __hash__(self) -> int:
        return hash((id(self.context), "instance", self.id))

    def __repr__(self) -> str:
        obj = self.object.id if self.object is not None else "?"
        return f"Instance(id={self.id}, object={obj})"

    def set_transform(self, matrix) -> None:
        self.context.set_transform(self, matrix)

    def remove(self) -> None:
        self.context.remove_instance(self)


ObjectLike = Union[Object, int]
InstanceLike = Union[Instance, int]


class Context:
    """An rtanim context: a scene being edited plus the frames committed from it.

    ``Context(build_threads=0)`` starts a context whose acceleration structure builds run on
    ``build_threads`` threads of its own (0: one per core). Use it as a context manager, or call
    :meth:`close`, to free it deterministically; it is also freed when garbage collected.

    Editing methods (objects, matrices, instances, :meth:`end_frame`) may be called from any
    thread; tracing methods may run on many threads at once, concurrently with edits (ctypes
    releases the GIL during every C call). :meth:`close` must not race with other calls.
    """

    def __init__(self, build_threads: int = 0):
        self._ptr = None
        self._open: Optional[Object] = None
        n = _u32(build_threads, "build_threads")
        ptr = _lib.lib.rta_context_new(n)
        if not ptr:
            msg = _lib.lib.rta_last_error(None)
            raise RtaError(_decode(msg), None, "rta_context_new")
        self._ptr = ptr

    # ----- lifetime ------------------------------------------------------------------------------

    def close(self) -> None:
        """Frees the context and everything in it; later calls raise InvalidOperation.
        Closing twice is harmless."""
        ptr, self._ptr = self._ptr, None
        if ptr:
            _lib.lib.rta_context_free(ptr)

    @property
    def closed(self) -> bool:
        return not self._ptr

    def __enter__(self) -> "Context":
        self._handle()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # interpreter shutdown: modules may be gone already
            pass

    def __repr__(self) -> str:
        return "Context(closed)" if self.closed else f"Context(0x{self._address():x})"

    def _address(self) -> int:
        return ctypes.cast(self._ptr, ctypes.c_void_p).value or 0

    def _handle(self):
        if not self._ptr:
            raise InvalidOperation("the context is closed")
        return self._ptr

    @property
    def _as_parameter_(self):
        """Lets a Context be passed straight to the raw functions of ``rtanim.lib``."""
        return self._handle()

    @property
    def last_error(self) -> str:
        """``rta_last_error`` for this context on the calling thread ("" if none)."""
        return _decode(_lib.lib.rta_last_error(self._handle()))

    def _call(self, name: str, *args) -> None:
        ptr = self._handle()
        status = getattr(_lib.lib, name)(ptr, *args)
        if status != 0:
            raise error_for_status(status, _decode(_lib.lib.rta_last_error(ptr)), name)

    # ----- ids -----------------------------------------------------------------------------------

    def _object_id(self, obj) -> int:
        if isinstance(obj, Instance):
            raise InvalidArgument(f"expected an Object or object id, got {obj!r}")
        if isinstance(obj, Object) and obj.context is not self:
            raise InvalidArgument(f"{obj!r} belongs to another context")
        return _u32(obj, "object id")

    def _instance_id(self, inst) -> int:
        if isinstance(inst, Object):
            raise InvalidArgument(f"expected an Instance or instance id, got {inst!r}")
        if isinstance(inst, Instance) and inst.context is not self:
            raise InvalidArgument(f"{inst!r} belongs to another context")
        return _u32(inst, "instance id")

    # ----- objects -------------------------------------------------------------------------------

    def begin_object(self, accel="auto", motion="static") -> Object:
        """Opens a new object (``rta_begin_object``). ``accel``: "auto" or "bvh" (or an
        :class:`Accel`); ``motion``: "static", "deformable" or "dynamic" (or a :class:`Motion`).
        """
        a = _enum_value(Accel, accel, "accel")
        m = _enum_value(Motion, motion, "motion")
        out = ctypes.c_uint32(_lib.RTA_INVALID_ID)
        self._call("rta_begin_object", a, m, ctypes.byref(out))
        self._open = Object(self, out.value, a, m)
        return self._open

    def push_triangles(self, vertices, triangles) -> None:
        """Appends triangles to the open object (``rta_push_triangles``): ``vertices`` (N, 3)
        float32 and ``triangles`` (M, 3) uint32 indices into this call's vertices. Arrays with
        that layout are passed without copying."""
        v = as_vertices(vertices)
        t = as_triangles(triangles)
        self._call(
            "rta_push_triangles",
            v.ctypes.data_as(_f32_p),
            v.shape[0],
            t.ctypes.data_as(_u32_p),
            t.shape[0],
        )
        if self._open is not None:
            self._open.vertex_count += v.shape[0]
            self._open.triangle_count += t.shape[0]

    def end_object(self) -> Object:
        """Closes the open object and builds its structure (``rta_end_object``)."""
        self._call("rta_end_object")
        obj, self._open = self._open, None
        return obj

    @contextlib.contextmanager
    def object(self, accel="auto", motion="static"):
        """``with ctx.object("bvh", "deformable") as obj: ctx.push_triangles(...)``: begins an
        object, yields it, and ends it when the block completes. If the block raises, the
        half-made object is ended and deleted and the exception propagates."""
        obj = self.begin_object(accel, motion)
        try:
            yield obj
        except BaseException:
            self._abandon(obj)
            raise
        self.end_object()

    def _abandon(self, obj: Object) -> None:
        try:
            self.end_object()
            self.delete_object(obj)
        except RtaError:
            pass

    def add_mesh(self, vertices, triangles, accel="auto", motion="static") -> Object:
        """Defines an object from one mesh: begin, push, end. Returns the built object."""
        v = as_vertices(vertices)
        t = as_triangles(triangles)
        obj = self.begin_object(accel, motion)
        try:
            self.push_triangles(v, t)
        except BaseException:
            self._abandon(obj)
            raise
        return self.end_object()

    def update_vertices(self, obj: ObjectLike, vertices) -> None:
        """New positions for all vertices of a deformable or dynamic object (in push order),
        applied at the next :meth:`end_frame`."""
        oid = self._object_id(obj)
        v = as_vertices(vertices)
        self._call("rta_update_vertices", oid, v.ctypes.data_as(_f32_p), v.shape[0])

    def delete_object(self, obj: ObjectLike) -> None:
        """Deletes an object and all its instances from the next frame on."""
        self._call("rta_delete_object", self._object_id(obj))

    # ----- matrix stack --------------------------------------------------------------------------

    def load_identity(self) -> None:
        self._call("rta_load_identity")

    def load_matrix(self, m) -> None:
        """Sets the current matrix to ``m``: 3x4 row-major (or 12 floats, or affine 4x4)."""
        a = as_matrix(m)
        self._call("rta_load_matrix", a.ctypes.data_as(_f32_p))

    def mult_matrix(self, m) -> None:
        """``current = current * m``."""
        a = as_matrix(m)
        self._call("rta_mult_matrix", a.ctypes.data_as(_f32_p))

    def translate(self, x, y=None, z=None) -> None:
        """Post-multiplies by a translation: ``translate(x, y, z)`` or ``translate((x, y, z))``."""
        v = _floats(x if y is None and z is None else (x, y, z), 3, "translate")
        self._call("rta_translate", *v)

    def rotate(self, degrees, *axis) -> None:
        """Post-multiplies by a rotation of ``degrees`` about an axis (counter-clockwise looking
        down the axis, as glRotate): ``rotate(90, (0, 1, 0))`` or ``rotate(90, 0, 1, 0)``."""
        if len(axis) == 1:
            axis = axis[0]
        a = _floats(axis, 3, "rotation axis")
        self._call("rta_rotate", float(degrees), *a)

    def scale(self, x, y=None, z=None) -> None:
        """Post-multiplies by a scale: ``scale(s)`` (uniform), ``scale(x, y, z)`` or
        ``scale((x, y, z))``."""
        if y is None and z is None:
            s = np.asarray(x, dtype=np.float64).reshape(-1)
            v = (float(s[0]),) * 3 if s.size == 1 else _floats(s, 3, "scale")
        else:
            v = _floats((x, y, z), 3, "scale")
        self._call("rta_scale", *v)

    def push_matrix(self) -> None:
        self._call("rta_push_matrix")

    def pop_matrix(self) -> None:
        self._call("rta_pop_matrix")

    @contextlib.contextmanager
    def matrix(self):
        """``with ctx.matrix(): ctx.translate(...); ctx.instantiate(obj)`` - push on entry,
        pop on exit (even on an exception)."""
        self.push_matrix()
        try:
            yield self
        finally:
            self.pop_matrix()

    # ----- instances -----------------------------------------------------------------------------

    def instantiate(self, obj: ObjectLike, matrix=None) -> Instance:
        """Places ``obj`` with the current matrix, or with ``matrix`` if given (the current
        matrix is then left unchanged). Visible from the next frame on."""
        oid = self._object_id(obj)
        out = ctypes.c_uint32(_lib.RTA_INVALID_ID)
        if matrix is None:
            self._call("rta_instantiate", oid, ctypes.byref(out))
        else:
            m = as_matrix(matrix)
            self.push_matrix()
            try:
                self._call("rta_load_matrix", m.ctypes.data_as(_f32_p))
                self._call("rta_instantiate", oid, ctypes.byref(out))
            finally:
                self.pop_matrix()
        return Instance(self, out.value, obj if isinstance(obj, Object) else None)

    def set_transform(self, inst: InstanceLike, m) -> None:
        """Replaces an instance's object-to-world matrix (3x4 row-major) from the next frame."""
        iid = self._instance_id(inst)
        a = as_matrix(m)
        self._call("rta_set_transform", iid, a.ctypes.data_as(_f32_p))

    def remove_instance(self, inst: InstanceLike) -> None:
        self._call("rta_remove_instance", self._instance_id(inst))

    # ----- frames and tracing --------------------------------------------------------------------

    def end_frame(self) -> None:
        """Commits the edits since the last frame; tracing sees the new frame afterwards."""
        self._call("rta_end_frame")

    def _rays(self, rays_or_origins, directions, tnear, tfar) -> np.ndarray:
        if directions is None:
            if tnear is not None or tfar is not None:
                raise InvalidArgument(
                    "tnear and tfar are fields of a rays array; set rays['tnear'] and "
                    "rays['tfar'] instead of passing them"
                )
            return as_rays(rays_or_origins)
        return make_rays(
            rays_or_origins,
            directions,
            0.0 if tnear is None else tnear,
            np.inf if tfar is None else tfar,
        )

    @staticmethod
    def _flags(coherent: bool, flags: int) -> int:
        return _u32(flags, "flags") | (_lib.RTA_TRACE_COHERENT if coherent else 0)

    def trace(
        self,
        rays_or_origins,
        directions=None,
        tnear=None,
        tfar=None,
        *,
        out=None,
        coherent: bool = False,
        flags: int = 0,
    ) -> Hits:
        """Closest hits against the last committed frame (``rta_trace``).

        Either ``trace(rays)`` with a structured array of :data:`rtanim.RAY_DTYPE` (passed
        without copying when C-contiguous; its own tnear/tfar fields apply), or
        ``trace(origins, directions, tnear=0, tfar=inf)`` with (..., 3) arrays (and scalars or
        arrays for the interval) that are packed into one. ``out``: an optional C-contiguous
        :data:`HIT_DTYPE` array of the same size to fill in place. Returns :class:`Hits` over
        the filled array, shaped like the rays. ``coherent`` sets RTA_TRACE_COHERENT.
        """
        rays = self._rays(rays_or_origins, directions, tnear, tfar)
        f = self._flags(coherent, flags)
        hits = np.empty(rays.shape, HIT_DTYPE) if out is None else check_hits_out(out, rays.size)
        self._call(
            "rta_trace", rays.ctypes.data_as(_ray_p), hits.ctypes.data_as(_hit_p), rays.size, f
        )
        return Hits(hits)

    def occluded(
        self,
        rays_or_origins,
        directions=None,
        tnear=None,
        tfar=None,
        *,
        out=None,
        coherent: bool = False,
        flags: int = 0,
    ) -> np.ndarray:
        """Whether anything lies within (tnear, tfar) of each ray (``rta_occluded``), as a bool
        array shaped like the rays (``out``: optional bool/uint8 array to fill in place)."""
        rays = self._rays(rays_or_origins, directions, tnear, tfar)
        f = self._flags(coherent, flags)
        if out is None:
            res = np.empty(rays.shape, np.uint8)
            buf = res
        else:
            res = out
            buf = check_flags_out(out, rays.size)
        self._call("rta_occluded", rays.ctypes.data_as(_ray_p), buf.ctypes.data_as(_u8_p), rays.size, f)
        return res.view(np.bool_) if out is None else res

    # ----- packets -------------------------------------------------------------------------------

    def _packet(self, rays_or_origins, directions, tnear, tfar, common_origin: bool):
        rays = self._rays(rays_or_origins, directions, tnear, tfar).reshape(-1)
        n = rays.size
        if n > PACKET_MAX:
            raise InvalidArgument(f"a packet holds at most {PACKET_MAX} rays, got {n}")
        p = _lib.RtaPacket()
        p.count = n
        p.flags = _lib.RTA_PACKET_COMMON_ORIGIN if common_origin else 0
        for name in ("org_x", "org_y", "org_z", "dir_x", "dir_y", "dir_z", "tnear", "tfar"):
            np.ctypeslib.as_array(getattr(p, name))[:n] = rays[name]
        return p, n

    def trace_packet(
        self, rays_or_origins, directions=None, tnear=None, tfar=None, *, common_origin=False
    ) -> Hits:
        """Closest hits of 1..256 rays traced together (``rta_trace_packet``); same inputs as
        :meth:`trace`. ``common_origin`` promises all rays start at ray 0's origin. Returns
        :class:`Hits` of shape (n,)."""
        p, n = self._packet(rays_or_origins, directions, tnear, tfar, common_origin)
        out = _lib.RtaPacketHit()
        self._call("rta_trace_packet", ctypes.byref(p), ctypes.byref(out))
        hits = np.empty(n, HIT_DTYPE)
        for name in HIT_DTYPE.names:
            hits[name] = np.ctypeslib.as_array(getattr(out, name))[:n]
        return Hits(hits)

    def occluded_packet(
        self, rays_or_origins, directions=None, tnear=None, tfar=None, *, common_origin=False
    ) -> np.ndarray:
        """Occlusion of 1..256 rays traced together (``rta_occluded_packet``): bool array (n,)."""
        p, n = self._packet(rays_or_origins, directions, tnear, tfar, common_origin)
        occ = np.zeros(PACKET_MAX, np.uint8)  # the C side may use all RTA_PACKET_MAX bytes
        self._call("rta_occluded_packet", ctypes.byref(p), occ.ctypes.data_as(_u8_p))
        return occ[:n].view(np.bool_)


def _decode(msg) -> str:
    if msg is None:
        return ""
    return msg.decode("utf-8", "replace")
