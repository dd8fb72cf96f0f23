"""STL import and export of wall geometry (numpy-stl; binary and ASCII).

Contract
--------
``load_stl(path, name, scale)`` reads a user's wall geometry into a one-wall ``Walls``:

1. read with numpy-stl (binary or ASCII, detected from the file); coordinates times ``scale``
   (e.g. 1e-3 for a file in millimetres) must be metres;
2. weld vertices closer than ``weld_tol`` (default 1e-7 of the bounding-box diagonal, which
   absorbs float32 rounding of the file), drop triangles with a repeated vertex or zero area and
   repeated triangles;
3. orient consistently: in each connected piece (triangles joined through shared edges) every
   shared edge must be traversed in opposite directions, which fixes each piece up to one sign.
   The sign is the one most of the piece's area already has in the file, so a file written with
   normals towards the particles loads unchanged and a few flipped facets are repaired. STL's own
   convention is counter-clockwise seen from OUTSIDE the solid, so for a closed piece the
   particles are outside it; ``flip=True`` turns every piece over (particles inside a closed
   vessel, or on the other side of an open sheet). Open pieces (sheets with free edges, such as a
   hopper surface) are oriented the same way; nothing is closed or filled, and their free edges
   and corners become edge and vertex contacts (``state.walls``). The facet normals stored in the
   file are ignored: many exporters write zeros, and the vertex order is what STL defines.

Any failure is a ``ValueError`` with a one-line message naming the file: missing or unreadable,
no triangles, non-finite coordinates, an edge shared by more than two triangles (non-manifold),
or a piece that cannot be oriented (a Moebius-like strip).
"""

from __future__ import annotations

from collections import deque
from pathlib import Path
from typing import Sequence

import numpy as np

from polysq_cli.state.walls import (DEFAULT_ANGLE_TOL, REL_WELD_TOL, WallMesh, Walls,
                                    weld_vertices)


def load_stl(path: str | Path, name: str, scale: float = 1.0, *, weld_tol: float | None = None,
             flip: bool = False, active: bool = True,
             angle_tol: float = DEFAULT_ANGLE_TOL) -> Walls:
    """Read the STL file ``path`` as one wall called ``name`` (see the module docstring).

    ``weld_tol`` is in metres, after scaling. Returns a ``Walls`` with one wall; merge it with
    generated walls through ``Walls.concatenate``.
    """
    path = Path(path)
    if not (np.isfinite(scale) and scale > 0.0):
        raise ValueError(f"STL file {path}: scale must be a positive number, got {scale!r}")
    vectors = _read(path) * float(scale)
    if len(vectors) == 0:
        raise ValueError(f"STL file {path} contains no triangles")
    if not np.all(np.isfinite(vectors)):
        raise ValueError(f"STL file {path} has non-finite vertex coordinates")

    points = vectors.reshape(-1, 3)
    if weld_tol is None:
        weld_tol = REL_WELD_TOL * float(np.linalg.norm(points.max(0) - points.min(0)))
    verts, inv = weld_vertices(points, weld_tol)
    tri = inv.reshape(-1, 3).astype(np.int64)
    tri = _clean(tri, verts)
    if len(tri) == 0:
        raise ValueError(f"STL file {path} contains no triangles of non-zero area")
    try:
        tri = _orient(tri, verts, flip)
        return Walls.concatenate([WallMesh(name, verts, tri, active=active)], weld_tol=weld_tol,
                                 angle_tol=angle_tol)
    except ValueError as exc:
        raise ValueError(f"STL file {path}: {exc}") from None


def save_stl(walls: Walls, path: str | Path, *, binary: bool = True,
             names: Sequence[str] | None = None) -> None:
    """Write the triangles of ``walls`` (only the walls in ``names`` if given) to an STL file,
    binary or ASCII, keeping their winding (normals towards the particles)."""
    from stl import Mode, mesh as stl_mesh

    keep = np.ones(walls.n_triangles, dtype=bool)
    if names is not None:
        keep = np.isin(walls.wall_id, [walls.wall_index(n) for n in names])
    data = np.zeros(int(keep.sum()), dtype=stl_mesh.Mesh.dtype)
    out = stl_mesh.Mesh(data, remove_empty_areas=False)
    out.vectors[:] = walls.vertices[walls.triangles[keep]]
    out.update_normals()
    out.save(str(path), mode=Mode.BINARY if binary else Mode.ASCII)


