#!/usr/bin/env python3
"""Render an image with rtanim from Python: a built-in procedural scene, or an OFF mesh.

    python3 bindings/python/examples/render.py                      # built-in scene -> render.png
    python3 bindings/python/examples/render.py mesh.off -o out.ppm  # an OFF file
    python3 bindings/python/examples/render.py --size 320x240 --packets

Primary rays are traced as one NumPy array (or as 16x16 packets with --packets), shaded with a
Lambert term and a shadow ray per pixel towards a directional light. Writes PNG (or any format
Pillow knows) when Pillow is installed, else a binary PPM.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

try:
    import rtanim
except ImportError:  # run from a checkout without installing: use the package next door
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    import rtanim


def torus(R=1.0, r=0.35, nu=64, nv=32):
    a = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    b = np.linspace(0, 2 * np.pi, nv, endpoint=False)
    A, B = np.meshgrid(a, b, indexing="ij")
    v = np.stack(
        [(R + r * np.cos(B)) * np.cos(A), (R + r * np.cos(B)) * np.sin(A), r * np.sin(B)], -1
    )
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    p00, p10 = i * nv + j, ((i + 1) % nu) * nv + j
    p01, p11 = i * nv + (j + 1) % nv, ((i + 1) % nu) * nv + (j + 1) % nv
    t = np.concatenate([np.stack([p00, p10, p11], -1), np.stack([p00, p11, p01], -1)])
    return v.reshape(-1, 3), t.reshape(-1, 3)


def icosphere(subdivisions=3):
    p = (1 + 5**0.5) / 2
    v = [(-1, p, 0), (1, p, 0), (-1, -p, 0), (1, -p, 0), (0, -1, p), (0, 1, p),
         (0, -1, -p), (0, 1, -p), (p, 0, -1), (p, 0, 1), (-p, 0, -1), (-p, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
         (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
         (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    verts = [np.array(x, float) / np.linalg.norm(x) for x in v]
    for _ in range(subdivisions):
        cache, nf = {}, []

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        for a, b, c in f:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            nf += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        f = nf
    return np.array(verts), np.array(f)


def ground(size=10.0):
    h = size / 2
    v = np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]], float)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def build_procedural(ctx):
    """Two tori and three spheres on a ground plane; returns a camera (eye, target, colours)."""
    tv, tt = torus()
    sv, st = icosphere(3)
    gv, gt = ground()
    tor = ctx.add_mesh(tv, tt, accel="bvh")
    sph = ctx.add_mesh(sv, st, accel="bvh")
    gnd = ctx.add_mesh(gv, gt)
    colours = {}
    ctx.load_identity()
    colours[ctx.instantiate(gnd).id] = (0.8, 0.8, 0.75)
    with ctx.matrix():
        ctx.translate(0, 0, 0.6)
        ctx.rotate(25, (1, 0, 0))
        colours[ctx.instantiate(tor).id] = (0.9, 0.45, 0.2)
    with ctx.matrix():
        ctx.translate(1.8, 1.2, 0.9)
        ctx.rotate(70, (0, 1, 0))
        ctx.scale(0.6, 0.6, 0.9)
        colours[ctx.instantiate(tor).id] = (0.3, 0.7, 0.35)
    for x, y, r, c in [(-1.6, 0.8, 0.5, (0.25, 0.45, 0.9)), (0.3, -1.7, 0.35, (0.9, 0.85, 0.3)),
                       (-0.4, 1.9, 0.7, (0.7, 0.3, 0.7))]:
        with ctx.matrix():
            ctx.translate(x, y, r)
            ctx.scale(r)
            colours[ctx.instantiate(sph).id] = c
    ctx.end_frame()
    return np.array([4.5, -5.5, 3.2]), np.array([0.0, 0.3, 0.5]), colours


def build_off(ctx, path):
    v, t = rtanim.read_off(path)
    obj = ctx.add_mesh(v, t, accel="bvh")
    ctx.load_identity()
    inst = ctx.instantiate(obj)
    ctx.end_frame()
    lo, hi = v.min(0).astype(float), v.max(0).astype(float)
    centre, radius = (lo + hi) / 2, np.linalg.norm(hi - lo) / 2
    eye = centre + radius * np.array([0.4, -0.9, 2.4])  # most OFF meshes face +z, y up
    print(f"{path}: {len(v)} vertices, {len(t)} triangles")
    return eye, centre, {inst.id: (0.85, 0.8, 0.7)}, np.array([0.0, 1.0, 0.0])


def camera_rays(eye, target, up, width, height, fov=40.0):
    fwd = target - eye
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, up)
    right /= np.linalg.norm(right)
    cup = np.cross(right, fwd)
    half = np.tan(np.radians(fov) / 2)
    xs = (np.arange(width) + 0.5) / width * 2 - 1
    ys = 1 - (np.arange(height) + 0.5) / height * 2
    X, Y = np.meshgrid(xs * half * width / height, ys * half)
    dirs = fwd + X[..., None] * right + Y[..., None] * cup
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    return rtanim.make_rays(np.broadcast_to(eye, dirs.shape), dirs)


def trace_in_packets(ctx, rays, tile=16):
    """Traces an (H, W) ray image in tile x tile packets (tile*tile <= 256)."""
    h, w = rays.shape
    out = np.empty((h, w), rtanim.HIT_DTYPE)
    for y in range(0, h, tile):
        for x in range(0, w, tile):
            block = rays[y : y + tile, x : x + tile]
            hits = ctx.trace_packet(block, common_origin=True)
            out[y : y + tile, x : x + tile] = np.asarray(hits).reshape(block.shape)
    return rtanim.Hits(out)


def shade(ctx, rays, hits, colours, light, up):
    hit = hits.mask
    n = hits.normal.astype(np.float64)
    d = np.stack([rays["dir_x"], rays["dir_y"], rays["dir_z"]], -1)
    n = np.where((np.einsum("...k,...k->...", n, d) > 0)[..., None], -n, n)  # face the eye
    lam = np.clip(np.einsum("...k,k->...", n, light), 0, None)
    # Shadow rays from just above the surface towards the light.
    p = np.nan_to_num(hits.points(rays)) + 1e-4 * n
    shadow = ctx.occluded(p, np.broadcast_to(light, p.shape), tnear=1e-4, coherent=True)
    base = np.zeros(hit.shape + (3,))
    for inst, c in colours.items():
        base[hits.instance_id == inst] = c
    lit = base * (0.15 + 0.85 * lam * ~shadow)[..., None]
    sky = np.array([0.55, 0.7, 0.95]) * (0.6 + 0.4 * np.clip(d @ up, 0, 1))[..., None]
    img = np.where(hit[..., None], lit, sky)
    return (np.clip(img, 0, 1) ** (1 / 2.2) * 255 + 0.5).astype(np.uint8)


def save(img, path):
    path = Path(path)
    if path.suffix.lower() != ".ppm":
        try:
            from PIL import Image
        except ImportError:
            path = path.with_suffix(".ppm")
            print("Pillow is not installed; writing a PPM instead")
        else:
            Image.fromarray(img).save(path)
            return path
    with open(path, "wb") as f:
        f.write(b"P6\n%d %d\n255\n" % (img.shape[1], img.shape[0]))
        f.write(np.ascontiguousarray(img).tobytes())
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mesh", nargs="?", help="OFF file to render (default: built-in scene)")
    ap.add_argument("-o", "--out", default="render.png", help="output image (.png needs Pillow)")
    ap.add_argument("--size", default="640x480", help="WIDTHxHEIGHT")
    ap.add_argument("--packets", action="store_true", help="trace 16x16 packets")
    args = ap.parse_args(argv)
    width, height = (int(x) for x in args.size.lower().split("x"))

    with rtanim.Context() as ctx:
        t0 = time.perf_counter()
        if args.mesh:
            eye, target, colours, up = build_off(ctx, args.mesh)
            light = np.array([0.3, 0.8, 0.6])
        else:
            eye, target, colours = build_procedural(ctx)
            up = np.array([0.0, 0.0, 1.0])
            light = np.array([-0.4, -0.5, 0.8])
        light /= np.linalg.norm(light)
        t1 = time.perf_counter()
        rays = camera_rays(eye, target, up, width, height)
        hits = trace_in_packets(ctx, rays) if args.packets else ctx.trace(rays, coherent=True)
        t2 = time.perf_counter()
        img = shade(ctx, rays, hits, colours, light, up)
        t3 = time.perf_counter()
    out = save(img, args.out)
    print(
        f"{width}x{height}: build {1e3 * (t1 - t0):.1f} ms, primary rays {1e3 * (t2 - t1):.1f} ms "
        f"({'packets' if args.packets else 'one array'}), shading + shadows "
        f"{1e3 * (t3 - t2):.1f} ms; {hits.count} hits -> {out}"
    )


if __name__ == "__main__":
    main()
