"""Ray-mesh queries in the style of ``trimesh.ray.ray_triangle.RayMeshIntersector`` (and of
trimesh's Embree intersector): one mesh, rays as (n, 3) NumPy arrays, triangle indices out.

    mesh = rtanim.RayMeshIntersector(vertices, faces)
    tri = mesh.intersects_first(origins, directions)        # (n,) int64, -1 where a ray misses
    hit = mesh.intersects_any(origins, directions)          # (n,) bool
    loc, index_ray, index_tri = mesh.intersects_location(origins, directions)

Rays are half-lines: hits count for distances t > 0 along the direction (not normalised: t is
in units of the direction's length), as in trimesh.
"""

from __future__ import annotations

from typing import List, Literal, Optional, Tuple, Union, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .arrays import INVALID_ID, Hits, make_rays
from .context import AccelLike, Context, Object
from .errors import InvalidArgument

__all__ = ["RayMeshIntersector"]

_IntArray = NDArray[np.int64]
_FloatArray = NDArray[np.float64]


def _ray_arrays(origins: ArrayLike, directions: ArrayLike) -> Tuple[_FloatArray, _FloatArray]:
    """(n, 3) float64 origins and directions; a single (3,) ray or one side given once for all
    rays broadcasts against the other, as NumPy does."""
    o = np.asarray(origins, dtype=np.float64)
    d = np.asarray(directions, dtype=np.float64)
    if o.shape[-1:] != (3,) or d.shape[-1:] != (3,) or o.ndim > 2 or d.ndim > 2:
        raise InvalidArgument(
            f"ray origins and directions must have shape (n, 3), not {o.shape} and {d.shape}"
        )
    try:
        o, d = np.broadcast_arrays(o.reshape(-1, 3), d.reshape(-1, 3))
    except ValueError:
        raise InvalidArgument(
            f"{len(o.reshape(-1, 3))} ray origins for {len(d.reshape(-1, 3))} directions"
        ) from None
    return o, d