def _read(path: Path) -> np.ndarray:
    from stl import mesh as stl_mesh

    if not path.is_file():
        raise ValueError(f"STL file {path} does not exist or is not a file")
    try:
        m = stl_mesh.Mesh.from_file(str(path))
    except Exception as exc:  # numpy-stl raises several types for malformed files
        detail = " ".join(str(exc).split()) or type(exc).__name__
        raise ValueError(f"cannot read STL file {path}: {detail}") from None
    return np.asarray(m.vectors, dtype=np.float64).reshape(-1, 3, 3)


def _clean(tri: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """Drop triangles with a repeated vertex or (relative) zero area, and repeated triangles."""
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 2] != tri[:, 0])
    diag = float(np.linalg.norm(verts.max(0) - verts.min(0)))
    v = verts[tri]
    twice_area = np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
    keep &= twice_area > 1e-14 * max(diag, 1e-300) ** 2
    tri = tri[keep]
    _, first = np.unique(np.sort(tri, axis=1), axis=0, return_index=True)
    return tri[np.sort(first)]


def _orient(tri: np.ndarray, verts: np.ndarray, flip: bool) -> np.ndarray:
    """Consistent winding per connected piece, sign by area-weighted majority of the file."""
    nt = len(tri)
    a = tri.reshape(-1)
    b = np.roll(tri, -1, axis=1).reshape(-1)
    keys = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
    _, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    if counts.max() > 2:
        raise ValueError(f"non-manifold mesh: {int((counts > 2).sum())} edge(s) shared by more "
                         "than two triangles")
    order = np.argsort(inv, kind="stable")
    first = np.searchsorted(inv[order], np.nonzero(counts == 2)[0])
    h0, h1 = order[first], order[first + 1]
    t0, t1 = h0 // 3, h1 // 3
    forward = a < b
    parity = (forward[h0] == forward[h1]).astype(np.int8)  # 1: one of the two must turn over

    nbr_start = np.zeros(nt + 1, dtype=np.int64)
    src = np.concatenate([t0, t1])
    dst = np.concatenate([t1, t0])
    par = np.concatenate([parity, parity])
    o = np.argsort(src, kind="stable")
    src, dst, par = src[o], dst[o], par[o]
    np.add.at(nbr_start, src + 1, 1)
    nbr_start = np.cumsum(nbr_start)

    turn = np.full(nt, -1, dtype=np.int8)
    piece = np.full(nt, -1, dtype=np.int64)
    n_pieces = 0
    for seed in range(nt):
        if turn[seed] >= 0:
            continue
        turn[seed], piece[seed] = 0, n_pieces
        queue = deque([seed])
        while queue:
            t = queue.popleft()
            for k in range(nbr_start[t], nbr_start[t + 1]):
                u, want = dst[k], turn[t] ^ par[k]
                if turn[u] < 0:
                    turn[u], piece[u] = want, n_pieces
                    queue.append(u)
                elif turn[u] != want:
                    where = ", ".join(f"{c:.6g}" for c in verts[tri[u]].mean(axis=0))
                    raise ValueError(f"the surface cannot be oriented consistently (a "
                                     f"Moebius-like piece) near ({where}) m")
        n_pieces += 1

    v = verts[tri]
    area = np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
    kept_area = np.bincount(piece, weights=np.where(turn == 0, area, -area), minlength=n_pieces)
    turn ^= (kept_area[piece] < 0).astype(np.int8)
    if flip:
        turn ^= 1
    out = tri.copy()
    out[turn == 1] = out[turn == 1][:, ::-1]
    return out
