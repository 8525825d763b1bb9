"""The Pythonic layer: :class:`Context`, :class:`Object`, :class:`Instance`.

Every function of include/rtanim.h is reached through a method here (or
:func:`rtanim.version`); :data:`C_API` maps each C function to the method that calls it, and
the tests check that map against the header, so a function added to the C API and not yet
wrapped makes them fail.
"""

from __future__ import annotations

import contextlib
import ctypes
import enum
import operator
import sys
import threading
import traceback
from dataclasses import dataclass
from typing import (
    Any,
    Callable,
    Dict,
    Iterator,
    List,
    NamedTuple,
    Optional,
    Tuple,
    Type,
    TypeVar,
    Union,
)

import numpy as np
from numpy.typing import ArrayLike, NDArray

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
from .errors import InvalidArgument, InvalidOperation, RtaError, Status, error_for_status

__all__ = [
    "Accel",
    "Motion",
    "Build",
    "Update",
    "GridFlags",
    "ObjectStats",
    "BuiltSoFar",
    "Context",
    "Object",
    "Instance",
    "FilterFn",
    "ErrorFn",
    "C_API",
]

_U32_MAX = 0xFFFFFFFF

_f32_p = ctypes.POINTER(ctypes.c_float)
_u32_p = ctypes.POINTER(ctypes.c_uint32)
_u8_p = ctypes.POINTER(ctypes.c_uint8)
_ray_p = ctypes.POINTER(_lib.RtaRay)
_hit_p = ctypes.POINTER(_lib.RtaHit)

#: Which Python callable calls each C function of include/rtanim.h ("Context.x" is a method,
#: a property's getter for properties; "rtanim.x" a module-level function). The tests check it
#: both ways against the header, and that each callable's source names its C function. When
#: the C API grows, add the method here and to the header test's view of the world.
C_API: Dict[str, str] = {
    "rta_object_set_filter": "Context.set_filter",
    "rta_set_error_callback": "Context.set_error_callback",
    "rta_end_frame": "Context.end_frame",
    "rta_trace": "Context.trace",
    "rta_trace_masked": "Context.trace",
    "rta_occluded": "Context.occluded",
    "rta_occluded_masked": "Context.occluded",
    "rta_trace_packet": "Context.trace_packet",
    "rta_trace_packet_masked": "Context.trace_packet",
    "rta_occluded_packet": "Context.occluded_packet",
    "rta_occluded_packet_masked": "Context.occluded_packet",
    "rta_context_new": "Context.__init__",
    "rta_context_free": "Context.close",
    "rta_last_error": "Context.last_error",
    "rta_begin_object": "Context.begin_object",
    "rta_push_triangles": "Context.push_triangles",
    "rta_end_object": "Context.end_object",
    "rta_update_vertices": "Context.update_vertices",
    "rta_delete_object": "Context.delete_object",
    "rta_object_set_build": "Context.set_build",
    "rta_object_set_update": "Context.set_update",
    "rta_object_set_rebuild_threshold": "Context.set_rebuild_threshold",
    "rta_object_stats": "Context.object_stats",
    "rta_object_set_lazy_build": "Context.set_lazy_build",
    "rta_object_set_grid_options": "Context.set_grid_options",
    "rta_object_built_so_far": "Context.built_so_far",
    "rta_object_background_failures": "Context.background_failures",
    "rta_load_identity": "Context.load_identity",
    "rta_load_matrix": "Context.load_matrix",
    "rta_mult_matrix": "Context.mult_matrix",
    "rta_translate": "Context.translate",
    "rta_rotate": "Context.rotate",
    "rta_scale": "Context.scale",
    "rta_push_matrix": "Context.push_matrix",
    "rta_pop_matrix": "Context.pop_matrix",
    "rta_instantiate": "Context.instantiate",
    "rta_set_transform": "Context.set_transform",
    "rta_set_instance_mask": "Context.set_instance_mask",
    "rta_set_instance_object": "Context.set_instance_object",
    "rta_frame_stats": "Context.frame_stats",
    "rta_replace_triangles": "Context.replace_triangles",
    "rta_remove_instance": "Context.remove_instance",
    "rta_version": "rtanim.version",
}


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


class Build(enum.IntEnum):
    """``RTA_BUILD_*``: how an object's structure is built. Each engine has its own builders
    (the BVH 1-15, the kd-tree 16-31, the grid 32-47); the library rejects the others."""

    DEFAULT = _lib.RTA_BUILD_DEFAULT
    SWEEP_SAH = _lib.RTA_BUILD_SWEEP_SAH
    BINNED_SAH = _lib.RTA_BUILD_BINNED_SAH
    SPATIAL_MEDIAN = _lib.RTA_BUILD_SPATIAL_MEDIAN
    MORTON = _lib.RTA_BUILD_MORTON
    KD_EXACT_SAH = _lib.RTA_BUILD_KD_EXACT_SAH
    KD_BINNED_SAH = _lib.RTA_BUILD_KD_BINNED_SAH
    GRID_BOUNDS = _lib.RTA_BUILD_GRID_BOUNDS
    GRID_OVERLAP = _lib.RTA_BUILD_GRID_OVERLAP


