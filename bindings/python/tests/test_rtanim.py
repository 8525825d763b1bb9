"""Tests of the rtanim Python bindings.

Hits are checked against an independent brute force (vectorised Moller-Trumbore in float64
over every world-space triangle), on procedural meshes and on bunny.off from the shared scenes.
"""

from __future__ import annotations

import ctypes
import gc
import math
import os
import re
import threading
from pathlib import Path

import numpy as np
import pytest

import rtanim
from rtanim import _lib

REPO = Path(__file__).resolve().parents[3]
HEADER = REPO / "include" / "rtanim.h"

# ----- procedural meshes -----------------------------------------------------------------------


def torus(R=1.0, r=0.35, nu=40, nv=20):
    """A closed torus around the z axis: vertices (nu*nv, 3) float32, triangles uint32."""
    a = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    b = np.linspace(0, 2 * np.pi, nv, endpoint=False)
    A, B = np.meshgrid(a, b, indexing="ij")
    v = np.stack(
        [(R + r * np.cos(B)) * np.cos(A), (R + r * np.cos(B)) * np.sin(A), r * np.sin(B)], -1
    ).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    p00 = i * nv + j
    p10 = ((i + 1) % nu) * nv + j
    p01 = i * nv + (j + 1) % nv
    p11 = ((i + 1) % nu) * nv + (j + 1) % nv
    t = np.concatenate([np.stack([p00, p10, p11], -1), np.stack([p00, p11, p01], -1)])
    return v.astype(np.float32), t.reshape(-1, 3).astype(np.uint32)


def sphere(n=16, radius=1.0):
    """A UV sphere with poles, (n+1)*2n grid, triangles uint32."""
    th = np.linspace(0, np.pi, n + 1)
    ph = np.linspace(0, 2 * np.pi, 2 * n, endpoint=False)
    T, P = np.meshgrid(th, ph, indexing="ij")
    v = radius * np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1)
    m = 2 * n
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    a = i * m + j
    b = i * m + (j + 1) % m
    c = (i + 1) * m + j
    d = (i + 1) * m + (j + 1) % m
    t = np.concatenate([np.stack([a, c, d], -1), np.stack([a, d, b], -1)]).reshape(-1, 3)
    return v.reshape(-1, 3).astype(np.float32), t.astype(np.uint32)


