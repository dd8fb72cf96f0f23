"""Triangle-mesh walls of a scene as a structure of arrays (DESIGN.md §3, §8).

Contract
--------
One ``Walls`` holds every wall of a scene (container, hopper, gate, user STL parts) as a single
triangle mesh. SI units: metres, metres per second. Plain numpy arrays only, so a checkpoint is
these arrays on disk; nothing here is a kernel.

Sizes: V vertices, T triangles, E unique edges, W named walls.

Per triangle
    ``triangles`` (T, 3) int64 vertex indices, counter-clockwise seen from the side the particles
    are on, so the right-hand normal ``(b - a) x (c - a)`` points INTO the particle domain.
    ``normals`` (T, 3) float64 unit, that normal. ``wall_id`` (T,) int64 index into the per-wall
    arrays. ``triangle_edges`` (T, 3) int64: column k is the edge from ``triangles[:, k]`` to
    ``triangles[:, (k + 1) % 3]``.
Per wall
    ``names`` list[str] (unique), ``active`` (W,) bool (the discharge stage sets the gate's to
    False through ``set_active``), ``velocity`` (W, 3) float64 m/s.
Per edge
    ``edges`` (E, 2) int64 vertex pairs with ``edges[:, 0] < edges[:, 1]``, rows sorted.
    ``edge_triangles`` (E, 2) int64 adjacent triangles in ascending order, -1 pads a boundary edge.
    An edge shared by more than two triangles (non-manifold) is rejected, and so are two triangles
    that traverse their shared edge in the same direction (inconsistent orientation).
Per vertex
    ``vertices`` (V, 3) float64 m, welded: vertices of different walls closer than ``weld_tol``
    are one vertex, so adjacent walls share edges (the gate closes the orifice loop of the hopper).

Feature flags
-------------
``edges``, ``edge_triangles`` and ``triangle_edges`` describe all triangles, active or not. The
flags below describe the ACTIVE surface (triangles of active walls) and ``set_active`` recomputes
them. "Reach" means: some point of the particle domain has that feature as its unique nearest point
on the active surface, i.e. a particle can touch the feature without touching a face first.

``edge_convex`` (E,) bool. With A(e) the active triangles on edge e:
    * |A| = 0: False (the edge belongs to removed walls only).
    * |A| = 1, a free edge of the active sheet (top rim of the container; orifice rim once the gate
      is open): True. A particle reaches round the edge of a sheet, so the edge is touched alone.
    * |A| = 2: let t_A, t_B be unit vectors in faces A, B, perpendicular to the edge, pointing from
      the edge into each face, and n_A the normal of A. The opening angle omega in (0, 2 pi) is the
      angle swept from t_A to t_B through the particle side (through n_A). omega = pi is coplanar
      (the diagonal of a quad: False), omega < pi a concave valley (container/hopper junction,
      omega = pi/2 + theta; corners between neighbouring hopper walls; the orifice rim while the
      gate is closed, omega = pi - theta: all False), omega > pi a convex ridge (in rectangular
      hoppers, the kink where a sloped wall meets its vertical strip, omega = 3 pi/2 - theta: True).
      ``edge_convex = omega > pi + angle_tol``.
``vertex_convex`` (V,) bool. With e_i the unit directions from vertex v to its neighbours along
    active edges, the vertex's Voronoi cone is K = {d : d . e_i < 0 for all i}; for d in K the
    point v + s d (small s > 0) has v as its unique nearest point. ``vertex_convex`` is True when
    K has margin (max over unit d of min_i(-d . e_i) > angle_tol) and K is reachable: always when
    v lies on a free edge (the particle reaches round the sheet), otherwise (a closed fan of
    triangles) only when K lies on the particle side, tested with the angle-weighted pseudo-normal
    n_v of the fan (Baerentzen and Aanaes 2005): d . n_v > 0. Consequences for generated walls:
    True at the four orifice corners of a sloped hopper with the gate open and at the four top
    corners of the container; False at the orifice corners of a flat floor (theta = 0: the floor
    spans 270 degrees round them and the two rim edges cover every direction), at every vertex of
    a flat region, and at every concave corner.
``edge_owner`` (E,) and ``vertex_owner`` (V,) int64: the lowest-index active triangle at the
    edge / vertex, -1 when none. Suggested use by a wall contact kernel: a triangle counts a
    contact as a face contact when the foot of the contact lies in its open interior, or on a
    non-convex edge or vertex that it owns; a foot on a convex edge or vertex is one edge or
    vertex contact. Then every touch is counted once, also above a coplanar diagonal, where both
    faces reach the foot on their common edge.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

#: Angular tolerance (rad) of the coplanar / convex decisions; float32 STL noise on flat regions
#: stays below it for triangles larger than about 1 % of the coordinates' magnitude.
DEFAULT_ANGLE_TOL = 1e-5
#: Default welding distance as a fraction of the bounding-box diagonal of all walls.
REL_WELD_TOL = 1e-7
# Above this valence the vertex margin is found vertex by vertex (Wolfe) to bound memory.
_VECTOR_VALENCE = 24


@dataclass
class WallMesh:
    """One named piece of wall geometry before merging: any triangle soup.

    ``vertices`` (n, 3) m, ``triangles`` (m, 3) indices into them, counter-clockwise seen from the
    particle side. Pieces with the same name become one wall (they must agree on ``active`` and
    ``velocity``).
    """

    name: str
    vertices: np.ndarray
    triangles: np.ndarray
    active: bool = True
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(repr=False)
class Walls:
    """All walls of a scene as one welded triangle mesh (see the module docstring)."""

    vertices: np.ndarray
    triangles: np.ndarray
    normals: np.ndarray
    wall_id: np.ndarray
    names: list[str]
    active: np.ndarray
    velocity: np.ndarray
    edges: np.ndarray
    edge_triangles: np.ndarray
    triangle_edges: np.ndarray
    edge_convex: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    vertex_convex: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    edge_owner: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    vertex_owner: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    weld_tol: float = 0.0
    angle_tol: float = DEFAULT_ANGLE_TOL

    # ------------------------------------------------------------------ construction
    @classmethod
    def concatenate(cls, parts: Sequence["WallMesh | Walls"], weld_tol: float | None = None,
                    angle_tol: float = DEFAULT_ANGLE_TOL) -> "Walls":
        """Merge named meshes (``WallMesh``) and/or existing ``Walls`` into one ``Walls``.

        Vertices closer than ``weld_tol`` (m; default ``REL_WELD_TOL`` times the bounding-box
        diagonal) are welded, see ``weld_vertices``. Then triangles with a repeated vertex or a
        vanishing area are dropped, a repeated triangle (same three vertices, either orientation)
        keeps its first occurrence, and unreferenced vertices are removed. Raises ``ValueError``
        for no triangles, non-finite coordinates, bad indices, non-manifold edges, inconsistent
        orientation, or two pieces of one wall that disagree on ``active`` or ``velocity``.
        """
        meshes: list[WallMesh] = []
        for part in parts:
            if isinstance(part, Walls):
                meshes.extend(part.to_meshes())
            elif isinstance(part, WallMesh):
                meshes.append(part)
            else:
                raise TypeError(f"expected WallMesh or Walls, got {type(part).__name__}")
        if not meshes:
            raise ValueError("no wall meshes given")

        names: list[str] = []
        active: list[bool] = []
        velocity: list[np.ndarray] = []
        points, tris, wids = [], [], []
        offset = 0
        for m in meshes:
            v = np.asarray(m.vertices, dtype=np.float64)
            t = np.asarray(m.triangles)
            if v.ndim != 2 or v.shape[1] != 3:
                raise ValueError(f"wall '{m.name}': vertices must have shape (n, 3), got {v.shape}")
            if t.size == 0:
                t = t.reshape(0, 3)
            if t.ndim != 2 or t.shape[1] != 3 or not np.issubdtype(t.dtype, np.integer):
                raise ValueError(f"wall '{m.name}': triangles must be integers of shape (m, 3)")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"wall '{m.name}': vertex coordinates must be finite")
            if t.size and (t.min() < 0 or t.max() >= len(v)):
                raise ValueError(f"wall '{m.name}': triangle index out of range")
            vel = np.asarray(m.velocity, dtype=np.float64).reshape(3)
            if m.name in names:
                w = names.index(m.name)
                if active[w] != bool(m.active) or not np.array_equal(velocity[w], vel):
                    raise ValueError(f"pieces of wall '{m.name}' disagree on active or velocity")
            else:
                names.append(m.name)
                active.append(bool(m.active))
                velocity.append(vel)
                w = len(names) - 1
            points.append(v)
            tris.append(t.astype(np.int64) + offset)
            wids.append(np.full(len(t), w, dtype=np.int64))
            offset += len(v)

        pts = np.concatenate(points)
        tri = np.concatenate(tris)
        wid = np.concatenate(wids)
        if len(tri) == 0:
            raise ValueError("the walls contain no triangles")
        diag = float(np.linalg.norm(pts.max(0) - pts.min(0))) if len(pts) else 0.0
        if weld_tol is None:
            weld_tol = REL_WELD_TOL * diag
        verts, inv = weld_vertices(pts, weld_tol)
        tri = inv[tri]

        keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 2] != tri[:, 0])
        cross = np.cross(verts[tri[:, 1]] - verts[tri[:, 0]], verts[tri[:, 2]] - verts[tri[:, 0]])
        twice_area = np.linalg.norm(cross, axis=1)
        keep &= twice_area > 1e-14 * max(diag, 1e-300) ** 2
        _, first = np.unique(np.sort(tri[keep], axis=1), axis=0, return_index=True)
        kept = np.nonzero(keep)[0][np.sort(first)]
        tri, wid = tri[kept], wid[kept]
        normals = cross[kept] / twice_area[kept, None]
        if len(tri) == 0:
            raise ValueError("the walls contain no triangles of non-zero area")

        used = np.unique(tri)
        remap = np.full(len(verts), -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        verts, tri = verts[used], remap[tri]

        edges, edge_triangles, triangle_edges = _topology(tri, verts, wid, names)
        walls = cls(vertices=np.ascontiguousarray(verts), triangles=tri, normals=normals,
                    wall_id=wid, names=names, active=np.array(active, dtype=bool),
                    velocity=np.array(velocity, dtype=np.float64).reshape(-1, 3), edges=edges,
                    edge_triangles=edge_triangles, triangle_edges=triangle_edges,
                    weld_tol=float(weld_tol), angle_tol=float(angle_tol))
        walls.refresh_features()
        return walls

    def to_meshes(self) -> list[WallMesh]:
        """One ``WallMesh`` per wall (sharing this object's vertex array)."""
        return [WallMesh(name, self.vertices, self.triangles[self.wall_id == w],
                         bool(self.active[w]), tuple(self.velocity[w]))
                for w, name in enumerate(self.names)]

    # ------------------------------------------------------------------ queries
    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @property
    def n_triangles(self) -> int:
        return len(self.triangles)

    @property
    def n_edges(self) -> int:
        return len(self.edges)

    @property
    def n_walls(self) -> int:
        return len(self.names)

    def wall_index(self, name: str) -> int:
        """Index of the wall called ``name``; ``KeyError`` naming the known walls otherwise."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no wall named {name!r}; walls: {', '.join(self.names)}") from None

    def triangle_active(self) -> np.ndarray:
        """(T,) bool: the triangle belongs to an active wall."""
        return self.active[self.wall_id]

    def triangle_areas(self) -> np.ndarray:
        """(T,) float64 m^2."""
        v = self.vertices[self.triangles]
        return 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)

    def area(self, name: str | None = None) -> float:
        """Total area of one wall, or of all walls when ``name`` is None, m^2."""
        areas = self.triangle_areas()
        if name is None:
            return float(areas.sum())
        return float(areas[self.wall_id == self.wall_index(name)].sum())

    def __repr__(self) -> str:
        walls = ", ".join(name if on else f"{name} (inactive)"
                          for name, on in zip(self.names, self.active))
        return (f"Walls({self.n_vertices} vertices, {self.n_triangles} triangles, "
                f"{self.n_edges} edges; {walls})")

    # ------------------------------------------------------------------ state changes
    def set_active(self, name: str, flag: bool) -> None:
        """Switch a wall on or off (the gate) and recompute the feature flags."""
        w = self.wall_index(name)
        if bool(self.active[w]) != bool(flag):
            self.active[w] = bool(flag)
            self.refresh_features()

    def refresh_features(self) -> None:
        """Recompute ``edge_convex``, ``vertex_convex``, ``edge_owner``, ``vertex_owner`` from the
        active triangles (call after restoring the other arrays from a checkpoint)."""
        tri_act = self.active[self.wall_id]
        et = self.edge_triangles
        valid = et >= 0
        act = valid & tri_act[np.where(valid, et, 0)]
        n_act = act.sum(axis=1)
        self.edge_owner = np.where(act[:, 0], et[:, 0], np.where(act[:, 1], et[:, 1], -1))

        convex = n_act == 1
        two = np.nonzero(n_act == 2)[0]
        if two.size:
            convex[two] = self._ridge(two)
        self.edge_convex = convex

        nv = self.n_vertices
        on_free_edge = np.zeros(nv, dtype=bool)
        on_free_edge[self.edges[n_act == 1].ravel()] = True
        margin, direction = self._vertex_cones(n_act >= 1)
        pseudo = self._pseudo_normals(tri_act)
        reachable = on_free_edge | (np.einsum("ij,ij->i", direction, pseudo) > 0.0)
        self.vertex_convex = (margin > self.angle_tol) & reachable

        owner = np.full(nv, self.n_triangles, dtype=np.int64)
        t_act = np.nonzero(tri_act)[0]
        for k in range(3):
            np.minimum.at(owner, self.triangles[t_act, k], t_act)
        owner[owner == self.n_triangles] = -1
        self.vertex_owner = owner

    # ------------------------------------------------------------------ feature geometry
    def _ridge(self, idx: np.ndarray) -> np.ndarray:
        """edge_convex for edges ``idx`` with two active triangles (opening angle > pi)."""
        v = self.vertices
        a_tri, b_tri = self.edge_triangles[idx, 0], self.edge_triangles[idx, 1]
        e0, e1 = self.edges[idx, 0], self.edges[idx, 1]
        p = v[e0]
        u = _unit(v[e1] - p)

        def into_face(t):
            third = self.triangles[t].sum(axis=1) - e0 - e1
            w = v[third] - p
            return _unit(w - np.einsum("ij,ij->i", w, u)[:, None] * u)

        t_a, t_b = into_face(a_tri), into_face(b_tri)
        n_a, n_b = self.normals[a_tri], self.normals[b_tri]
        phi = np.arctan2(np.einsum("ij,ij->i", t_b, n_a), np.einsum("ij,ij->i", t_b, t_a))
        omega = np.where(phi > 0.0, phi, phi + 2.0 * math.pi)
        # Faces folded onto each other: a knife edge (opposite normals) or a zero-width slit.
        folded = np.abs(phi) <= self.angle_tol
        omega = np.where(folded, np.where(np.einsum("ij,ij->i", n_a, n_b) < 0, 2 * math.pi, 0.0),
                         omega)
        return omega > math.pi + self.angle_tol

    def _vertex_cones(self, edge_active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per vertex: the margin max_d min_i(-d . e_i) of its Voronoi cone and the maximising d.

        The maximiser is the centre of the smallest spherical cap holding all -e_i, fixed by at
        most three of them, so up to ``_VECTOR_VALENCE`` neighbours all candidates are tried at
        once (vectorised over vertices): -e_i, the normalised -(e_i + e_j) and the unit normal of
        the plane through e_i, e_j, e_k (signed to point away from them). Busier vertices (fan
        centres of STL caps) use the dual form, Wolfe's nearest point of conv{e_i}.
        """
        nv = self.n_vertices
        margin = np.full(nv, -np.inf)
        direction = np.zeros((nv, 3))
        ea = self.edges[edge_active]
        if len(ea) == 0:
            return margin, direction
        src = np.concatenate([ea[:, 0], ea[:, 1]])
        dst = np.concatenate([ea[:, 1], ea[:, 0]])
        order = np.argsort(src, kind="stable")
        src, dst = src[order], dst[order]
        dirs = _unit(self.vertices[dst] - self.vertices[src])
        valence = np.bincount(src, minlength=nv)
        start = np.concatenate([[0], np.cumsum(valence)[:-1]])
        for k in np.unique(valence[valence > 0]):
            verts = np.nonzero(valence == k)[0]
            rows = start[verts][:, None] + np.arange(k)
            if k <= _VECTOR_VALENCE:
                m, d = _max_margin(dirs[rows])
            else:
                m = np.empty(len(verts))
                d = np.empty((len(verts), 3))
                for i in range(len(verts)):
                    m[i], d[i] = _max_margin_one(dirs[rows[i]])
            margin[verts], direction[verts] = m, d
        return margin, direction

    def _pseudo_normals(self, tri_act: np.ndarray) -> np.ndarray:
        """(V, 3) angle-weighted sum of the normals of the active triangles at each vertex."""
        pseudo = np.zeros((self.n_vertices, 3))
        t = np.nonzero(tri_act)[0]
        tri, v = self.triangles[t], self.vertices
        for k in range(3):
            a, b, c = tri[:, k], tri[:, (k + 1) % 3], tri[:, (k + 2) % 3]
            x, y = v[b] - v[a], v[c] - v[a]
            angle = np.arctan2(np.linalg.norm(np.cross(x, y), axis=1), np.einsum("ij,ij->i", x, y))
            np.add.at(pseudo, a, angle[:, None] * self.normals[t])
        return pseudo


# ---------------------------------------------------------------------- helpers
def weld_vertices(points: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge nearby points. Returns ``(welded (n, 3), inverse (N,))`` with
    ``welded[inverse] ~= points``.

    Identical points always merge. With ``tol > 0``, points are binned in eight grids of cell
    ``tol`` shifted by 0 or tol/2 per axis, and points sharing a cell in any grid merge
    (transitively). So points closer than tol/2 in every coordinate always merge and two points
    merge directly only if closer than tol in every coordinate. A welded vertex takes the
    coordinates of one of its points (the lexicographically smallest), so exact input stays exact.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    uniq, inv = np.unique(pts, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    n = len(uniq)
    if tol <= 0.0 or n < 2:
        return uniq, inv
    cells = []
    for shift in itertools.product((0.0, 0.5), repeat=3):
        keys = np.floor(uniq / tol + np.array(shift)).astype(np.int64)
        _, cell = np.unique(keys, axis=0, return_inverse=True)
        cell = cell.reshape(-1)
        if cell.max() + 1 < n:
            cells.append(cell)
    if not cells:
        return uniq, inv
    labels = np.arange(n)
    changed = True
    while changed:
        changed = False
        for cell in cells:
            low = np.full(cell.max() + 1, n)
            np.minimum.at(low, cell, labels)
            new = low[cell]
            if np.any(new != labels):
                labels, changed = new, True
    reps, group = np.unique(labels, return_inverse=True)
    return uniq[reps], group.reshape(-1)[inv]


def _unit(x: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    return x / np.where(n > 0.0, n, 1.0)


def _topology(tri: np.ndarray, verts: np.ndarray, wid: np.ndarray, names: list[str]):
    """Unique edges, their one or two triangles, and each triangle's edges; checks that the mesh
    is manifold and consistently oriented."""
    nt = len(tri)
    a = tri.reshape(-1)
    b = np.roll(tri, -1, axis=1).reshape(-1)
    keys = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
    edges, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    if counts.max() > 2:
        e = int(np.argmax(counts > 2))
        raise ValueError(f"non-manifold walls: {int((counts > 2).sum())} edge(s) shared by more "
                         f"than two triangles, e.g. at {_where(verts, edges[e])}")
    half_tri = np.repeat(np.arange(nt, dtype=np.int64), 3)
    order = np.argsort(inv, kind="stable")
    first = np.searchsorted(inv[order], np.arange(len(edges)))
    edge_triangles = np.full((len(edges), 2), -1, dtype=np.int64)
    edge_triangles[:, 0] = half_tri[order[first]]
    shared = np.nonzero(counts == 2)[0]
    h0, h1 = order[first[shared]], order[first[shared] + 1]
    edge_triangles[shared, 1] = half_tri[h1]
    forward = a < b
    bad = forward[h0] == forward[h1]
    if np.any(bad):
        e = shared[np.argmax(bad)]
        w0, w1 = (names[wid[t]] for t in edge_triangles[e])
        raise ValueError(f"inconsistently oriented triangles ({int(bad.sum())} edge(s)), e.g. "
                         f"walls '{w0}' and '{w1}' at {_where(verts, edges[e])}: normals must "
                         "all point into the particle domain")
    return edges.astype(np.int64), edge_triangles, inv.reshape(nt, 3).astype(np.int64)


def _where(verts: np.ndarray, edge: Iterable[int]) -> str:
    mid = verts[list(edge)].mean(axis=0)
    return "(" + ", ".join(f"{c:.6g}" for c in mid) + ") m"


def _cap_candidates(e: np.ndarray) -> np.ndarray:
    """Candidate cap centres for directions e (n, k, 3) -> (n, c, 3), NaN where undefined."""
    k = e.shape[1]
    cands = [-e]
    if k >= 2:
        i, j = np.array(list(itertools.combinations(range(k), 2))).T
        s = e[:, i] + e[:, j]
        norm = np.linalg.norm(s, axis=-1, keepdims=True)
        cands.append(np.where(norm > 1e-12, -s / np.where(norm > 0, norm, 1.0), np.nan))
    if k >= 3:
        i, j, l = np.array(list(itertools.combinations(range(k), 3))).T
        c = np.cross(e[:, j] - e[:, i], e[:, l] - e[:, i])
        norm = np.linalg.norm(c, axis=-1, keepdims=True)
        c = np.where(norm > 1e-12, c / np.where(norm > 0, norm, 1.0), np.nan)
        flip = np.einsum("nck,nck->nc", c, e[:, i]) > 0.0
        cands.append(np.where(flip[..., None], -c, c))
    return np.concatenate(cands, axis=1)


def _max_margin(e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """max over unit d of min_i(-d . e_i) for each row of e (n, k, 3)."""
    cands = _cap_candidates(e)
    m = -np.einsum("ncx,nkx->nck", cands, e).max(axis=2)
    m = np.where(np.isnan(m), -np.inf, m)
    best = np.argmax(m, axis=1)
    rows = np.arange(len(e))
    return m[rows, best], np.nan_to_num(cands[rows, best])


def _max_margin_one(e: np.ndarray) -> tuple[float, np.ndarray]:
    """``_max_margin`` for one vertex of any valence, by duality: max over unit d of
    min_i(-d . e_i) equals the distance from the origin to conv{e_i} when positive (the minimax
    theorem), attained at d = -x/|x| with x the nearest point (Wolfe's algorithm)."""
    x = _min_norm_point(e)
    norm = float(np.linalg.norm(x))
    # The e_i are unit vectors: a nearest point this close to the origin is the origin up to
    # the rounding of the solves (1e-14 was seen with numpy 2.4's lstsq), and its direction is
    # noise.
    if norm <= 1e-12:
        return 0.0, np.zeros(3)
    return norm, -x / norm


def _min_norm_point(p: np.ndarray, max_iter: int = 1000) -> np.ndarray:
    """Point of conv(p) nearest the origin, p (k, 3): Wolfe (1976), minimum-norm-point algorithm
    with major cycles (add the most violating point) and minor cycles (drop points whose affine
    weight is not positive)."""
    norms = np.einsum("ij,ij->i", p, p)
    scale = float(norms.max())
    corral = [int(np.argmin(norms))]
    weights = np.ones(1)
    x = p[corral[0]].copy()
    previous = np.inf
    for _ in range(max_iter):
        xx = float(x @ x)
        if xx <= 1e-28 * scale:
            return np.zeros(3)
        if xx >= previous:  # no progress: rounding, x is as near as it gets
            break
        previous = xx
        proj = p @ x
        j = int(np.argmin(proj))
        if xx - proj[j] <= 1e-13 * scale or j in corral:
            break
        corral.append(j)
        weights = np.append(weights, 0.0)
        for _ in range(max_iter):
            q = p[corral]
            n = len(corral)
            kkt = np.zeros((n + 1, n + 1))
            kkt[:n, :n] = q @ q.T
            kkt[:n, n] = kkt[n, :n] = 1.0
            rhs = np.zeros(n + 1)
            rhs[n] = 1.0
            v = np.linalg.lstsq(kkt, rhs, rcond=None)[0][:n]
            if np.all(v > 1e-14):
                weights = v
                break
            neg = v <= 1e-14
            theta = min(1.0, float(np.min(weights[neg] / (weights[neg] - v[neg] + 1e-300))))
            weights = theta * v + (1.0 - theta) * weights
            keep = weights > 1e-14
            if not keep.any():
                keep[int(np.argmax(weights))] = True
            corral = [c for c, k in zip(corral, keep) if k]
            weights = weights[keep] / weights[keep].sum()
        x = weights @ p[corral]
    return x