class Update(enum.IntEnum):
    """``RTA_UPDATE_*``: how a structure follows :meth:`Context.update_vertices`."""

    DEFAULT = _lib.RTA_UPDATE_DEFAULT
    REFIT = _lib.RTA_UPDATE_REFIT
    REBUILD = _lib.RTA_UPDATE_REBUILD
    REFIT_OR_REBUILD = _lib.RTA_UPDATE_REFIT_OR_REBUILD
    ASYNC_REBUILD = _lib.RTA_UPDATE_ASYNC_REBUILD


class GridFlags(enum.IntFlag):
    """``RTA_GRID_*``: traversal options of a grid object, or-ed together."""

    NONE = 0
    MACROCELLS = _lib.RTA_GRID_MACROCELLS
    MAILBOX = _lib.RTA_GRID_MAILBOX
    DEFAULT = _lib.RTA_GRID_DEFAULT


AccelLike = Union[Accel, str, int]
MotionLike = Union[Motion, str, int]
BuildLike = Union[Build, str, int]
UpdateLike = Union[Update, str, int]
GridFlagsLike = Union[GridFlags, int]

_E = TypeVar("_E", bound=enum.IntEnum)


def _enum_value(enum_cls: Type[_E], value: Union[_E, str, int], what: str) -> int:
    """The integer for an enum member, its case-insensitive name ("kd_exact_sah",
    "refit-or-rebuild") or a plain integer (sent as it is: the library rejects unknown ones)."""
    if isinstance(value, str):
        key = value.strip().upper().replace("-", "_")
        members = {m.name.replace("_", ""): m for m in enum_cls}
        member = enum_cls.__members__.get(key) or members.get(key.replace("_", ""))
        if member is None:
            names = ", ".join(repr(m.name.lower()) for m in enum_cls)
            raise InvalidArgument(f"unknown {what} {value!r}; expected one of {names}")
        return int(member)
    return _u32(value, what)


def _as_enum(enum_cls: Type[_E], value: int) -> Union[_E, int]:
    """``enum_cls(value)`` when the value is a member, else the integer (a newer library may
    report values these bindings do not know)."""
    try:
        return enum_cls(value)
    except ValueError:
        return value


def _u32(value: Any, what: str) -> int:
    try:
        v = operator.index(value)
    except TypeError:
        raise InvalidArgument(f"{what} must be an integer, not {type(value).__name__}") from None
    if not 0 <= v <= _U32_MAX:
        raise InvalidArgument(f"{what} {v} is not a uint32")
    return v


def _floats(values: Any, n: int, what: str) -> Tuple[float, ...]:
    """A tuple of ``n`` Python floats from a scalar sequence."""
    a = np.asarray(values, dtype=np.float64).reshape(-1)
    if a.size != n:
        raise InvalidArgument(f"{what} needs {n} numbers, got {a.size}")
    return tuple(float(x) for x in a)


@dataclass(frozen=True)
class ObjectStats:
    """``RtaObjectStats``: settings in force and figures of a built object's structure, as of
    its last build or update (:meth:`Context.object_stats`). ``accel``, ``build`` and
    ``update`` are what the library chose for AUTO/DEFAULT (``update`` is DEFAULT for static
    objects, which are never updated)."""

    accel: Union[Accel, int]
    build: Union[Build, int]
    update: Union[Update, int]
    triangles: int
    last_update_ms: float
    """Time of the last build or update of the structure."""
    sah_cost: float
    """SAH cost now, under the library's shared cost model."""
    sah_cost_at_build: float
    """SAH cost right after the last (re)build."""
    memory_bytes: int
    """Heap bytes of the structure and the object's mesh."""


@dataclass(frozen=True)
class FrameStats:
    """``RtaFrameStats``: what the last :meth:`Context.end_frame` did (all 0 before the first)."""

    frame: int
    update_ms: float
    """Milliseconds updating objects (refits, rebuilds)."""
    top_level_ms: float
    """Milliseconds collecting the instances and building the top level."""
    commit_ms: float
    objects: int
    built: int
    """Objects first built since the previous commit."""
    rebuilt: int
    refitted: int
    swapped: int
    """Objects given a finished asynchronous rebuild."""
    unchanged: int
    instances: int
    triangles: int
    """Triangles the instances show (an object's once per instance)."""
    memory_bytes: int


class BuiltSoFar(NamedTuple):
    """``rta_object_built_so_far``: nodes and triangle references (one per leaf holding a
    triangle) built so far; they grow as rays reach new cells of a lazy build."""

    nodes: int
    triangle_refs: int