def grid(n=12, size=2.0, z=0.0):
    """A flat n x n quad grid in the plane z, centred on the origin, normals +z."""
    s = np.linspace(-size / 2, size / 2, n + 1)
    X, Y = np.meshgrid(s, s, indexing="ij")
    v = np.stack([X, Y, np.full_like(X, z)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a = i * (n + 1) + j
    b = (i + 1) * (n + 1) + j
    c = a + 1
    d = b + 1
    t = np.concatenate([np.stack([a, b, d], -1), np.stack([a, d, c], -1)]).reshape(-1, 3)
    return v.astype(np.float32), t.astype(np.uint32)


# ----- matrices (independent of the library's matrix stack) ------------------------------------


def m_translate(x, y, z):
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def m_scale(x, y, z):
    return np.diag([x, y, z, 1.0])


def m_rotate(degrees, axis):
    """glRotate: counter-clockwise by `degrees` looking down `axis` (Rodrigues)."""
    k = np.asarray(axis, dtype=np.float64)
    k = k / np.linalg.norm(k)
    a = math.radians(degrees)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    m = np.eye(4)
    m[:3, :3] = np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K
    return m


def transform(vertices, m):
    m = np.asarray(m, dtype=np.float64)
    return vertices.astype(np.float64) @ m[:3, :3].T + m[:3, 3]


# ----- the brute-force reference ---------------------------------------------------------------

EPS_BARY = 1e-4  # barycentric margin within which a hit counts as "on an edge"


def t_tol(t):
    return 1e-4 * (1.0 + np.abs(t))


class World:
    """World-space triangles of a scene with, for each, its (instance, object, prim) ids."""

    def __init__(self):
        self.tris = np.zeros((0, 3, 3))
        self.ids = np.zeros((0, 3), dtype=np.int64)  # instance, object, prim

    def add(self, inst, vertices, triangles, matrix=np.eye(4), keep=None):
        """Adds an instance's triangles; ``keep`` (bool per triangle), if given, leaves out the
        others while the kept ones keep their prim ids."""
        prims = np.arange(len(triangles)) if keep is None else np.nonzero(keep)[0]
        w = transform(vertices, matrix)[triangles.astype(np.int64)[prims]]
        n = len(prims)
        ids = np.stack([np.full(n, int(inst)), np.full(n, int(inst.object)), prims], -1)
        self.tris = np.concatenate([self.tris, w])
        self.ids = np.concatenate([self.ids, ids])
        return self

    def index_of(self, instance_id, prim_id):
        key = {(int(i), int(p)): k for k, (i, _, p) in enumerate(self.ids)}
        return np.array([key[(int(i), int(p))] for i, p in zip(instance_id, prim_id)])


def moller_trumbore(o, d, v0, e1, e2):
    """Moller-Trumbore in float64 on broadcasting (..., 3) arrays: ray origins ``o``,
    directions ``d``; triangles ``v0`` with edges ``e1 = v1 - v0``, ``e2 = v2 - v0``. Returns
    t, u, v and the barycentric margin min(u, v, 1-u-v); t = inf and margin = -inf where the
    ray is parallel to the triangle (or the triangle is degenerate)."""
    dx, dy, dz = d[..., 0], d[..., 1], d[..., 2]
    ax, ay, az = e1[..., 0], e1[..., 1], e1[..., 2]
    bx, by, bz = e2[..., 0], e2[..., 1], e2[..., 2]
    px, py, pz = dy * bz - dz * by, dz * bx - dx * bz, dx * by - dy * bx
    det = px * ax + py * ay + pz * az
    sx, sy, sz = o[..., 0] - v0[..., 0], o[..., 1] - v0[..., 1], o[..., 2] - v0[..., 2]
    qx, qy, qz = sy * az - sz * ay, sz * ax - sx * az, sx * ay - sy * ax
    ok = det != 0
    inv = 1.0 / np.where(ok, det, 1.0)
    u = (sx * px + sy * py + sz * pz) * inv
    v = (dx * qx + dy * qy + dz * qz) * inv
    t = np.where(ok, (bx * qx + by * qy + bz * qz) * inv, np.inf)
    margin = np.where(ok, np.minimum(np.minimum(u, v), 1.0 - u - v), -np.inf)
    return t, u, v, margin


class Reference:
    """Brute force over all triangles of ``world`` for ``rays``. Per ray:

    - ``t_clear``: nearest hit in (tnear, tfar) of a triangle the ray clearly crosses (farther
      than EPS_BARY from its edges), inf if none;
    - ``any_clear``: some clearly crossed triangle lies well inside (tnear, tfar);
    - ``any_loose``: some triangle, edges included, lies in the slightly widened interval.
    """

    def __init__(self, world, rays, chunk_elems=1 << 20):
        org, dirs, tn, tf = ray_parts(rays)
        n = len(org)
        self.t_clear = np.full(n, np.inf)
        self.any_clear = np.zeros(n, bool)
        self.any_loose = np.zeros(n, bool)
        tris = world.tris
        v0, e1, e2 = tris[None, :, 0], tris[None, :, 1] - tris[:, 0], tris[None, :, 2] - tris[:, 0]
        step = max(1, chunk_elems // max(1, len(tris)))
        for a in range(0, n, step):
            sl = slice(a, a + step)
            t, _, _, margin = moller_trumbore(org[sl, None], dirs[sl, None], v0, e1, e2)
            lo, hi = tn[sl, None], tf[sl, None]
            tol = t_tol(np.where(np.isfinite(t), t, 0.0))
            clear = margin > EPS_BARY
            self.t_clear[sl] = np.where(clear & (t > lo) & (t < hi), t, np.inf).min(axis=1)
            self.any_clear[sl] = (clear & (t > lo + tol) & (t < hi - tol)).any(axis=1)
            self.any_loose[sl] = ((margin > -EPS_BARY) & (t > lo - tol) & (t < hi + tol)).any(1)


def ray_parts(rays):
    org = np.stack([rays["org_x"], rays["org_y"], rays["org_z"]], -1).astype(np.float64)
    dirs = np.stack([rays["dir_x"], rays["dir_y"], rays["dir_z"]], -1).astype(np.float64)
    return (
        org.reshape(-1, 3),
        dirs.reshape(-1, 3),
        rays["tnear"].astype(np.float64).reshape(-1),
        rays["tfar"].astype(np.float64).reshape(-1),
    )


def check_hits(world, rays, hits, min_hit_fraction=0.2, ref=None):
    """Every engine hit is a real hit of the reported triangle, as near as any clearly-hit
    triangle, with matching t, u, v, normal and ids; every miss misses all clearly-hit ones."""
    h = np.asarray(hits).reshape(-1)
    org, dirs, tn, tf = ray_parts(rays)
    t_clear = (ref or Reference(world, rays)).t_clear
    hit = h["instance_id"] != rtanim.INVALID_ID
    assert hit.mean() >= min_hit_fraction, f"only {hit.sum()} of {len(h)} rays hit"

    miss = ~hit
    assert np.all(np.isinf(h["t"][miss]) & (h["t"][miss] > 0)), "a miss must have t = +inf"
    for f in ("prim_id", "object_id"):
        assert np.all(h[f][miss] == rtanim.INVALID_ID), f"a miss must have {f} = INVALID_ID"
    bad = np.nonzero(miss & np.isfinite(t_clear))[0]
    assert bad.size == 0, f"rays {bad[:10]} miss but hit at t = {t_clear[bad[:10]]}"

    idx = np.nonzero(hit)[0]
    g = world.index_of(h["instance_id"][idx], h["prim_id"][idx])
    assert np.array_equal(h["object_id"][idx], world.ids[g, 1]), "object_id of the instance"
    tris = world.tris[g]
    t_r, u_r, v_r, m_r = moller_trumbore(
        org[idx], dirs[idx], tris[:, 0], tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    )
    t_e = h["t"][idx].astype(np.float64)
    assert np.all(m_r > -EPS_BARY), f"hits outside their triangle: {np.nonzero(m_r <= -EPS_BARY)[0][:10]}"
    assert np.all(np.abs(t_e - t_r) <= t_tol(t_r)), "t differs from the reference"
    assert np.all((t_e > tn[idx]) & (t_e < tf[idx])), "hit outside (tnear, tfar)"
    nearer = t_e > t_clear[idx] + t_tol(t_clear[idx])
    assert not nearer.any(), f"rays {idx[nearer][:10]} skip a nearer triangle"
    assert np.allclose(h["u"][idx], u_r, atol=2e-3) and np.allclose(h["v"][idx], v_r, atol=2e-3)
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    ng = np.stack([h["ng_x"][idx], h["ng_y"][idx], h["ng_z"][idx]], -1)
    assert np.allclose(np.linalg.norm(ng, axis=1), 1.0, atol=1e-4), "normals are unit"
    assert np.all(np.einsum("ij,ij->i", n, ng) > 0.9999), "normal is (v1-v0)x(v2-v0) in world space"
    return hit


def check_occlusion(world, rays, occ, ref=None):
    occ = np.asarray(occ).reshape(-1)
    assert occ.dtype == np.bool_
    ref = ref or Reference(world, rays)
    any_clear, any_loose = ref.any_clear, ref.any_loose
    assert not np.any(any_clear & ~occ), "clearly blocked rays reported free"
    assert not np.any(occ & ~any_loose), "free rays reported blocked"
    return occ


def random_rays(rng, n, lo, hi, distance=3.0, normalise=False):
    """Rays from a sphere around the box [lo, hi] towards random points inside it, plus some
    starting inside the box in random directions."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    c, ext = (lo + hi) / 2, np.linalg.norm(hi - lo) / 2
    k = n * 3 // 4
    s = rng.normal(size=(k, 3))
    o1 = c + distance * ext * s / np.linalg.norm(s, axis=1, keepdims=True)
    d1 = rng.uniform(lo, hi, size=(k, 3)) - o1
    o2 = rng.uniform(lo, hi, size=(n - k, 3))
    d2 = rng.normal(size=(n - k, 3))
    o, d = np.concatenate([o1, o2]), np.concatenate([d1, d2])
    if normalise:
        d /= np.linalg.norm(d, axis=1, keepdims=True)
    return rtanim.make_rays(o, d)


def segments(rng, rays, hits):
    """The rays cut at a random fraction (0.3 to 1.7) of their closest hit: shadow segments
    that end before or after the first surface."""
    cut = rays.copy()
    t = np.asarray(hits)["t"]
    fin = np.isfinite(t)
    cut["tfar"][fin] = t[fin] * rng.uniform(0.3, 1.7, size=fin.sum())
    return cut


def bounds(world):
    p = world.tris.reshape(-1, 3)
    return p.min(0), p.max(0)


# ----- fixtures ----------------------------------------------------------------------------------


@pytest.fixture
def ctx():
    with rtanim.Context(build_threads=2) as c:
        yield c


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def scenes_dir():
    env = os.environ.get("RTANIM_SCENES")
    if env:
        return [Path(env)]
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "rtanim" / "scenes"
    return [REPO.parent / "shared" / "scenes", cache]


def scene_file(name):
    dirs = scenes_dir()
    for d in dirs:
        if (d / name).is_file():
            return d / name
    pytest.fail(
        f"{name} not found in {', '.join(map(str, dirs))}. Run `make test` in {REPO} (it fetches "
        "the shared test meshes) or set RTANIM_SCENES to the directory holding them.",
        pytrace=False,
    )


# ----- the C contract: header, version, library -------------------------------------------------


def _header_text():
    text = HEADER.read_text()
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return re.sub(r"//[^\n]*", "", text)


_C_TYPES = {
    "void": None,
    "RtaStatus": ctypes.c_int,
    "uint32_t": ctypes.c_uint32,
    "uint64_t": ctypes.c_uint64,
    "uint8_t": ctypes.c_uint8,
    "RtaAccel": ctypes.c_uint32,
    "RtaMotion": ctypes.c_uint32,
    "RtaBuild": ctypes.c_uint32,
    "RtaUpdate": ctypes.c_uint32,
    "RtaGridFlags": ctypes.c_uint32,
    "RtaObjectStats": _lib.RtaObjectStats,
    "RtaFrameStats": _lib.RtaFrameStats,
    "RtaObjectId": ctypes.c_uint32,
    "RtaInstanceId": ctypes.c_uint32,
    "size_t": ctypes.c_size_t,
    "float": ctypes.c_float,
    "RtaContext": _lib.RtaContext,
    "RtaRay": _lib.RtaRay,
    "RtaHit": _lib.RtaHit,
    "RtaPacket": _lib.RtaPacket,
    "RtaPacketHit": _lib.RtaPacketHit,
    "RtaFilterFn": _lib.RtaFilterFn,
    "RtaErrorFn": _lib.RtaErrorFn,
}


def _ctype(decl, is_param):
    decl = decl.replace("const", " ").strip()
    stars = decl.count("*")
    words = decl.replace("*", " ").split()
    if is_param and words != ["void"]:
        words = words[:-1]  # the parameter name
    assert len(words) == 1, decl
    base = words[0]
    if base == "char" and stars == 1:
        return ctypes.c_char_p
    if base == "void" and stars == 1:
        return ctypes.c_void_p
    t = _C_TYPES[base]
    for _ in range(stars):
        t = ctypes.POINTER(t)
    return t


def test_every_header_function_is_declared_exactly():
    protos = re.findall(r"([\w \*]+?)\b(rta_\w+)\s*\(([^)]*)\)\s*;", _header_text())
    assert len(protos) >= 25
    names = set()
    for ret, name, params in protos:
        names.add(name)
        assert name in _lib.PROTOTYPES, f"{name} of the header is not declared"
        restype, argtypes = _lib.PROTOTYPES[name]
        assert restype is _ctype(ret.strip() + " result", True), f"{name}: result type"
        ps = [p for p in (x.strip() for x in params.split(",")) if p and p != "void"]
        assert [_ctype(p, True) for p in ps] == list(argtypes), f"{name}: argument types"
        f = getattr(_lib.lib, name)
        assert f.restype is restype and list(f.argtypes) == list(argtypes)
    assert names == set(_lib.PROTOTYPES), "the bindings declare functions the header lacks"


def test_constants_and_structs_mirror_the_header():
    text = _header_text()
    defines = dict(re.findall(r"#define (RTA_\w+) (\w+)", text))
    for name, value in defines.items():
        want = 0xFFFFFFFF if value == "UINT32_MAX" else int(value)
        assert getattr(_lib, name) == want, name
    for name, value in re.findall(r"RTA_(OK|ERROR_\w+) = (\d+)", text):
        assert int(getattr(rtanim.Status, name)) == int(value)
    for struct in ("RtaRay", "RtaHit", "RtaPacket", "RtaPacketHit"):
        body = re.search(r"typedef struct \{([^}]*)\} %s;" % struct, text).group(1)
        fields = re.findall(r"(\w+)(?:\[\w+\])?;", body)
        assert [f[0] for f in getattr(_lib, struct)._fields_] == fields, struct
    assert ctypes.sizeof(_lib.RtaRay) == 32 and ctypes.sizeof(_lib.RtaHit) == 36
    assert list(rtanim.RAY_DTYPE.names) == [f[0] for f in _lib.RtaRay._fields_]
    assert list(rtanim.HIT_DTYPE.names) == [f[0] for f in _lib.RtaHit._fields_]
    assert rtanim.INVALID_ID == 2**32 - 1 and rtanim.PACKET_MAX == 256


def test_version_matches_header():
    v = rtanim.version()
    assert re.fullmatch(r"\d+\.\d+\.\d+.*", v)
    assert int(v.split(".")[0]) == rtanim.VERSION_MAJOR
    assert rtanim.__version__ == f"{rtanim.VERSION_MAJOR}.{rtanim.VERSION_MINOR}.{rtanim.VERSION_PATCH}"
    assert Path(rtanim.library_path).name.startswith("librtanim") or "rtanim" in str(rtanim.library_path)


# ----- basic behaviour --------------------------------------------------------------------------


def test_minimal_triangle(ctx):
    tri = ctx.add_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    assert (tri.vertex_count, tri.triangle_count) == (3, 1)
    ctx.load_identity()
    ctx.translate(0, 0, -3)
    inst = ctx.instantiate(tri)
    # Nothing is visible before the frame is committed.
    assert ctx.trace([0.25, 0.5, 1.0], [0, 0, -2]).count == 0
    ctx.end_frame()
    h = ctx.trace([0.25, 0.5, 1.0], [0, 0, -2])
    assert h.shape == ()
    assert h.t == pytest.approx(2.0, abs=1e-5)
    assert h.u == pytest.approx(0.25, abs=1e-5) and h.v == pytest.approx(0.5, abs=1e-5)
    assert (int(h.prim_id), int(h.object_id), int(h.instance_id)) == (0, tri.id, inst.id)
    assert np.allclose(h.normal, [0, 0, 1])
    # Beside the triangle: a miss.
    m = ctx.trace([[0.75, 0.75, 1.0]], [[0, 0, -1]])
    assert not m.mask[0] and np.isinf(m.t[0]) and m.instance_id[0] == rtanim.INVALID_ID
    # Segments before and across the triangle.
    occ = ctx.occluded([[0.25, 0.5, 1.0]] * 2, [0, 0, -2], tfar=[1.9, 2.1])
    assert occ.dtype == np.bool_ and occ.tolist() == [False, True]


@pytest.mark.parametrize(
    "accel",
    ["auto", "bvh", rtanim.Accel.BVH, "kdtree", "grid"],
    ids=["auto", "bvh", "Accel.BVH", "kdtree", "grid"],
)
def test_torus_matches_brute_force(ctx, rng, accel):
    v, t = torus()
    obj = ctx.add_mesh(v, t, accel=accel)
    inst = ctx.instantiate(obj)
    ctx.end_frame()
    world = World().add(inst, v, t)
    rays = random_rays(rng, 400, *bounds(world))
    hits = ctx.trace(rays)
    check_hits(world, rays, hits)
    cut = segments(rng, rays, hits)
    check_occlusion(world, cut, ctx.occluded(cut, coherent=True))
    # The same rays with normalised directions, through the separate-arrays path.
    org, dirs, _, _ = ray_parts(rays)
    dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    h2 = ctx.trace(org, dirs, coherent=True)
    check_hits(world, rtanim.make_rays(org, dirs), h2)


def test_tnear_tfar_interval(ctx):
    v, t = grid(4, z=0.0)
    inst = ctx.instantiate(ctx.add_mesh(v, t))
    ctx.end_frame()
    o = np.array([0.1, 0.2, 1.0])
    d = np.array([0.0, 0.0, -1.0])
    assert ctx.trace(o, d, tnear=0.0, tfar=1.01).count == 1
    assert ctx.trace(o, d, tnear=0.0, tfar=0.99).count == 0
    assert ctx.trace(o, d, tnear=1.01, tfar=5).count == 0
    # Image-shaped input keeps its shape.
    o2 = np.broadcast_to(o, (4, 5, 3))
    h = ctx.trace(o2, d)
    assert h.shape == (4, 5) and h.normal.shape == (4, 5, 3) and np.all(h.instance_id == inst.id)
    assert ctx.occluded(o2, d).shape == (4, 5)


def test_scene_bunny_matches_brute_force(ctx, rng):
    v, t = rtanim.read_off(scene_file("bunny.off"))
    assert v.shape == (37706, 3) and t.shape == (75408, 3)
    ctx.rotate(30, (0, 1, 0))
    ctx.scale(2.0)
    inst = ctx.instantiate(ctx.add_mesh(v, t, accel="bvh"))
    ctx.end_frame()
    world = World().add(inst, v, t, m_rotate(30, (0, 1, 0)) @ m_scale(2, 2, 2))
    n = 96
    rays = random_rays(rng, n, *bounds(world))
    hits = ctx.trace(rays)
    cut = segments(rng, rays, hits)
    rays_and_cut = np.concatenate([rays, cut])  # one brute-force pass for both
    ref = Reference(world, rays_and_cut)
    check_hits(world, rays_and_cut, ctx.trace(rays_and_cut), ref=ref)
    occ = check_occlusion(world, rays_and_cut, ctx.occluded(rays_and_cut), ref=ref)
    assert 0 < occ[n:].sum() < n


# ----- instances and the matrix stack -----------------------------------------------------------


def test_instanced_rotated_scaled_objects(ctx, rng):
    tv, tt = torus(nu=24, nv=12)
    sv, st = sphere(10)
    tor = ctx.add_mesh(tv, tt, accel="bvh")
    sph = ctx.add_mesh(sv, st, accel="auto")
    world = World()

    ctx.load_identity()
    with ctx.matrix():
        ctx.translate(2.0, 0.0, 0.0)
        ctx.rotate(30.0, 1.0, 1.0, 0.0)
        ctx.scale(0.5, 1.0, 1.5)
        a = ctx.instantiate(tor)
    ma = m_translate(2, 0, 0) @ m_rotate(30, (1, 1, 0)) @ m_scale(0.5, 1, 1.5)
    world.add(a, tv, tt, ma)

    with ctx.matrix():
        ctx.rotate(-70.0, (0.0, 0.0, 1.0))
        ctx.translate((0.0, 2.5, 0.5))
        ctx.scale(0.7)
        b = ctx.instantiate(sph)
    mb = m_rotate(-70, (0, 0, 1)) @ m_translate(0, 2.5, 0.5) @ m_scale(0.7, 0.7, 0.7)
    world.add(b, sv, st, mb)

    # An explicit 3x4 matrix, mirrored (negative determinant): normals keep the world-space
    # winding.
    mc = m_translate(-2, -1, 0) @ m_rotate(45, (0, 1, 0)) @ m_scale(-0.8, 0.8, 0.8)
    c = ctx.instantiate(tor, matrix=mc[:3])
    world.add(c, tv, tt, mc)
    # The stack was left as it was: identity.
    d = ctx.instantiate(sph)
    world.add(d, sv, st)
    ctx.end_frame()

    rays = random_rays(rng, 400, *bounds(world))
    h = ctx.trace(rays)
    hit = check_hits(world, rays, h)
    assert set(h.instance_id[hit].tolist()) == {a.id, b.id, c.id, d.id}
    check_occlusion(world, rays, ctx.occluded(rays))
    cut = segments(rng, rays, h)
    occ = check_occlusion(world, cut, ctx.occluded(cut))
    assert 0 < occ.sum() < hit.sum()

    # Move one instance, remove another, delete an object: visible only after end_frame.
    me = m_translate(0, -2.5, 0) @ m_rotate(90, (1, 0, 0))
    ctx.set_transform(b, me)
    ctx.remove_instance(c)
    before = ctx.trace(rays)
    check_hits(world, rays, before)
    ctx.end_frame()
    w2 = World().add(a, tv, tt, ma).add(b, sv, st, me).add(d, sv, st)
    check_hits(w2, rays, ctx.trace(rays), min_hit_fraction=0.1)

    ctx.delete_object(tor)  # takes instance a with it
    ctx.end_frame()
    w3 = World().add(b, sv, st, me).add(d, sv, st)
    h3 = ctx.trace(rays)
    check_hits(w3, rays, h3, min_hit_fraction=0.05)
    assert a.id not in set(h3.instance_id.tolist())
    with pytest.raises(rtanim.UnknownId):
        ctx.set_transform(a, np.eye(4))


def test_mult_and_load_matrix(ctx):
    v, t = grid(2, size=1.0)
    obj = ctx.add_mesh(v, t)
    ctx.load_matrix(m_translate(5, 0, 0)[:3])
    ctx.mult_matrix(m_scale(2, 2, 2))  # current = T * S: scale first, then translate
    inst = ctx.instantiate(obj)
    ctx.load_identity()
    ctx.end_frame()
    # The grid spans x in [-1, 1] after scaling, [4, 6] after translating.
    h = ctx.trace([[4.1, 0.0, 1.0], [3.9, 0.0, 1.0]], [0, 0, -1])
    assert h.mask.tolist() == [True, False] and h.instance_id[0] == inst.id


# ----- deformable and dynamic objects -----------------------------------------------------------


@pytest.mark.parametrize(
    "motion", ["deformable", "dynamic", rtanim.Motion.DEFORMABLE], ids=["deformable", "dynamic", "enum"]
)
def test_update_vertices_and_end_frame(ctx, rng, motion):
    v, t = grid(16, size=2.0)
    obj = ctx.add_mesh(v, t, accel="bvh", motion=motion)
    ctx.rotate(20, (1, 0, 0))
    inst = ctx.instantiate(obj)
    m = m_rotate(20, (1, 0, 0))
    ctx.end_frame()
    xy = rng.uniform(-0.9, 0.9, size=(300, 2))
    org = np.column_stack([xy, np.full(300, 3.0)])
    dirs = np.tile([0.0, 0.05, -1.0], (300, 1))
    rays = rtanim.make_rays(org, dirs)
    check_hits(World().add(inst, v, t, m), rays, ctx.trace(rays), min_hit_fraction=0.8)

    current = v
    for step in range(1, 3):
        w = v.copy()
        w[:, 2] = 0.4 * np.sin(2.0 * v[:, 0] + step) * np.cos(1.5 * v[:, 1])
        w[:, 0] *= 1.0 + 0.1 * step
        obj.update_vertices(w)
        # Not applied before the frame is committed.
        check_hits(World().add(inst, current, t, m), rays, ctx.trace(rays), 0.8)
        ctx.end_frame()
        check_hits(World().add(inst, w, t, m), rays, ctx.trace(rays), min_hit_fraction=0.8)
        current = w


def test_static_objects_reject_updates(ctx):
    v, t = grid(2)
    obj = ctx.add_mesh(v, t, motion="static")
    with pytest.raises(rtanim.InvalidOperation) as e:
        ctx.update_vertices(obj, v)
    assert "static" in e.value.message
    dyn = ctx.add_mesh(v, t, motion="dynamic")
    with pytest.raises(rtanim.InvalidArgument) as e:
        ctx.update_vertices(dyn, v[:-1])
    assert e.value.call == "rta_update_vertices" and e.value.message


# ----- packets ----------------------------------------------------------------------------------


@pytest.fixture
def torus_scene(ctx):
    v, t = torus(nu=32, nv=16)
    obj = ctx.add_mesh(v, t)
    insts = [ctx.instantiate(obj)]
    with ctx.matrix():
        ctx.translate(0.5, 0.5, 0.3)
        ctx.rotate(80, (1, 0, 0))
        insts.append(ctx.instantiate(obj))
    ctx.end_frame()
    return ctx


@pytest.mark.parametrize("n", [1, 7, 64, 256])
def test_packets_equal_single_rays(torus_scene, rng, n):
    ctx = torus_scene
    rays = random_rays(rng, n, (-1.5, -1.5, -1.0), (2.0, 2.0, 1.5))
    single = ctx.trace(rays)
    packet = ctx.trace_packet(rays)
    assert packet.shape == (n,)
    assert np.array_equal(packet.t, single.t), "packet t must equal single-ray t bit for bit"
    same = packet.prim_id == single.prim_id
    assert np.all(same | (packet.t == single.t))
    assert np.array_equal(packet.instance_id, single.instance_id) or np.all(packet.t == single.t)
    assert np.array_equal(np.asarray(packet)[same], np.asarray(single)[same])
    # Shadow segments cut before or after the hit.
    cut = rays.copy()
    fin = np.isfinite(single.t)
    cut["tfar"][fin] = single.t[fin] * np.where(np.arange(n)[fin] % 2 == 0, 0.5, 1.5)
    assert np.array_equal(ctx.occluded_packet(cut), ctx.occluded(cut))
    # Separate arrays give the same packet.
    org, dirs, _, _ = ray_parts(rays)
    assert np.array_equal(ctx.trace_packet(org, dirs).t, single.t)


def test_packet_common_origin(torus_scene, rng):
    ctx = torus_scene
    d = rng.normal(size=(200, 3))
    o = np.array([0.2, 0.1, 3.0])
    single = ctx.trace(o, d)
    packet = ctx.trace_packet(o, d, common_origin=True)
    assert np.array_equal(packet.t, single.t)
    assert np.array_equal(
        ctx.occluded_packet(o, d, tfar=2.0, common_origin=True), ctx.occluded(o, d, tfar=2.0)
    )


def test_packet_size_limits(torus_scene):
    ctx = torus_scene
    with pytest.raises(rtanim.InvalidArgument) as e:
        ctx.trace_packet(np.zeros((257, 3)), [0, 0, 1])
    assert "256" in str(e.value)
    with pytest.raises(rtanim.InvalidArgument) as e:  # refused by the library itself
        ctx.trace_packet(np.zeros((0, 3)), np.zeros((0, 3)))
    assert e.value.call == "rta_trace_packet" and e.value.message
    with pytest.raises(rtanim.InvalidArgument):
        ctx.occluded_packet(np.zeros((0, 3)), np.zeros((0, 3)))


# ----- errors -----------------------------------------------------------------------------------


def test_push_outside_object_raises_invalid_operation(ctx):
    with pytest.raises(rtanim.InvalidOperation) as e:
        ctx.push_triangles([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    err = e.value
    assert isinstance(err, rtanim.RtaError) and isinstance(err, RuntimeError)
    assert err.status == rtanim.Status.ERROR_INVALID_OPERATION
    assert err.call == "rta_push_triangles"
    assert err.message and err.message == ctx.last_error
    assert err.message in str(err)


@pytest.mark.parametrize(
    "action, exc",
    [
        (lambda c: c.end_object(), rtanim.InvalidOperation),
        (lambda c: c.pop_matrix(), rtanim.InvalidOperation),
        (lambda c: c.delete_object(12345), rtanim.UnknownId),
        (lambda c: c.remove_instance(999), rtanim.UnknownId),
        (lambda c: c.instantiate(77), rtanim.UnknownId),
        (lambda c: c.begin_object(accel=4), rtanim.InvalidArgument),
        (lambda c: c.begin_object(accel=99), rtanim.InvalidArgument),
        (lambda c: c.begin_object(motion=7), rtanim.InvalidArgument),
        (lambda c: c.scale(1, 0, 1), rtanim.InvalidArgument),
        (lambda c: c.rotate(10, (0, 0, 0)), rtanim.InvalidArgument),
        (lambda c: c.load_matrix(np.zeros((3, 4))), rtanim.InvalidArgument),
        (lambda c: c.translate(np.nan, 0, 0), rtanim.InvalidArgument),
        (lambda c: c.trace([0, 0, 0], [0, 0, 1], flags=0x80000000), rtanim.InvalidArgument),
        (lambda c: c.occluded([0, 0, 0], [0, 0, 1], flags=0x2), rtanim.InvalidArgument),
    ],
)
def test_library_errors_carry_status_and_message(ctx, action, exc):
    with pytest.raises(exc) as e:
        action(ctx)
    assert e.value.message and e.value.call and e.value.call.startswith("rta_")
    assert e.value.status == exc.default_status


def test_errors_inside_objects_and_recovery(ctx):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    obj = ctx.begin_object("bvh", "static")
    with pytest.raises(rtanim.InvalidOperation):
        ctx.begin_object()  # nested
    ctx.push_triangles(v, [[0, 1, 2]])
    with pytest.raises(rtanim.InvalidArgument) as e:
        ctx.push_triangles(v, [[0, 1, 3]])  # index out of range
    assert "range" in e.value.message
    with pytest.raises(rtanim.InvalidArgument):
        ctx.push_triangles([[0, 0, np.nan]] * 3, [[0, 1, 2]])
    with pytest.raises(rtanim.InvalidOperation):
        ctx.end_frame()  # an object is open
    with pytest.raises(rtanim.InvalidOperation):
        ctx.instantiate(obj)  # still open
    assert ctx.end_object() is obj and obj.triangle_count == 1  # failed calls changed nothing
    # add_mesh cleans up after a failure: no object is left open.
    with pytest.raises(rtanim.InvalidArgument):
        ctx.add_mesh(v, [[0, 1, 5]])
    with ctx.object("auto", "deformable") as o2:
        ctx.push_triangles(v, [[0, 1, 2]])
        ctx.push_triangles(v + 1, [[0, 1, 2]])
    assert o2.triangle_count == 2 and o2.vertex_count == 6
    ctx.instantiate(o2)
    ctx.end_frame()
    h = ctx.trace([[0.2, 0.2, 1], [1.2, 1.2, 2]], [0, 0, -1])
    assert h.prim_id.tolist() == [0, 1] and np.all(h.object_id == o2.id)


def test_python_side_argument_errors(ctx):
    with pytest.raises(rtanim.InvalidArgument) as e:
        ctx.add_mesh(np.zeros((3, 2)), [[0, 1, 2]])
    assert e.value.call is None and isinstance(e.value, ValueError)
    with pytest.raises(rtanim.InvalidArgument):
        ctx.add_mesh(np.zeros((3, 3)), [[0, 1, -2]])
    with pytest.raises(rtanim.InvalidArgument):
        ctx.add_mesh(np.zeros((3, 3)), [[0.0, 1.0, 2.0]])
    with pytest.raises(rtanim.InvalidArgument):
        ctx.begin_object(accel="octree")
    with pytest.raises(rtanim.InvalidArgument):
        ctx.delete_object(2**32)
    with pytest.raises(rtanim.InvalidArgument):
        ctx.trace(np.zeros((4, 3)), np.zeros((3, 3)))
    with pytest.raises(rtanim.InvalidArgument):
        ctx.trace(np.zeros(4, dtype=[("x", "f4")]))
    with pytest.raises(rtanim.InvalidArgument, match="fields"):  # a rays array has its own
        ctx.occluded(rtanim.make_rays(np.zeros((2, 3)), [0, 0, 1]), tfar=1.0)
    with pytest.raises(rtanim.InvalidArgument):
        ctx.load_matrix(np.ones((4, 4)))
    v, t = grid(1)
    obj = ctx.add_mesh(v, t)
    with rtanim.Context(1) as other:
        with pytest.raises(rtanim.InvalidArgument):
            other.instantiate(obj)
    inst = ctx.instantiate(obj)
    with pytest.raises(rtanim.InvalidArgument):
        ctx.delete_object(inst)
    with pytest.raises(rtanim.InvalidArgument):
        ctx.remove_instance(obj)


def test_context_creation_failure_reports_message():
    with pytest.raises(rtanim.RtaError) as e:
        rtanim.Context(build_threads=2**31)
    assert e.value.call == "rta_context_new" and e.value.message


# ----- lifetime ---------------------------------------------------------------------------------


class _Recorder:
    def __init__(self, f):
        self.f, self.args = f, []

    def __call__(self, *args):
        self.args.append(args)
        return self.f(*args)


def _address(p):
    return ctypes.cast(p, ctypes.c_void_p).value


def test_context_manager_frees(monkeypatch):
    rec = _Recorder(_lib.lib.rta_context_free)
    monkeypatch.setattr(_lib.lib, "rta_context_free", rec)
    with rtanim.Context() as c:
        addr = c._address()
        assert not c.closed and addr
    assert c.closed
    assert [_address(a[0]) for a in rec.args] == [addr]
    c.close()  # idempotent
    assert len(rec.args) == 1
    with pytest.raises(rtanim.InvalidOperation, match="closed"):
        c.end_frame()
    with pytest.raises(rtanim.InvalidOperation):
        c.trace([0, 0, 0], [0, 0, 1])

    # Freed on an exception, and by explicit close() and by garbage collection.
    with pytest.raises(KeyError):
        with rtanim.Context() as c2:
            raise KeyError
    assert c2.closed and len(rec.args) == 2
    c3 = rtanim.Context()
    c3.close()
    assert len(rec.args) == 3
    rtanim.Context()
    gc.collect()
    assert len(rec.args) == 4


# ----- zero copy --------------------------------------------------------------------------------


def test_hits_array_passed_in_is_filled(torus_scene, rng):
    ctx = torus_scene
    rays = random_rays(rng, 100, (-1.5, -1.5, -1), (1.5, 1.5, 1))
    out = np.zeros(100, rtanim.HIT_DTYPE)
    out["t"] = -1.0
    res = ctx.trace(rays, out=out)
    assert res.array is out
    assert np.all(out["t"] != -1.0) and res.count > 0
    assert np.shares_memory(res.t, out) and np.shares_memory(res.normal, out)
    assert np.array_equal(np.asarray(res), np.asarray(ctx.trace(rays)))
    # Hits object reuse.
    assert ctx.trace(rays, out=res).array is out
    with pytest.raises(rtanim.InvalidArgument):
        ctx.trace(rays, out=np.zeros(99, rtanim.HIT_DTYPE))
    occ = np.zeros(100, bool)
    assert ctx.occluded(rays, out=occ) is occ
    assert np.array_equal(occ, ctx.occluded(rays))


def test_rays_and_meshes_are_passed_without_copies(ctx, monkeypatch):
    seen = {}

    def spy(name):
        f = getattr(_lib.lib, name)

        def wrapper(*args):
            seen[name] = [_address(a) if isinstance(a, ctypes._Pointer) else a for a in args]
            return f(*args)

        monkeypatch.setattr(_lib.lib, name, wrapper)

    for name in ("rta_push_triangles", "rta_update_vertices", "rta_trace", "rta_occluded"):
        spy(name)
    v, t = grid(3)
    assert v.dtype == np.float32 and t.dtype == np.uint32 and v.flags.c_contiguous
    obj = ctx.add_mesh(v, t, motion="deformable")
    assert seen["rta_push_triangles"][1] == v.ctypes.data
    assert seen["rta_push_triangles"][3] == t.ctypes.data
    ctx.update_vertices(obj, v)
    assert seen["rta_update_vertices"][2] == v.ctypes.data
    # Other layouts are converted (once) and still work.
    v64 = v.astype(np.float64)
    ctx.update_vertices(obj, v64)
    assert seen["rta_update_vertices"][2] != v64.ctypes.data
    ctx.instantiate(obj)
    ctx.end_frame()

    rays = rtanim.make_rays(np.tile([0.1, 0.1, 1.0], (8, 1)), [0, 0, -1])
    assert rtanim.as_rays(rays) is rays
    h = ctx.trace(rays)
    assert seen["rta_trace"][1] == rays.ctypes.data
    assert seen["rta_trace"][2] == h.array.ctypes.data
    ctx.occluded(rays)
    assert seen["rta_occluded"][1] == rays.ctypes.data
    # A strided view is copied once, with the same results.
    strided = np.concatenate([rays, rays])[::2]
    assert not strided.flags.c_contiguous
    assert np.array_equal(np.asarray(ctx.trace(strided)), np.asarray(h))
    # A structured array of another layout is converted by field name.
    other = np.zeros(8, dtype=[(n, "f8") for n in reversed(rtanim.RAY_DTYPE.names)])
    for n in rtanim.RAY_DTYPE.names:
        other[n] = rays[n]
    assert np.array_equal(np.asarray(ctx.trace(other)), np.asarray(h))


# ----- threads ----------------------------------------------------------------------------------


def test_tracing_from_threads_sees_one_frame_per_call(ctx, rng):
    v, t = torus(nu=24, nv=12)
    obj = ctx.add_mesh(v, t)
    inst = ctx.instantiate(obj)
    ctx.end_frame()
    rays = random_rays(rng, 128, (-1.5, -1.5, -0.5), (1.5, 1.5, 0.5))
    at_a = np.asarray(ctx.trace(rays)).copy()
    far = m_translate(100, 0, 0)
    ctx.set_transform(inst, far)
    ctx.end_frame()
    at_b = np.asarray(ctx.trace(rays)).copy()
    assert not np.array_equal(at_a, at_b)

    stop = threading.Event()
    problems = []

    def tracer():
        while not stop.is_set():
            h = np.asarray(ctx.trace(rays))
            if not (np.array_equal(h, at_a) or np.array_equal(h, at_b)):
                problems.append("a trace call mixed two frames")
                return

    threads = [threading.Thread(target=tracer) for _ in range(3)]
    for th in threads:
        th.start()
    try:
        for k in range(40):
            ctx.set_transform(inst, np.eye(4) if k % 2 == 0 else far)
            ctx.end_frame()
    finally:
        stop.set()
        for th in threads:
            th.join()
    assert not problems, problems[0]


# ----- OFF reading ------------------------------------------------------------------------------


def test_read_off_polygons_and_comments(tmp_path):
    p = tmp_path / "quad.off"
    p.write_text("OFF # a comment\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3 255 0 0\n")
    v, t = rtanim.read_off(p)
    assert v.shape == (4, 3) and t.tolist() == [[0, 1, 2], [0, 2, 3]]
    p.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n")
    with pytest.raises(ValueError):
        rtanim.read_off(p)


def test_version_check_rejects_a_major_mismatch():
    class Fake:
        def __init__(self, v):
            self.v = v

        def rta_version(self):
            return self.v

    major = _lib.RTA_VERSION_MAJOR
    with pytest.raises(ImportError, match="major"):
        _lib._check_version(Fake(b"%d.0.0" % (major + 1)), "fake.so")
    with pytest.raises(ImportError, match="unreadable"):
        _lib._check_version(Fake(b"garbage"), "fake.so")
    same = b"%d.%d.%d" % (major, _lib.RTA_VERSION_MINOR, _lib.RTA_VERSION_PATCH + 7)
    assert _lib._check_version(Fake(same), "fake.so") == same.decode()
    if major == 0:  # before 1.0 every minor step may change the API: warn
        with pytest.warns(RuntimeWarning):
            _lib._check_version(Fake(b"0.%d.0" % (_lib.RTA_VERSION_MINOR + 1)), "fake.so")


# ----- the whole C API is reachable from Python -------------------------------------------------


def test_every_header_function_has_a_method():
    """rtanim.C_API names, for each C function, the Python callable that calls it. It must
    cover the header exactly, and each callable's source must name its C function (as
    `"rta_x"` for Context._call or `.rta_x(` on the library), so that a function added to the
    header fails here until a method wraps it."""
    import inspect

    header = set(re.findall(r"\b(rta_\w+)\s*\(", _header_text()))
    assert len(header) >= 30
    missing = sorted(header - set(rtanim.C_API))
    assert not missing, f"C functions without a Python method: {missing}"
    extra = sorted(set(rtanim.C_API) - header)
    assert not extra, f"C_API names functions the header lacks: {extra}"
    for cname, where in rtanim.C_API.items():
        owner, _, attr = where.partition(".")
        base = {"Context": rtanim.Context, "rtanim": rtanim}[owner]
        f = inspect.getattr_static(base, attr) if owner == "Context" else getattr(base, attr)
        if isinstance(f, property):
            f = f.fget
        src = inspect.getsource(f)
        assert f'"{cname}"' in src or f".{cname}(" in src, f"{where} does not call {cname}"


def test_installed_package_is_the_one_tested():
    """run_tests.sh tests a pip-installed copy (RTANIM_TEST_INSTALLED=1): it must not be the
    source tree's, and it must load the library its wheel bundles."""
    if os.environ.get("RTANIM_TEST_INSTALLED") != "1":
        pytest.skip("RTANIM_TEST_INSTALLED is not 1: testing whatever rtanim is importable")
    pkg = Path(rtanim.__file__).resolve().parent
    src = (REPO / "bindings" / "python" / "rtanim").resolve()
    assert pkg != src, f"rtanim was imported from the source tree {src}"
    assert "site-packages" in pkg.parts
    bundled = _lib.bundled_library()
    assert bundled is not None and bundled.parent == pkg, "the wheel bundles no librtanim"
    assert Path(rtanim.library_path).resolve() == bundled.resolve()
    assert (pkg / "py.typed").is_file(), "py.typed is not installed"


# ----- builders, updates and the other per-object settings ---------------------------------------


@pytest.mark.parametrize(
    "accel, build",
    [
        ("bvh", rtanim.Build.SWEEP_SAH),
        ("bvh", "binned_sah"),
        ("bvh", rtanim.Build.SPATIAL_MEDIAN),
        ("bvh", "morton"),
        ("kdtree", rtanim.Build.KD_EXACT_SAH),
        ("kdtree", "kd-binned-sah"),
        ("grid", rtanim.Build.GRID_BOUNDS),
        ("grid", rtanim.Build.GRID_OVERLAP),
    ],
)
def test_builders_match_brute_force_and_are_reported(ctx, rng, accel, build):
    v, t = torus(nu=24, nv=12)
    obj = ctx.add_mesh(v, t, accel=accel, build=build)  # set on the open object
    want = build if isinstance(build, rtanim.Build) else rtanim.Build[build.upper().replace("-", "_")]
    s = obj.stats()
    assert s.accel == rtanim.Accel[accel.upper()] and s.build == want
    assert s.triangles == len(t) and s.memory_bytes > 0 and s.sah_cost_at_build > 0
    inst = ctx.instantiate(obj)
    ctx.end_frame()
    world = World().add(inst, v, t)
    rays = random_rays(rng, 300, *bounds(world))
    check_hits(world, rays, ctx.trace(rays))


def test_set_build_on_a_built_object_rebuilds_at_end_frame(ctx, rng):
    v, t = torus(nu=20, nv=10)
    obj = ctx.add_mesh(v, t, accel="bvh")
    inst = ctx.instantiate(obj)
    ctx.end_frame()
    default_build = obj.stats().build
    other = rtanim.Build.MORTON if default_build != rtanim.Build.MORTON else rtanim.Build.SWEEP_SAH
    ctx.set_build(obj, other)
    ctx.end_frame()
    assert obj.stats().build == other
    world = World().add(inst, v, t)
    rays = random_rays(rng, 200, *bounds(world))
    check_hits(world, rays, ctx.trace(rays))
    # A builder of another engine is refused, naming the engine's own builders.
    with pytest.raises(rtanim.InvalidArgument) as e:
        obj.set_build(rtanim.Build.KD_EXACT_SAH)
    assert e.value.call == "rta_object_set_build" and e.value.message
    with pytest.raises(rtanim.InvalidArgument):
        obj.set_build("octree_sah")  # refused by the bindings: no such name
    with pytest.raises(rtanim.UnknownId):
        ctx.set_build(4242, rtanim.Build.DEFAULT)


@pytest.mark.parametrize(
    "update",
    [rtanim.Update.REFIT, "rebuild", rtanim.Update.REFIT_OR_REBUILD, rtanim.Update.ASYNC_REBUILD],
)
def test_update_strategies_follow_the_vertices(ctx, rng, update):
    v, t = grid(12, size=2.0)
    obj = ctx.add_mesh(v, t, accel="bvh", motion="deformable")
    obj.set_update(update)
    if update == rtanim.Update.REFIT_OR_REBUILD:
        obj.set_rebuild_threshold(1.0)  # rebuild whenever the SAH cost grows at all
    inst = ctx.instantiate(obj)
    ctx.end_frame()
    want = update if isinstance(update, rtanim.Update) else rtanim.Update[update.upper()]
    assert obj.stats().update == want
    xy = rng.uniform(-0.9, 0.9, size=(200, 2))
    rays = rtanim.make_rays(np.column_stack([xy, np.full(200, 3.0)]), [0.0, 0.03, -1.0])
    for step in range(1, 4):
        w = v.copy()
        w[:, 2] = 0.3 * np.sin(3.0 * v[:, 0] + step)
        obj.update_vertices(w)
        ctx.end_frame()
        # An asynchronous rebuild may still be running: the refitted tree serves meanwhile,
        # and either way the hits are those of the new vertices.
        check_hits(World().add(inst, w, t), rays, ctx.trace(rays), min_hit_fraction=0.8)
    assert obj.background_failures() == 0


def test_update_and_threshold_refusals(ctx):
    v, t = grid(2)
    static = ctx.add_mesh(v, t, accel="bvh")
    ctx.set_update(static, rtanim.Update.DEFAULT)  # the one update a static object accepts
    with pytest.raises(rtanim.InvalidArgument) as e:
        ctx.set_update(static, "refit")
    assert e.value.call == "rta_object_set_update"
    assert static.stats().update == rtanim.Update.DEFAULT
    dyn = ctx.add_mesh(v, t, accel="bvh", motion="dynamic")
    for bad in (0.5, float("nan")):
        with pytest.raises(rtanim.InvalidArgument) as e:
            dyn.set_rebuild_threshold(bad)
        assert e.value.call == "rta_object_set_rebuild_threshold"
    with pytest.raises(rtanim.InvalidArgument):
        ctx.set_update(dyn, 99)


def test_lazy_kdtree_builds_as_rays_arrive(ctx, rng):
    v, t = rtanim.read_off(scene_file("bunny.off"))
    obj = ctx.add_mesh(v, t, accel="kdtree", lazy=True)
    inst = ctx.instantiate(obj)
    ctx.end_frame()
    before = obj.built_so_far()
    assert isinstance(before, rtanim.BuiltSoFar) and before.nodes > 0
    world = World().add(inst, v, t)
    lo, hi = bounds(world)
    # Rays into one corner of the bunny's box reach a few cells only.
    rays = random_rays(rng, 64, lo, lo + (hi - lo) * 0.3)
    check_hits(world, rays, ctx.trace(rays), min_hit_fraction=0.0)
    after = obj.built_so_far()
    assert after.nodes > before.nodes and after.triangle_refs > before.triangle_refs
    # An eager kd-tree of the same mesh builds everything at once, and never grows.
    eager = ctx.add_mesh(v, t, accel="kdtree")
    full = eager.built_so_far()
    assert full.nodes >= after.nodes and full.triangle_refs >= after.triangle_refs
    # The BVH always builds at once and refuses a lazy build.
    bvh = ctx.add_mesh(v[:3], [[0, 1, 2]], accel="bvh")
    with pytest.raises(rtanim.InvalidArgument) as e:
        bvh.set_lazy_build(True)
    assert e.value.call == "rta_object_set_lazy_build"
    bvh.set_lazy_build(False)


@pytest.mark.parametrize(
    "density, flags",
    [(0.0, rtanim.GridFlags.DEFAULT), (4.0, rtanim.GridFlags.NONE), (0.5, rtanim.GridFlags.MAILBOX)],
)
def test_grid_options_keep_results(ctx, rng, density, flags):
    v, t = torus(nu=24, nv=12)
    obj = ctx.begin_object("grid")
    ctx.set_grid_options(obj, density, flags)
    ctx.push_triangles(v, t)
    ctx.end_object()
    inst = ctx.instantiate(obj)
    ctx.end_frame()
    world = World().add(inst, v, t)
    rays = random_rays(rng, 300, *bounds(world))
    check_hits(world, rays, ctx.trace(rays))
    obj.set_grid_options(2.0, rtanim.GridFlags.MACROCELLS)  # a built object: rebuilt
    ctx.end_frame()
    check_hits(world, rays, ctx.trace(rays))


def test_grid_options_refusals(ctx):
    v, t = grid(2)
    bvh = ctx.add_mesh(v, t, accel="bvh")
    with pytest.raises(rtanim.InvalidArgument) as e:
        bvh.set_grid_options()
    assert e.value.call == "rta_object_set_grid_options"
    g = ctx.add_mesh(v, t, accel="grid")
    for density, flags in ((-1.0, 3), (float("inf"), 3), (1.0, 0x10)):
        with pytest.raises(rtanim.InvalidArgument):
            g.set_grid_options(density, flags)


def test_per_object_queries_on_unknown_objects(ctx):
    for f in (ctx.object_stats, ctx.built_so_far, ctx.background_failures):
        with pytest.raises(rtanim.UnknownId):
            f(777)


# ----- trimesh-style queries (RayMeshIntersector) ------------------------------------------------


def all_hits_brute_force(o, d, vertices, faces, chunk_elems=1 << 21):
    """Moller-Trumbore of every ray (n, 3) against every triangle, float64: t (n, k) and the
    barycentric margin (n, k); t = inf for a parallel ray or degenerate triangle."""
    tri = vertices.astype(np.float64)[faces.astype(np.int64)]
    v0, e1, e2 = tri[None, :, 0], tri[None, :, 1] - tri[:, 0], tri[None, :, 2] - tri[:, 0]
    n, k = len(o), len(tri)
    t_all, m_all = np.empty((n, k)), np.empty((n, k))
    step = max(1, chunk_elems // max(1, k))
    for a in range(0, n, step):
        sl = slice(a, a + step)
        t, _, _, margin = moller_trumbore(o[sl, None], d[sl, None], v0, e1, e2)
        t_all[sl], m_all[sl] = t, margin
    return t_all, m_all


def check_intersector(mesh, vertices, faces, o, d, min_multi=0):
    """Checks the three trimesh-style queries against the brute force. A "clear" hit lies
    farther than EPS_BARY inside its triangle and at t > 0 beyond the tolerance: the engine
    must report those; a "loose" one may lie on an edge: the engine may report only those."""
    t, margin = all_hits_brute_force(o, d, vertices, faces)
    tol = t_tol(np.where(np.isfinite(t), t, 0.0))
    clear = (margin > EPS_BARY) & (t > tol)
    loose = (margin > -EPS_BARY) & (t > -tol) & np.isfinite(t)
    n = len(o)
    rows = np.arange(n)

    first = mesh.intersects_first(o, d)
    assert first.dtype == np.int64 and first.shape == (n,)
    hit = first >= 0
    assert np.all(first[~hit] == -1)
    assert not np.any(clear[~hit].any(axis=1)), "a ray misses though it clearly hits a triangle"
    assert np.all(loose[rows[hit], first[hit]]), "a ray's first triangle is not on the ray"
    t_first = t[rows[hit], first[hit]]
    t_near = np.where(clear, t, np.inf).min(axis=1)[hit]
    assert np.all(t_first <= t_near + t_tol(t_near)), "the first triangle is not the nearest"

    anyhit = mesh.intersects_any(o, d)
    assert anyhit.dtype == np.bool_ and anyhit.shape == (n,)
    assert np.all(anyhit[clear.any(axis=1)]) and not np.any(anyhit[~loose.any(axis=1)])

    loc, index_ray, index_tri = mesh.intersects_location(o, d)
    assert loc.shape == (len(index_ray), 3) and index_ray.dtype == index_tri.dtype == np.int64
    pairs = set(zip(index_ray.tolist(), index_tri.tolist()))
    assert len(pairs) == len(index_ray), "a (ray, triangle) pair is reported twice"
    want = set(zip(*np.nonzero(clear)))
    assert not (want - pairs), f"clear hits not reported: {sorted(want - pairs)[:10]}"
    assert np.all(loose[index_ray, index_tri]), "a reported triangle is not on its ray"
    t_hit = t[index_ray, index_tri]
    ref_loc = o[index_ray] + t_hit[:, None] * d[index_ray]
    assert np.allclose(loc, ref_loc, atol=1e-4 * (1 + np.abs(ref_loc).max())), "hit locations"
    # Sorted by ray, then by distance along it.
    assert np.all(np.diff(index_ray) >= 0)
    same = np.diff(index_ray) == 0
    assert np.all(np.diff(t_hit)[same] >= -t_tol(t_hit[1:][same]))
    per_ray = np.bincount(index_ray, minlength=n)
    assert per_ray.max() >= min_multi, "no ray crosses the mesh several times"
    # The first of each ray's hits is intersects_first's triangle (or one at its distance).
    firsts = np.nonzero(np.r_[True, ~same])[0]
    assert np.array_equal(index_ray[firsts], rows[hit])
    d_first = np.abs(t_hit[firsts] - t_first)
    assert np.all((index_tri[firsts] == first[hit]) | (d_first <= t_tol(t_first)))

    # multiple_hits=False: the nearest only, the same as intersects_first.
    loc1, ray1, tri1 = mesh.intersects_location(o, d, multiple_hits=False)
    assert np.array_equal(ray1, rows[hit]) and np.array_equal(tri1, first[hit])
    tri_id, ray_id = mesh.intersects_id(o, d, max_hits=2)
    assert np.bincount(ray_id, minlength=n).max() <= 2
    assert set(zip(ray_id.tolist(), tri_id.tolist())) <= pairs
    return per_ray


def test_intersector_on_a_small_mesh(rng):
    v, f = torus(nu=16, nv=8)
    # Rays along x through the middle of the ring cross the tube four times; the others come
    # from all around.
    across = np.column_stack([np.full(100, -3.0), rng.uniform(-0.3, 0.3, (100, 2))])
    along = np.column_stack([np.ones(100), rng.uniform(-0.05, 0.05, (100, 2))])
    rays = random_rays(rng, 200, (-1.4, -1.4, -0.4), (1.4, 1.4, 0.4))
    o0, d0, _, _ = ray_parts(rays)
    o, d = np.concatenate([across, o0]), np.concatenate([along, d0])
    with rtanim.RayMeshIntersector(v, f) as mesh:
        per_ray = check_intersector(mesh, v, f, o, d, min_multi=4)
        assert (per_ray > 0).mean() > 0.3 and (per_ray == 0).any()
    with pytest.raises(rtanim.InvalidOperation):  # closed with the block
        mesh.intersects_any(o, d)


def test_intersector_exact_cases():
    # Two unit squares at z = 0 and z = -1 (two triangles each).
    sq = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    v = np.concatenate([sq, sq - [0, 0, 1]])
    f = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    mesh = rtanim.RayMeshIntersector(v, f, accel="bvh")
    o = np.array([[0.75, 0.25, 1.0], [0.25, 0.75, 1.0], [2.0, 2.0, 1.0], [0.75, 0.25, -0.5]])
    d = np.array([[0, 0, -1], [0, 0, -2], [0, 0, -1], [0, 0, 1]], float)
    assert mesh.intersects_first(o, d).tolist() == [0, 1, -1, 0]
    assert mesh.intersects_any(o, d).tolist() == [True, True, False, True]
    loc, ray, tri = mesh.intersects_location(o, d)
    assert ray.tolist() == [0, 0, 1, 1, 3] and tri.tolist() == [0, 2, 1, 3, 0]
    assert np.allclose(loc, [[0.75, 0.25, 0], [0.75, 0.25, -1], [0.25, 0.75, 0],
                             [0.25, 0.75, -1], [0.75, 0.25, 0]])
    # Behind the origin does not count; a single (3,) ray broadcasts against directions.
    assert mesh.intersects_first([0.5, 0.2, 1.0], [[0, 0, 1], [0, 0, -1]]).tolist() == [-1, 0]
    tri_id, ray_id, where = mesh.intersects_id(o, d, return_locations=True)
    assert np.array_equal(where, loc) and np.array_equal(ray_id, ray)
    with pytest.raises(rtanim.InvalidArgument):
        mesh.intersects_first(np.zeros((3, 3)), np.zeros((2, 3)))
    with pytest.raises(rtanim.InvalidArgument):
        mesh.intersects_id(o, d, max_hits=0)
    empty = mesh.intersects_location(np.zeros((0, 3)), np.zeros((0, 3)))
    assert [a.shape for a in empty] == [(0, 3), (0,), (0,)]
    mesh.close()


def test_intersector_on_bunny(rng):
    v, f = rtanim.read_off(scene_file("bunny.off"))
    lo, hi = v.min(0).astype(float), v.max(0).astype(float)
    rays = random_rays(rng, 48, lo, hi)
    o, d, _, _ = ray_parts(rays)
    with rtanim.RayMeshIntersector(v, f, accel="kdtree") as mesh:
        per_ray = check_intersector(mesh, v, f, o, d, min_multi=2)
    assert (per_ray > 0).mean() > 0.3


# ----- instance masks, hit filters, the error callback ----------------------------------------


def test_callback_types_mirror_the_header():
    found = re.findall(r"typedef ([\w \*]+?)\s*\(\*(Rta\w+Fn)\)\(([^)]*)\);", _header_text())
    assert sorted(name for _, name, _ in found) == ["RtaErrorFn", "RtaFilterFn"]
    for ret, name, params in found:
        fn_type = getattr(_lib, name)
        assert fn_type._restype_ is _ctype(ret + " result", True), name
        ps = [p.strip() for p in params.split(",")]
        assert [_ctype(p, True) for p in ps] == list(fn_type._argtypes_), name


def drop_every_third(calls):
    """The test filter: rejects the triangles whose index is a multiple of 3. It appends to
    ``calls`` what it sees, and fails the test later if a candidate's ray and hit disagree
    (the ray's tfar is the candidate's distance)."""

    def keep(ray, hit):
        calls.append(hit.t == ray.tfar and ray.tnear < hit.t and hit.instance_id != rtanim.INVALID_ID)
        return hit.prim_id % 3 != 0

    return keep


def check_filtered(ctx, rng, vertices, triangles, accel, matrix, n_rays):
    """Instantiates a mesh with ``matrix``, traces rays without a filter, sets
    :func:`drop_every_third`, and checks single rays, occlusion and packets against the brute
    force over the triangles the filter keeps."""
    obj = ctx.add_mesh(vertices, triangles, accel=accel)
    inst = ctx.instantiate(obj, matrix=matrix)
    ctx.end_frame()
    keep = np.arange(len(triangles)) % 3 != 0
    world = World().add(inst, vertices, triangles, matrix, keep=keep)
    rays = random_rays(rng, n_rays, *bounds(world))
    plain = ctx.trace(rays)
    calls = []
    obj.set_filter(drop_every_third(calls))
    assert np.array_equal(ctx.trace(rays).t, plain.t) and not calls, "used before end_frame"
    ctx.end_frame()

    hits = ctx.trace(rays)
    check_hits(world, rays, hits, min_hit_fraction=0.1)
    # Segments cut around the unfiltered first hit: those past a dropped triangle must see
    # through it.
    cut = segments(rng, rays, plain)
    check_occlusion(world, cut, ctx.occluded(cut))
    for a in range(0, n_rays, rtanim.PACKET_MAX):
        sl = slice(a, a + rtanim.PACKET_MAX)
        assert np.array_equal(ctx.trace_packet(rays[sl]).t, hits.t[sl]), "packet hits"
        assert np.array_equal(ctx.occluded_packet(cut[sl]), ctx.occluded(cut[sl])), "packets"
    # The filter changed something: some unfiltered first hits are on dropped triangles, and
    # no filtered one is.
    assert (plain.prim_id[plain.mask] % 3 == 0).any(), "no ray hit a dropped triangle first"
    assert not (hits.prim_id[hits.mask] % 3 == 0).any()
    assert calls and all(calls), f"{calls.count(False)} of {len(calls)} calls had bad arguments"
    return obj, rays, plain


@pytest.mark.parametrize("accel", ["bvh", "kdtree", "grid"])
def test_filter_drops_triangles_like_brute_force(ctx, rng, accel):
    v, t = torus(nu=24, nv=12)
    m = m_translate(0.3, 0, 0) @ m_rotate(40, (1, 0, 0))
    check_filtered(ctx, rng, v, t, accel, m, 600)


def test_filter_on_bunny_like_brute_force(ctx, rng):
    v, t = rtanim.read_off(scene_file("bunny.off"))
    check_filtered(ctx, rng, v, t, "bvh", m_rotate(30, (0, 1, 0)) @ m_scale(2, 2, 2), 300)


def test_replaced_filters_stay_alive_and_frames_keep_theirs(ctx, rng):
    v, t = torus(nu=24, nv=12)
    obj = ctx.add_mesh(v, t)
    ctx.instantiate(obj)
    ctx.end_frame()
    rays = random_rays(rng, 200, (-1.5, -1.5, -0.5), (1.5, 1.5, 0.5))
    plain = ctx.trace(rays)
    assert plain.count > 50
    ctx.set_filter(obj, lambda ray, hit: False)
    ctx.end_frame()
    assert ctx.trace(rays).count == 0
    # Replaced by a filter accepting all: the committed frame keeps calling the first one,
    # which only the Context references now (a freed callback would crash here).
    ctx.set_filter(obj, lambda ray, hit: True)
    gc.collect()
    assert ctx.trace(rays).count == 0 and not ctx.occluded(rays).any()
    ctx.end_frame()
    assert np.array_equal(ctx.trace(rays).t, plain.t)
    ctx.set_filter(obj, lambda ray, hit: False)
    ctx.end_frame()
    ctx.set_filter(obj, None)
    assert ctx.trace(rays).count == 0, "removal applies at end_frame"
    ctx.end_frame()
    assert np.array_equal(ctx.trace(rays).t, plain.t)


@pytest.mark.parametrize("how", ["trace", "occluded", "trace_packet", "occluded_packet"])
def test_filter_exceptions_reject_and_are_raised_after_the_call(ctx, rng, how):
    v, t = torus(nu=24, nv=12)
    obj = ctx.add_mesh(v, t)
    ctx.instantiate(obj)
    ctx.end_frame()
    rays = random_rays(rng, 200, (-1.5, -1.5, -0.5), (1.5, 1.5, 0.5))
    seen = []

    class Boom(Exception):
        pass

    def filt(ray, hit):
        seen.append(int(hit.prim_id))
        if len(seen) == 5:
            raise Boom(f"at prim {hit.prim_id}")
        return True

    ctx.set_filter(obj, filt)
    ctx.end_frame()
    with pytest.raises(Boom) as e:
        getattr(ctx, how)(rays)
    assert e.value.args[0] == f"at prim {seen[4]}"
    assert len(seen) == 5, "the filter is not called again once the call is failing"
    # Nothing is left pending: the next calls trace normally.
    seen.append(None)  # past the 5th call: no more raising
    assert ctx.trace(rays).count > 50
    assert ctx.occluded(rays).any()


def test_filter_exceptions_in_threads_stay_on_their_thread(ctx, rng):
    v, t = torus(nu=24, nv=12)
    obj = ctx.add_mesh(v, t)
    ctx.instantiate(obj)
    ctx.end_frame()
    rays = random_rays(rng, 256, (-1.5, -1.5, -0.5), (1.5, 1.5, 0.5))
    expected = ctx.trace(rays).t.copy()
    bad = threading.local()  # only the thread that sets it raises

    def filt(ray, hit):
        if getattr(bad, "raise_", False):
            raise KeyError("mine")
        return True

    ctx.set_filter(obj, filt)
    ctx.end_frame()
    results = {}

    def worker(k):
        bad.raise_ = k == 0
        try:
            for _ in range(20):
                results[k] = np.array_equal(ctx.trace(rays).t, expected)
        except KeyError as e:
            results[k] = e.args[0]

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(3)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert results == {0: "mine", 1: True, 2: True}


def test_a_filter_may_trace(ctx, rng):
    v, t = torus(nu=24, nv=12)
    obj = ctx.add_mesh(v, t)
    ctx.instantiate(obj)
    ctx.end_frame()
    rays = random_rays(rng, 64, (-1.5, -1.5, -0.5), (1.5, 1.5, 0.5))
    plain = ctx.trace(rays)
    nested = []
    depth = [0]

    def filt(ray, hit):
        # The candidate's ray traced again from inside the filter (whose own calls then just
        # accept): it must hit too, no farther than the candidate.
        if depth[0] > 0:
            return True
        o = [ray.org_x, ray.org_y, ray.org_z]
        d = [ray.dir_x, ray.dir_y, ray.dir_z]
        depth[0] += 1
        try:
            h = ctx.trace(o, d, tnear=ray.tnear, tfar=ray.tfar * 1.01)
        finally:
            depth[0] -= 1
        nested.append(bool(h.mask) and float(h.t) <= hit.t)
        return True

    ctx.set_filter(obj, filt)
    ctx.end_frame()
    assert np.array_equal(ctx.trace(rays).t, plain.t)
    assert nested and all(nested)


def test_masks_hide_instances(ctx, rng):
    v, t = torus(nu=24, nv=12)
    obj = ctx.add_mesh(v, t)
    placed = [(m_translate(0, 0, 0), 1), (m_translate(0.6, 0.3, 0.4) @ m_rotate(70, (1, 0, 0)), 2),
              (m_translate(-0.5, -0.4, -0.3) @ m_scale(0.8, 0.8, 0.8), 1 | 4)]
    insts = []
    for m, mask in placed:
        inst = ctx.instantiate(obj, matrix=m)
        inst.set_mask(mask)
        insts.append((inst, m, mask))
    ctx.end_frame()
    everything = World()
    for inst, m, _ in insts:
        everything.add(inst, v, t, m)
    rays = random_rays(rng, 500, *bounds(everything))
    check_hits(everything, rays, ctx.trace(rays), min_hit_fraction=0.3)
    for ray_mask in (1, 2, 4, 6, 0xFFFFFFFF):
        world = World()
        for inst, m, mask in insts:
            if mask & ray_mask:
                world.add(inst, v, t, m)
        hits = ctx.trace(rays, mask=ray_mask)
        check_hits(world, rays, hits, min_hit_fraction=0.1)
        cut = segments(rng, rays, hits)
        check_occlusion(world, cut, ctx.occluded(cut, mask=ray_mask, coherent=True))
        for a in range(0, len(rays), rtanim.PACKET_MAX):
            sl = slice(a, a + rtanim.PACKET_MAX)
            assert np.array_equal(ctx.trace_packet(rays[sl], mask=ray_mask).t, hits.t[sl])
            occ = ctx.occluded_packet(cut[sl], mask=ray_mask)
            assert np.array_equal(occ, ctx.occluded(cut[sl], mask=ray_mask))
    assert ctx.trace(rays, mask=8).count == 0 and not ctx.occluded(rays, mask=8).any()
    # A mask of 0 hides an instance from every ray, masked or not.
    ctx.set_instance_mask(insts[1][0], 0)
    assert ctx.trace(rays, mask=2).count > 0, "masks apply at end_frame"
    ctx.end_frame()
    assert ctx.trace(rays, mask=2).count == 0
    rest = World().add(insts[0][0], v, t, insts[0][1]).add(insts[2][0], v, t, insts[2][1])
    check_hits(rest, rays, ctx.trace(rays), min_hit_fraction=0.1)


def test_mask_refusals(ctx):
    v, t = torus(nu=8, nv=4)
    inst = ctx.instantiate(ctx.add_mesh(v, t))
    with pytest.raises(rtanim.UnknownId) as e:
        ctx.set_instance_mask(inst.id + 5, 1)
    assert e.value.call == "rta_set_instance_mask"
    with pytest.raises(rtanim.InvalidArgument) as e:
        ctx.set_instance_mask(inst, 1 << 32)
    assert e.value.call is None
    with pytest.raises(rtanim.InvalidArgument):
        ctx.trace([0, 0, 0], [0, 0, 1], mask=-1)
    with pytest.raises(rtanim.UnknownId) as e:
        ctx.set_filter(12345, lambda ray, hit: True)
    assert e.value.call == "rta_object_set_filter"


def test_error_callback_sees_every_failure(ctx):
    seen = []
    ctx.set_error_callback(lambda status, message: seen.append((status, message, threading.get_ident())))
    with pytest.raises(rtanim.UnknownId) as e1:
        ctx.delete_object(12345)
    with pytest.raises(rtanim.InvalidArgument) as e2:
        ctx.trace([0, 0, 0], [0, 0, 1], flags=0x80000000)
    ctx.end_frame()
    ctx.trace([0, 0, 0], [0, 0, 1])
    me = threading.get_ident()
    assert seen == [
        (rtanim.Status.ERROR_UNKNOWN_ID, e1.value.message, me),
        (rtanim.Status.ERROR_INVALID_ARGUMENT, e2.value.message, me),
    ]
    assert isinstance(seen[0][0], rtanim.Status) and "12345" in seen[0][1]
    # On another thread: called there.
    th = threading.Thread(target=lambda: pytest.raises(rtanim.InvalidOperation, ctx.pop_matrix))
    th.start()
    th.join()
    assert len(seen) == 3 and seen[2][0] == rtanim.Status.ERROR_INVALID_OPERATION
    assert seen[2][2] not in (me, None)
    # A callback that raises: its exception replaces the RtaError, which becomes its cause.
    def strict(status, message):
        raise RuntimeError(f"strict: {message}")

    ctx.set_error_callback(strict)
    with pytest.raises(RuntimeError) as e3:
        ctx.remove_instance(777)
    assert isinstance(e3.value.__cause__, rtanim.UnknownId)
    assert str(e3.value) == f"strict: {e3.value.__cause__.message}"
    ctx.end_frame()  # nothing left pending
    ctx.set_error_callback(None)
    with pytest.raises(rtanim.UnknownId):
        ctx.remove_instance(777)
    assert len(seen) == 3


def test_pose_switching_shows_the_other_object(ctx, rng):
    v, t = torus(nu=24, nv=12)
    small = ctx.add_mesh(v * np.float32(0.5), t)
    big = ctx.add_mesh(v, t)
    inst = ctx.instantiate(small)
    ctx.end_frame()
    world = World()
    world.add(inst, v * np.float32(0.5), t)
    rays = random_rays(rng, 400, *bounds(world))
    check_hits(world, rays, ctx.trace(rays), min_hit_fraction=0.05)
    inst.set_object(big)
    assert inst.object is big
    ctx.end_frame()
    world = World()
    world.add(inst, v, t)
    hits = ctx.trace(rays)
    check_hits(world, rays, hits, min_hit_fraction=0.1)
    assert set(hits.object_id[hits.instance_id == inst.id]) == {big.id}
    with pytest.raises(rtanim.UnknownId) as e:
        ctx.set_instance_object(inst, big.id + 7)
    assert e.value.call == "rta_set_instance_object"


def test_replace_triangles_changes_a_dynamic_objects_topology(ctx, rng):
    v, t = torus(nu=16, nv=8)
    obj = ctx.add_mesh(v, t, motion=rtanim.Motion.DYNAMIC)
    inst = ctx.instantiate(obj)
    ctx.end_frame()
    v2, t2 = torus(nu=30, nv=10)
    v2 = v2 * np.float32(1.3)
    obj.replace_triangles(v2, t2)
    assert (obj.vertex_count, obj.triangle_count) == (len(v2), len(t2))
    with pytest.raises(rtanim.InvalidArgument):
        obj.update_vertices(v)  # the old mesh's vertex count
    ctx.end_frame()
    world = World()
    world.add(inst, v2, t2)
    rays = random_rays(rng, 400, *bounds(world))
    check_hits(world, rays, ctx.trace(rays), min_hit_fraction=0.1)
    static = ctx.add_mesh(v, t)
    with pytest.raises(rtanim.InvalidOperation) as e:
        ctx.replace_triangles(static, v2, t2)
    assert e.value.call == "rta_replace_triangles"


def test_frame_stats_count_what_each_commit_did(ctx):
    assert ctx.frame_stats().frame == 0
    v, t = torus(nu=16, nv=8)
    a = ctx.add_mesh(v, t)
    b = ctx.add_mesh(v, t, motion=rtanim.Motion.DEFORMABLE)
    ctx.instantiate(a)
    ctx.instantiate(b)
    ctx.end_frame()
    s = ctx.frame_stats()
    assert (s.frame, s.objects, s.built, s.instances, s.triangles) == (1, 2, 2, 2, 2 * len(t))
    b.update_vertices(v * np.float32(1.1))
    ctx.end_frame()
    s = ctx.frame_stats()
    assert (s.frame, s.refitted, s.unchanged, s.built) == (2, 1, 1, 0)
    assert s.memory_bytes > 0 and s.commit_ms >= 0.0