class RayMeshIntersector:
    """Ray queries against one triangle mesh, with the interface of trimesh's
    ``RayMeshIntersector``: ``RayMeshIntersector(vertices, faces)`` with vertices (m, 3) and
    faces (k, 3) integer indices. It builds a scene of that one object (``accel`` chooses its
    engine, see :class:`rtanim.Accel`) in a context of its own (:attr:`context`), which
    :meth:`close` or a ``with`` block frees; so does garbage collection.

    Triangle indices are the rows of ``faces``. Computation is in float32 (the library's
    precision); the hit locations are ``origin + t * direction`` in float64.

    Limits, for :meth:`intersects_id` and :meth:`intersects_location` with
    ``multiple_hits=True``: every hit farther along the ray is found by tracing the same ray
    again with its interval starting at the previous hit's distance (``tnear = t``; the
    library reports only ``tnear < t``), so there is no offset to tune and no hit is skipped
    or repeated because of one. But hits at the *same* float32 distance are reported once, by
    one of their triangles: a ray through an edge or vertex shared by several triangles, or
    through coincident duplicated triangles, yields one hit there (trimesh's pure-NumPy
    intersector may list each triangle). A ray never hits a triangle it lies in the plane of.
    """

    def __init__(
        self,
        vertices: ArrayLike,
        faces: ArrayLike,
        *,
        accel: AccelLike = "auto",
        build_threads: int = 0,
    ) -> None:
        self.context = Context(build_threads)
        try:
            self.object: Object = self.context.add_mesh(vertices, faces, accel)
            self.context.instantiate(self.object)
            self.context.end_frame()
        except BaseException:
            self.context.close()
            raise

    # ----- lifetime --------------------------------------------------------------------------

    def close(self) -> None:
        """Frees the scene; later queries raise :class:`rtanim.InvalidOperation`."""
        self.context.close()

    def __enter__(self) -> RayMeshIntersector:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"RayMeshIntersector(triangles={self.object.triangle_count})"

    # ----- queries ---------------------------------------------------------------------------

    def intersects_first(self, ray_origins: ArrayLike, ray_directions: ArrayLike) -> _IntArray:
        """Index of the first (nearest) triangle each ray hits: (n,) int64, -1 for a miss."""
        o, d = _ray_arrays(ray_origins, ray_directions)
        hits = self.context.trace(o, d)
        tri = hits.prim_id.astype(np.int64)
        tri[hits.instance_id == INVALID_ID] = -1
        return tri

    def intersects_any(self, ray_origins: ArrayLike, ray_directions: ArrayLike) -> NDArray[np.bool_]:
        """Whether each ray hits any triangle: (n,) bool (an occlusion query, which stops at
        the first hit found rather than the nearest)."""
        o, d = _ray_arrays(ray_origins, ray_directions)
        return np.asarray(self.context.occluded(o, d), dtype=np.bool_)

    @overload
    def intersects_id(
        self,
        ray_origins: ArrayLike,
        ray_directions: ArrayLike,
        multiple_hits: bool = ...,
        max_hits: Optional[int] = ...,
        return_locations: Literal[False] = ...,
    ) -> Tuple[_IntArray, _IntArray]: ...

    @overload
    def intersects_id(
        self,
        ray_origins: ArrayLike,
        ray_directions: ArrayLike,
        multiple_hits: bool = ...,
        max_hits: Optional[int] = ...,
        *,
        return_locations: Literal[True],
    ) -> Tuple[_IntArray, _IntArray, _FloatArray]: ...

    def intersects_id(
        self,
        ray_origins: ArrayLike,
        ray_directions: ArrayLike,
        multiple_hits: bool = True,
        max_hits: Optional[int] = None,
        return_locations: bool = False,
    ) -> Union[Tuple[_IntArray, _IntArray], Tuple[_IntArray, _IntArray, _FloatArray]]:
        """The triangles the rays hit: ``(index_tri, index_ray)``, plus ``locations`` (m, 3)
        with ``return_locations=True``. With ``multiple_hits`` every hit along each ray (at
        most ``max_hits`` per ray if given; see the class notes for hits at equal distances),
        otherwise the nearest only. Sorted by ray, then by distance along it."""
        o, d = _ray_arrays(ray_origins, ray_directions)
        n = len(o)
        if max_hits is not None and max_hits < 1:
            raise InvalidArgument(f"max_hits must be at least 1, not {max_hits}")
        # Without max_hits the triangle count bounds the rounds (see below), which also ends
        # the loop should the library ever report a hit at t <= tnear.
        limit = 1 if not multiple_hits else max_hits or max(1, self.object.triangle_count)

        rays_of: List[_IntArray] = []
        tris_of: List[_IntArray] = []
        ts_of: List[NDArray[np.float32]] = []
        active = np.arange(n, dtype=np.int64)
        tnear = np.zeros(n, np.float32)
        rounds = 0
        # Each round traces the rays that hit in the last one from that hit on. t grows
        # strictly along a ray and a triangle meets a ray at most once, so no ray hits in more
        # rounds than there are triangles.
        while active.size and rounds < limit:
            rays = make_rays(o[active], d[active], tnear=tnear[active])
            hits = self.context.trace(rays)
            hit = hits.instance_id != INVALID_ID
            active = active[hit]
            t = hits.t[hit]
            rays_of.append(active)
            tris_of.append(hits.prim_id[hit].astype(np.int64))
            ts_of.append(t)
            tnear[active] = t
            rounds += 1

        index_ray = np.concatenate(rays_of) if rays_of else np.zeros(0, np.int64)
        index_tri = np.concatenate(tris_of) if tris_of else np.zeros(0, np.int64)
        t_all = np.concatenate(ts_of) if ts_of else np.zeros(0, np.float32)
        order = np.lexsort((t_all, index_ray))
        index_ray, index_tri, t_all = index_ray[order], index_tri[order], t_all[order]
        if not return_locations:
            return index_tri, index_ray
        locations = o[index_ray] + t_all[:, None].astype(np.float64) * d[index_ray]
        return index_tri, index_ray, locations

    def intersects_location(
        self,
        ray_origins: ArrayLike,
        ray_directions: ArrayLike,
        multiple_hits: bool = True,
        max_hits: Optional[int] = None,
    ) -> Tuple[_FloatArray, _IntArray, _IntArray]:
        """Where the rays hit: ``(locations, index_ray, index_tri)``, with locations (m, 3)
        float64 and the ray and triangle of each hit (int64). ``multiple_hits`` and
        ``max_hits`` as in :meth:`intersects_id`."""
        index_tri, index_ray, locations = self.intersects_id(
            ray_origins, ray_directions, multiple_hits, max_hits, return_locations=True
        )
        return locations, index_ray, index_tri

    def hits(self, ray_origins: ArrayLike, ray_directions: ArrayLike) -> Hits:
        """The full nearest-hit record (:class:`rtanim.Hits`: t, barycentrics, normals) of
        each ray, for what the trimesh-style methods leave out."""
        o, d = _ray_arrays(ray_origins, ray_directions)
        return self.context.trace(o, d)