class Object:
    """An object (a triangle mesh with its acceleration structure) of a :class:`Context`.

    Compares and hashes by (context, id); ``int(obj)`` is the library's id. Invisible until
    instantiated. The methods forward to the context's (``obj.set_build(b)`` is
    ``ctx.set_build(obj, b)``).
    """

    __slots__ = ("context", "id", "accel", "motion", "vertex_count", "triangle_count")

    def __init__(self, context: Context, id: int, accel: int, motion: int) -> None:
        self.context = context
        self.id = id
        self.accel: Union[Accel, int] = _as_enum(Accel, accel)
        self.motion: Union[Motion, int] = _as_enum(Motion, motion)
        self.vertex_count = 0
        self.triangle_count = 0

    def __index__(self) -> int:
        return self.id

    __int__ = __index__

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Object) and other.context is self.context and other.id == self.id

    def __hash__(self) -> int:
        return hash((id(self.context), "object", self.id))

    def __repr__(self) -> str:
        return (
            f"Object(id={self.id}, accel={getattr(self.accel, 'name', self.accel)}, "
            f"motion={getattr(self.motion, 'name', self.motion)}, "
            f"vertices={self.vertex_count}, triangles={self.triangle_count})"
        )

    def update_vertices(self, vertices: ArrayLike) -> None:
        self.context.update_vertices(self, vertices)

    def replace_triangles(self, vertices: ArrayLike, triangles: ArrayLike) -> None:
        self.context.replace_triangles(self, vertices, triangles)

    def instantiate(self, matrix: Optional[ArrayLike] = None) -> Instance:
        return self.context.instantiate(self, matrix)

    def delete(self) -> None:
        self.context.delete_object(self)

    def set_build(self, build: BuildLike) -> None:
        self.context.set_build(self, build)

    def set_update(self, update: UpdateLike) -> None:
        self.context.set_update(self, update)

    def set_rebuild_threshold(self, factor: float) -> None:
        self.context.set_rebuild_threshold(self, factor)

    def set_lazy_build(self, lazy: bool = True) -> None:
        self.context.set_lazy_build(self, lazy)

    def set_grid_options(
        self, cells_per_triangle: float = 0.0, flags: GridFlagsLike = GridFlags.DEFAULT
    ) -> None:
        self.context.set_grid_options(self, cells_per_triangle, flags)

    def stats(self) -> ObjectStats:
        return self.context.object_stats(self)

    def built_so_far(self) -> BuiltSoFar:
        return self.context.built_so_far(self)

    def background_failures(self) -> int:
        return self.context.background_failures(self)

    def set_filter(self, fn: Optional[FilterFn]) -> None:
        self.context.set_filter(self, fn)


class Instance:
    """A placement of an :class:`Object` in the scene; ``int(inst)`` is the library's id."""

    __slots__ = ("context", "id", "object")

    def __init__(self, context: Context, id: int, obj: Optional[Object]) -> None:
        self.context = context
        self.id = id
        self.object = obj

    def __index__(self) -> int:
        return self.id

    __int__ = __index__

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Instance) and other.context is self.context and other.id == self.id
        )

    def __hash__(self) -> int:
        return hash((id(self.context), "instance", self.id))

    def __repr__(self) -> str:
        obj = self.object.id if self.object is not None else "?"
        return f"Instance(id={self.id}, object={obj})"

    def set_transform(self, matrix: ArrayLike) -> None:
        self.context.set_transform(self, matrix)

    def set_mask(self, mask: int) -> None:
        self.context.set_instance_mask(self, mask)

    def set_object(self, obj: ObjectLike) -> None:
        self.context.set_instance_object(self, obj)

    def remove(self) -> None:
        self.context.remove_instance(self)


ObjectLike = Union[Object, int]
InstanceLike = Union[Instance, int]

#: A hit filter for :meth:`Context.set_filter`: ``fn(ray, hit)`` gets the ray as traced (world
#: space, ``tfar`` set to the candidate's distance) and the candidate hit, as the C structs
#: (valid during the call only: copy what you keep), and returns true to accept the hit.
FilterFn = Callable[[_lib.RtaRay, _lib.RtaHit], bool]

#: An error callback for :meth:`Context.set_error_callback`: ``fn(status, message)``.
ErrorFn = Callable[[Union[Status, int], str], None]


class _Slots(threading.local):
    """Per thread: where callbacks put the exceptions they raise during the current wrapper
    call (None outside one), so that the call raises them once the library has returned."""

    slot: Optional[List[BaseException]] = None


def _keep_exception(slots: _Slots, e: BaseException) -> None:
    slot = slots.slot
    if slot is not None:
        slot.append(e)
    else:  # called outside a method of Context (a raw rtanim.lib call): nowhere to raise it
        print("rtanim: exception in a callback, outside a Context method:", file=sys.stderr)
        traceback.print_exception(type(e), e, e.__traceback__, file=sys.stderr)


