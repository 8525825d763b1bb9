"""Reading triangle meshes from OFF files (Object File Format, as in the CGAL demo data)."""

from __future__ import annotations

import os
import re
from typing import List, Optional, Tuple, Union

import numpy as np
from numpy.typing import NDArray

__all__ = ["read_off"]


_Mesh = Tuple[NDArray[np.float32], NDArray[np.uint32]]


def read_off(path: Union[str, "os.PathLike[str]"]) -> _Mesh:
    """Returns ``(vertices, triangles)``: (N, 3) float32 and (M, 3) uint32.

    Handles the plain ``OFF`` header (counts on the same or the next line), ``#`` comments,
    extra per-vertex or per-face values (colours), and polygons, which are split into fans.
    Raises ValueError on a malformed file.
    """
    with open(path, "r", encoding="ascii", errors="replace") as f:
        text = f.read()
    if "#" in text:
        text = re.sub(r"#[^\n]*", "", text)
    fast = _read_plain_triangles(text)
    if fast is not None:
        return fast
    lines = [ln.split() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln]
    if not lines or not lines[0][0].endswith("OFF"):
        raise ValueError(f"{path}: not an OFF file (no OFF header)")
    head = lines[0][1:] or (lines[1] if len(lines) > 1 else [])
    body = 1 if lines[0][1:] else 2
    try:
        nv, nf = int(head[0]), int(head[1])
    except (IndexError, ValueError):
        raise ValueError(f"{path}: bad OFF counts line {' '.join(head)!r}") from None
    if len(lines) < body + nv + nf:
        raise ValueError(f"{path}: expected {nv} vertices and {nf} faces, file is shorter")
    try:
        vertices = np.array([ln[:3] for ln in lines[body : body + nv]], dtype=np.float32)
        tris: List[Tuple[int, int, int]] = []
        for ln in lines[body + nv : body + nv + nf]:
            k = int(ln[0])
            idx = [int(x) for x in ln[1 : 1 + k]]
            if k < 3 or len(idx) != k:
                raise ValueError(f"bad face {' '.join(ln)!r}")
            tris.extend((idx[0], idx[i], idx[i + 1]) for i in range(1, k - 1))
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None
    vertices = vertices.reshape(-1, 3)
    triangles = np.array(tris, dtype=np.int64).reshape(-1, 3)
    if triangles.size and (triangles.min() < 0 or triangles.max() >= nv):
        raise ValueError(f"{path}: a face index is out of range for {nv} vertices")
    return vertices, triangles.astype(np.uint32)


def _read_plain_triangles(text: str) -> Optional[_Mesh]:
    """Vectorised path for the common case: "OFF", three counts, bare xyz vertices and
    triangles only (what the CGAL data sets use). None when the file is anything else."""
    tok = text.split()
    if len(tok) < 4 or tok[0] != "OFF":
        return None
    try:
        nv, nf = int(tok[1]), int(tok[2])
        int(tok[3])
    except ValueError:
        return None
    a = 4 + 3 * nv
    if nv < 0 or nf < 0 or len(tok) != a + 4 * nf:
        return None
    try:
        vertices = np.array(tok[4:a], dtype=np.float32).reshape(nv, 3)
        faces = np.array(tok[a:], dtype=np.int64).reshape(nf, 4)
    except ValueError:
        return None
    if not np.all(faces[:, 0] == 3):
        return None
    tris = faces[:, 1:]
    if tris.size and (tris.min() < 0 or tris.max() >= nv):
        return None  # the careful path reports it
    return vertices, tris.astype(np.uint32)