class Context:
    """An rtanim context: a scene being edited plus the frames committed from it.

    ``Context(build_threads=0)`` starts a context whose acceleration structure builds run on
    ``build_threads`` threads of its own (0: one per core). Use it as a context manager, or call
    :meth:`close`, to free it deterministically; it is also freed when garbage collected.

    Editing methods (objects, matrices, instances, :meth:`end_frame`) may be called from any
    thread; tracing methods may run on many threads at once, concurrently with edits (ctypes
    releases the GIL during every C call). :meth:`close` must not race with other calls.
    """

    def __init__(self, build_threads: int = 0) -> None:
        self._ptr: Any = None
        self._open: Optional[Object] = None
        # Every callback handed to the library, kept until the context is freed: a frame
        # committed with a filter may still be traced (on another thread) after it is replaced.
        self._callbacks: List[Any] = []
        self._slots = _Slots()
        n = _u32(build_threads, "build_threads")
        ptr = _lib.lib.rta_context_new(n)
        if not ptr:
            msg = _lib.lib.rta_last_error(None)
            raise RtaError(_decode(msg), None, "rta_context_new")
        self._ptr = ptr

    # ----- lifetime ------------------------------------------------------------------------------

    def close(self) -> None:
        """Frees the context and everything in it (``rta_context_free``); later calls raise
        InvalidOperation. Closing twice is harmless."""
        ptr, self._ptr = self._ptr, None
        if ptr:
            _lib.lib.rta_context_free(ptr)
            self._callbacks.clear()  # only now can no frame call them any more

    @property
    def closed(self) -> bool:
        return not self._ptr

    def __enter__(self) -> Context:
        self._handle()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: modules may be gone already
            pass

    def __repr__(self) -> str:
        return "Context(closed)" if self.closed else f"Context(0x{self._address():x})"

    def _address(self) -> int:
        return ctypes.cast(self._ptr, ctypes.c_void_p).value or 0

    def _handle(self) -> Any:
        if not self._ptr:
            raise InvalidOperation("the context is closed")
        return self._ptr

    @property
    def _as_parameter_(self) -> Any:
        """Lets a Context be passed straight to the raw functions of ``rtanim.lib``."""
        return self._handle()

    @property
    def last_error(self) -> str:
        """``rta_last_error`` for this context on the calling thread ("" if none)."""
        return _decode(_lib.lib.rta_last_error(self._handle()))

    def _call(self, name: str, *args: Any) -> None:
        ptr = self._handle()
        # A fresh slot per call (the outer one saved: a filter may trace) collects what the
        # filters and the error callback raise on this thread during the C call.
        slots = self._slots
        outer, slots.slot = slots.slot, []
        try:
            status = getattr(_lib.lib, name)(ptr, *args)
        finally:
            raised, slots.slot = slots.slot, outer
        if status != 0:
            err = error_for_status(status, _decode(_lib.lib.rta_last_error(ptr)), name)
            if raised:
                raise raised[0] from err
            raise err
        if raised:
            raise raised[0]

    # ----- ids -----------------------------------------------------------------------------------

    def _object_id(self, obj: ObjectLike) -> int:
        if isinstance(obj, Instance):
            raise InvalidArgument(f"expected an Object or object id, got {obj!r}")
        if isinstance(obj, Object) and obj.context is not self:
            raise InvalidArgument(f"{obj!r} belongs to another context")
        return _u32(obj, "object id")

    def _instance_id(self, inst: InstanceLike) -> int:
        if isinstance(inst, Object):
            raise InvalidArgument(f"expected an Instance or instance id, got {inst!r}")
        if isinstance(inst, Instance) and inst.context is not self:
            raise InvalidArgument(f"{inst!r} belongs to another context")
        return _u32(inst, "instance id")

    # ----- objects -------------------------------------------------------------------------------

    def begin_object(
        self,
        accel: AccelLike = "auto",
        motion: MotionLike = "static",
        *,
        build: Optional[BuildLike] = None,
        lazy: Optional[bool] = None,
    ) -> Object:
        """Opens a new object (``rta_begin_object``). ``accel``: "auto", "bvh", "kdtree" or
        "grid" (or an :class:`Accel`); ``motion``: "static", "deformable" or "dynamic" (or a
        :class:`Motion`). ``build`` and ``lazy``, if given, are set on the open object
        (:meth:`set_build`, :meth:`set_lazy_build`) and apply when it is ended."""
        a = _enum_value(Accel, accel, "accel")
        m = _enum_value(Motion, motion, "motion")
        out = ctypes.c_uint32(_lib.RTA_INVALID_ID)
        self._call("rta_begin_object", a, m, ctypes.byref(out))
        obj = self._open = Object(self, out.value, a, m)
        try:
            if build is not None:
                self.set_build(obj, build)
            if lazy is not None:
                self.set_lazy_build(obj, lazy)
        except BaseException:
            self._abandon(obj)
            raise
        return obj

    def push_triangles(self, vertices: ArrayLike, triangles: ArrayLike) -> None:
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
        if obj is None:  # cannot happen: the library refuses end_object without an open object
            raise InvalidOperation("end_object: no object was opened through these bindings")
        return obj

    @contextlib.contextmanager
    def object(
        self,
        accel: AccelLike = "auto",
        motion: MotionLike = "static",
        *,
        build: Optional[BuildLike] = None,
        lazy: Optional[bool] = None,
    ) -> Iterator[Object]:
        """``with ctx.object("bvh", "deformable") as obj: ctx.push_triangles(...)``: begins an
        object, yields it, and ends it when the block completes. If the block raises, the
        half-made object is ended and deleted and the exception propagates."""
        obj = self.begin_object(accel, motion, build=build, lazy=lazy)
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

    def add_mesh(
        self,
        vertices: ArrayLike,
        triangles: ArrayLike,
        accel: AccelLike = "auto",
        motion: MotionLike = "static",
        *,
        build: Optional[BuildLike] = None,
        lazy: Optional[bool] = None,
    ) -> Object:
        """Defines an object from one mesh: begin, push, end. Returns the built object."""
        v = as_vertices(vertices)
        t = as_triangles(triangles)
        obj = self.begin_object(accel, motion, build=build, lazy=lazy)
        try:
            self.push_triangles(v, t)
        except BaseException:
            self._abandon(obj)
            raise
        return self.end_object()

    def update_vertices(self, obj: ObjectLike, vertices: ArrayLike) -> None:
        """New positions for all vertices of a deformable or dynamic object (in push order),
        applied at the next :meth:`end_frame`."""
        oid = self._object_id(obj)
        v = as_vertices(vertices)
        self._call("rta_update_vertices", oid, v.ctypes.data_as(_f32_p), v.shape[0])

    def replace_triangles(self, obj: ObjectLike, vertices: ArrayLike, triangles: ArrayLike) -> None:
        """Gives a dynamic object a new mesh, built at the next :meth:`end_frame`
        (``rta_replace_triangles``: a topology change); arrays as :meth:`push_triangles`. Until
        that commit, :meth:`update_vertices` takes the new mesh's vertex count."""
        oid = self._object_id(obj)
        v = as_vertices(vertices)
        t = as_triangles(triangles)
        self._call(
            "rta_replace_triangles",
            oid,
            v.ctypes.data_as(_f32_p),
            v.shape[0],
            t.ctypes.data_as(_u32_p),
            t.shape[0],
        )
        if isinstance(obj, Object):
            obj.vertex_count, obj.triangle_count = v.shape[0], t.shape[0]

    def delete_object(self, obj: ObjectLike) -> None:
        """Deletes an object and all its instances from the next frame on."""
        self._call("rta_delete_object", self._object_id(obj))

    # ----- per-object settings and figures ---------------------------------------------------------

    def set_build(self, obj: ObjectLike, build: BuildLike) -> None:
        """Chooses the builder of an object (``rta_object_set_build``): a :class:`Build` or its
        name ("binned_sah", "kd_exact_sah", ...). For an open object it applies at
        :meth:`end_object`, for a built one at the next :meth:`end_frame` (a rebuild). A builder
        of another engine raises InvalidArgument."""
        oid = self._object_id(obj)
        self._call("rta_object_set_build", oid, _enum_value(Build, build, "build"))

    def set_update(self, obj: ObjectLike, update: UpdateLike) -> None:
        """Chooses how a built object follows :meth:`update_vertices` from now on
        (``rta_object_set_update``): an :class:`Update` or its name ("refit",
        "refit_or_rebuild", "async_rebuild", ...). Static objects accept only DEFAULT."""
        oid = self._object_id(obj)
        self._call("rta_object_set_update", oid, _enum_value(Update, update, "update"))

    def set_rebuild_threshold(self, obj: ObjectLike, factor: float) -> None:
        """The factor (>= 1, default 1.5) by which the SAH cost may grow over its value at the
        last build before REFIT_OR_REBUILD rebuilds (``rta_object_set_rebuild_threshold``)."""
        oid = self._object_id(obj)
        self._call("rta_object_set_rebuild_threshold", oid, float(factor))

    def set_lazy_build(self, obj: ObjectLike, lazy: bool = True) -> None:
        """Builds an object lazily (True) or at once (False, the default)
        (``rta_object_set_lazy_build``). Engines that always build at once (the BVH) refuse
        True with InvalidArgument."""
        oid = self._object_id(obj)
        self._call("rta_object_set_lazy_build", oid, 1 if lazy else 0)

    def set_grid_options(
        self,
        obj: ObjectLike,
        cells_per_triangle: float = 0.0,
        flags: GridFlagsLike = GridFlags.DEFAULT,
    ) -> None:
        """A grid object's density (0 for the default of 2 cells per triangle) and traversal
        options (:class:`GridFlags`; NONE turns macrocells and mailboxing off)
        (``rta_object_set_grid_options``). Other engines refuse it with InvalidArgument."""
        oid = self._object_id(obj)
        f = _u32(flags, "grid flags")
        self._call("rta_object_set_grid_options", oid, float(cells_per_triangle), f)

    def object_stats(self, obj: ObjectLike) -> ObjectStats:
        """Settings and figures of a built object's structure (``rta_object_stats``)."""
        oid = self._object_id(obj)
        out = _lib.RtaObjectStats()
        self._call("rta_object_stats", oid, ctypes.byref(out))
        return ObjectStats(
            accel=_as_enum(Accel, out.accel),
            build=_as_enum(Build, out.build),
            update=_as_enum(Update, out.update),
            triangles=int(out.triangles),
            last_update_ms=float(out.last_update_ms),
            sah_cost=float(out.sah_cost),
            sah_cost_at_build=float(out.sah_cost_at_build),
            memory_bytes=int(out.memory_bytes),
        )

    def frame_stats(self) -> FrameStats:
        """What the last :meth:`end_frame` did (``rta_frame_stats``): times, what happened to
        each object, instance and triangle counts, memory."""
        out = _lib.RtaFrameStats()
        self._call("rta_frame_stats", ctypes.byref(out))
        return FrameStats(**{name: getattr(out, name) for name, _ in out._fields_})

    def built_so_far(self, obj: ObjectLike) -> BuiltSoFar:
        """How much of a built object's structure exists so far (``rta_object_built_so_far``):
        nodes and triangle references; they grow as rays reach new cells of a lazy build."""
        oid = self._object_id(obj)
        nodes, refs = ctypes.c_uint64(0), ctypes.c_uint64(0)
        self._call("rta_object_built_so_far", oid, ctypes.byref(nodes), ctypes.byref(refs))
        return BuiltSoFar(int(nodes.value), int(refs.value))

    def background_failures(self, obj: ObjectLike) -> int:
        """How many asynchronous rebuilds of an object failed in the background since it was
        built (``rta_object_background_failures``); see :meth:`end_frame`."""
        oid = self._object_id(obj)
        out = ctypes.c_uint64(0)
        self._call("rta_object_background_failures", oid, ctypes.byref(out))
        return int(out.value)

    # ----- matrix stack --------------------------------------------------------------------------

    def load_identity(self) -> None:
        self._call("rta_load_identity")

    def load_matrix(self, m: ArrayLike) -> None:
        """Sets the current matrix to ``m``: 3x4 row-major (or 12 floats, or affine 4x4)."""
        a = as_matrix(m)
        self._call("rta_load_matrix", a.ctypes.data_as(_f32_p))

    def mult_matrix(self, m: ArrayLike) -> None:
        """``current = current * m``."""
        a = as_matrix(m)
        self._call("rta_mult_matrix", a.ctypes.data_as(_f32_p))

    def translate(
        self, x: Union[float, ArrayLike], y: Optional[float] = None, z: Optional[float] = None
    ) -> None:
        """Post-multiplies by a translation: ``translate(x, y, z)`` or ``translate((x, y, z))``."""
        v = _floats(x if y is None and z is None else (x, y, z), 3, "translate")
        self._call("rta_translate", *v)

    def rotate(self, degrees: float, *axis: Union[float, ArrayLike]) -> None:
        """Post-multiplies by a rotation of ``degrees`` about an axis (counter-clockwise looking
        down the axis, as glRotate): ``rotate(90, (0, 1, 0))`` or ``rotate(90, 0, 1, 0)``."""
        a = _floats(axis[0] if len(axis) == 1 else axis, 3, "rotation axis")
        self._call("rta_rotate", float(degrees), *a)

    def scale(
        self, x: Union[float, ArrayLike], y: Optional[float] = None, z: Optional[float] = None
    ) -> None:
        """Post-multiplies by a scale: ``scale(s)`` (uniform), ``scale(x, y, z)`` or
        ``scale((x, y, z))``."""
        v: Tuple[float, ...]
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
    def matrix(self) -> Iterator[Context]:
        """``with ctx.matrix(): ctx.translate(...); ctx.instantiate(obj)`` - push on entry,
        pop on exit (even on an exception)."""
        self.push_matrix()
        try:
            yield self
        finally:
            self.pop_matrix()

    # ----- instances -----------------------------------------------------------------------------

    def instantiate(self, obj: ObjectLike, matrix: Optional[ArrayLike] = None) -> Instance:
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

    def set_transform(self, inst: InstanceLike, m: ArrayLike) -> None:
        """Replaces an instance's object-to-world matrix (3x4 row-major) from the next frame."""
        iid = self._instance_id(inst)
        a = as_matrix(m)
        self._call("rta_set_transform", iid, a.ctypes.data_as(_f32_p))

    def remove_instance(self, inst: InstanceLike) -> None:
        self._call("rta_remove_instance", self._instance_id(inst))

    def set_instance_mask(self, inst: InstanceLike, mask: int) -> None:
        """Sets an instance's 32-bit mask from the next frame on (``rta_set_instance_mask``;
        all ones until set). Rays traced with ``mask=m`` skip it when ``m & mask == 0``; rays
        traced without one see every instance whose mask is not 0."""
        self._call("rta_set_instance_mask", self._instance_id(inst), _u32(mask, "mask"))

    def set_instance_object(self, inst: InstanceLike, obj: ObjectLike) -> None:
        """Points an instance at another built object from the next frame on, keeping its
        transform and mask (``rta_set_instance_object``: pose switching)."""
        self._call("rta_set_instance_object", self._instance_id(inst), self._object_id(obj))
        if isinstance(inst, Instance):
            inst.object = obj if isinstance(obj, Object) else None

    # ----- callbacks -----------------------------------------------------------------------------

    def set_filter(self, obj: ObjectLike, fn: Optional[FilterFn]) -> None:
        """Gives an object a hit filter, or removes it (``None``), from the next
        :meth:`end_frame` on (``rta_object_set_filter``); frames committed before keep the
        filter they had. ``fn(ray, hit)`` (see :data:`FilterFn`) returns true to accept a
        candidate hit; a rejected triangle is as if absent for that ray. It applies to every
        instance of the object, for single rays, packets and occlusion alike.

        ``fn`` is called during the tracing calls, on their threads and possibly several times
        per candidate, so its answer must depend on its arguments only. An exception it raises
        rejects the candidate, and the tracing method raises it once the library returns. Each
        filter set stays referenced until the context is closed, as the library may call it
        until then."""
        oid = self._object_id(obj)
        if fn is None:
            self._call("rta_object_set_filter", oid, _lib.RtaFilterFn(), None)
            return
        c_fn = _lib.RtaFilterFn(_filter_trampoline(fn, self._slots))
        self._callbacks.append(c_fn)  # before the call: a concurrent trace may use it at once
        self._call("rta_object_set_filter", oid, c_fn, None)

    def set_error_callback(self, fn: Optional[ErrorFn]) -> None:
        """Calls ``fn(status, message)`` for every call on the context that fails, or no
        longer (``None``) (``rta_set_error_callback``). It runs inside the failing call, on its
        thread, before the method raises its :class:`RtaError` (which it does as before); an
        exception ``fn`` raises is raised by that method instead, chained to the RtaError."""
        if fn is None:
            self._call("rta_set_error_callback", _lib.RtaErrorFn(), None)
            return
        c_fn = _lib.RtaErrorFn(_error_trampoline(fn, self._slots))
        self._callbacks.append(c_fn)
        self._call("rta_set_error_callback", c_fn, None)

    # ----- frames and tracing --------------------------------------------------------------------

    def end_frame(self) -> None:
        """Commits the edits since the last frame; tracing sees the new frame afterwards. A
        commit that finds an asynchronous rebuild failed in the background still succeeds and
        leaves the description in :attr:`last_error` (see :meth:`background_failures`)."""
        self._call("rta_end_frame")

    def _rays(
        self,
        rays_or_origins: ArrayLike,
        directions: Optional[ArrayLike],
        tnear: Optional[ArrayLike],
        tfar: Optional[ArrayLike],
    ) -> NDArray[Any]:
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
        rays_or_origins: ArrayLike,
        directions: Optional[ArrayLike] = None,
        tnear: Optional[ArrayLike] = None,
        tfar: Optional[ArrayLike] = None,
        *,
        out: Union[NDArray[Any], Hits, None] = None,
        coherent: bool = False,
        flags: int = 0,
        mask: Optional[int] = None,
    ) -> Hits:
        """Closest hits against the last committed frame (``rta_trace``).

        Either ``trace(rays)`` with a structured array of :data:`rtanim.RAY_DTYPE` (passed
        without copying when C-contiguous; its own tnear/tfar fields apply), or
        ``trace(origins, directions, tnear=0, tfar=inf)`` with (..., 3) arrays (and scalars or
        arrays for the interval) that are packed into one. ``out``: an optional C-contiguous
        :data:`HIT_DTYPE` array of the same size to fill in place. Returns :class:`Hits` over
        the filled array, shaped like the rays. ``coherent`` sets RTA_TRACE_COHERENT. ``mask``:
        the rays' 32-bit mask (``rta_trace_masked``); they skip the instances whose mask
        (:meth:`set_instance_mask`) shares no bit with it.
        """
        rays = self._rays(rays_or_origins, directions, tnear, tfar)
        f = self._flags(coherent, flags)
        hits = np.empty(rays.shape, HIT_DTYPE) if out is None else check_hits_out(out, rays.size)
        args = (rays.ctypes.data_as(_ray_p), hits.ctypes.data_as(_hit_p), rays.size, f)
        if mask is None:
            self._call("rta_trace", *args)
        else:
            self._call("rta_trace_masked", *args, _u32(mask, "mask"))
        return Hits(hits)

    def occluded(
        self,
        rays_or_origins: ArrayLike,
        directions: Optional[ArrayLike] = None,
        tnear: Optional[ArrayLike] = None,
        tfar: Optional[ArrayLike] = None,
        *,
        out: Optional[NDArray[Any]] = None,
        coherent: bool = False,
        flags: int = 0,
        mask: Optional[int] = None,
    ) -> NDArray[Any]:
        """Whether anything lies within (tnear, tfar) of each ray (``rta_occluded``), as a bool
        array shaped like the rays (``out``: optional bool/uint8 array to fill in place).
        ``mask``: the rays' mask, as for :meth:`trace` (``rta_occluded_masked``)."""
        rays = self._rays(rays_or_origins, directions, tnear, tfar)
        f = self._flags(coherent, flags)
        if out is None:
            res: NDArray[Any] = np.empty(rays.shape, np.uint8)
            buf = res
        else:
            res = out
            buf = check_flags_out(out, rays.size)
        args = (rays.ctypes.data_as(_ray_p), buf.ctypes.data_as(_u8_p), rays.size, f)
        if mask is None:
            self._call("rta_occluded", *args)
        else:
            self._call("rta_occluded_masked", *args, _u32(mask, "mask"))
        return res.view(np.bool_) if out is None else res

    # ----- packets -------------------------------------------------------------------------------

    def _packet(
        self,
        rays_or_origins: ArrayLike,
        directions: Optional[ArrayLike],
        tnear: Optional[ArrayLike],
        tfar: Optional[ArrayLike],
        common_origin: bool,
    ) -> Tuple[_lib.RtaPacket, int]:
        rays = self._rays(rays_or_origins, directions, tnear, tfar).reshape(-1)
        n = int(rays.size)
        if n > PACKET_MAX:
            raise InvalidArgument(f"a packet holds at most {PACKET_MAX} rays, got {n}")
        p = _lib.RtaPacket()
        p.count = n
        p.flags = _lib.RTA_PACKET_COMMON_ORIGIN if common_origin else 0
        for name in ("org_x", "org_y", "org_z", "dir_x", "dir_y", "dir_z", "tnear", "tfar"):
            np.ctypeslib.as_array(getattr(p, name))[:n] = rays[name]
        return p, n

    def trace_packet(
        self,
        rays_or_origins: ArrayLike,
        directions: Optional[ArrayLike] = None,
        tnear: Optional[ArrayLike] = None,
        tfar: Optional[ArrayLike] = None,
        *,
        common_origin: bool = False,
        mask: Optional[int] = None,
    ) -> Hits:
        """Closest hits of 1..256 rays traced together (``rta_trace_packet``); same inputs as
        :meth:`trace`. ``common_origin`` promises all rays start at ray 0's origin. ``mask``:
        the rays' mask, as for :meth:`trace` (``rta_trace_packet_masked``). Returns
        :class:`Hits` of shape (n,)."""
        p, n = self._packet(rays_or_origins, directions, tnear, tfar, common_origin)
        out = _lib.RtaPacketHit()
        if mask is None:
            self._call("rta_trace_packet", ctypes.byref(p), ctypes.byref(out))
        else:
            m = _u32(mask, "mask")
            self._call("rta_trace_packet_masked", ctypes.byref(p), ctypes.byref(out), m)
        hits = np.empty(n, HIT_DTYPE)
        for name in HIT_DTYPE.names or ():
            hits[name] = np.ctypeslib.as_array(getattr(out, name))[:n]
        return Hits(hits)

    def occluded_packet(
        self,
        rays_or_origins: ArrayLike,
        directions: Optional[ArrayLike] = None,
        tnear: Optional[ArrayLike] = None,
        tfar: Optional[ArrayLike] = None,
        *,
        common_origin: bool = False,
        mask: Optional[int] = None,
    ) -> NDArray[np.bool_]:
        """Occlusion of 1..256 rays traced together (``rta_occluded_packet``): bool array (n,).
        ``mask``: the rays' mask, as for :meth:`trace` (``rta_occluded_packet_masked``)."""
        p, n = self._packet(rays_or_origins, directions, tnear, tfar, common_origin)
        occ = np.zeros(PACKET_MAX, np.uint8)  # the C side may use all RTA_PACKET_MAX bytes
        args = (ctypes.byref(p), occ.ctypes.data_as(_u8_p))
        if mask is None:
            self._call("rta_occluded_packet", *args)
        else:
            self._call("rta_occluded_packet_masked", *args, _u32(mask, "mask"))
        return occ[:n].view(np.bool_)


def _filter_trampoline(fn: FilterFn, slots: _Slots) -> Callable[[Any, Any, Any], int]:
    """The C filter calling ``fn``. It holds ``slots``, not the Context: the Context holds it,
    and a cycle would leave freeing the context to the garbage collector."""

    def call(_user: Any, ray: Any, hit: Any) -> int:
        slot = slots.slot
        if slot:  # this call raises already; the answer no longer matters
            return 0
        try:
            return 1 if fn(ray[0], hit[0]) else 0
        except BaseException as e:  # never into C: reject, and raise after the call
            _keep_exception(slots, e)
            return 0

    return call


def _error_trampoline(fn: ErrorFn, slots: _Slots) -> Callable[[Any, int, Optional[bytes]], None]:
    """The C error callback calling ``fn`` (holding ``slots`` for the reason above)."""

    def call(_user: Any, status: int, message: Optional[bytes]) -> None:
        try:
            fn(Status(status) if status in _STATUSES else status, _decode(message))
        except BaseException as e:
            _keep_exception(slots, e)

    return call


_STATUSES = {int(s) for s in Status}


def _decode(msg: Optional[bytes]) -> str:
    if msg is None:
        return ""
    return msg.decode("utf-8", "replace")
