"""Wall meshes: generated container / hopper / gate, feature flags, STL import.

The checks are independent of the code under test: areas and planes come from the analytic
hopper of paper Fig. 10, normals and edge counts are recomputed here from the raw triangles, and
edge_convex / vertex_convex are checked against a brute-force answer to "can a particle touch this
feature alone": sample points around the feature, find the nearest point of the whole active
surface with a naive point-triangle routine (Ericson, Real-Time Collision Detection §5.1.5), and
see whether that nearest point is the feature itself.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict

import numpy as np
import pytest
from stl import Mode
from stl import mesh as stl_mesh

from polysq_cli.config.schema import Container, Gate, Geometry, Hopper
from polysq_cli.geometry import build_walls, domain_bounds, load_stl, orifice_z, save_stl
from polysq_cli.state.walls import WallMesh, Walls

PAPER = dict(L0=0.075, W0=0.075, H=0.180, L1=0.025, W1=0.025)
PAPER_ANGLES = [0, 15, 30, 45, 60, 75]
CASES = [dict(PAPER, theta=float(a)) for a in PAPER_ANGLES] + [
    # h_x > h_y: the y-walls end first and continue as vertical strips in y = +-W1/2
    dict(L0=0.075, W0=0.060, H=0.10, L1=0.025, W1=0.020, theta=30.0),
    # h_y > h_x: strips in x = +-L1/2
    dict(L0=0.080, W0=0.075, H=0.10, L1=0.040, W1=0.025, theta=45.0),
    dict(L0=0.075, W0=0.060, H=0.10, L1=0.025, W1=0.020, theta=0.0),
]
IDS = [f"{c['L0'] * 1e3:g}x{c['W0'] * 1e3:g}-{c['L1'] * 1e3:g}x{c['W1'] * 1e3:g}-th{c['theta']:g}"
       for c in CASES]


def geometry(c, gate=True, hopper=True):
    return Geometry(container=Container(length=c["L0"], width=c["W0"], height=c["H"]),
                    hopper=Hopper(base_angle_deg=c["theta"], orifice_length=c["L1"],
                                  orifice_width=c["W1"]) if hopper else None,
                    gate=Gate(enabled=gate))


def drops(c):
    t = math.tan(math.radians(c["theta"]))
    return (c["L0"] - c["L1"]) / 2 * t, (c["W0"] - c["W1"]) / 2 * t


# ---------------------------------------------------------------- raw-triangle helpers
def coords(w, mask=None):
    tri = w.triangles if mask is None else w.triangles[mask]
    return w.vertices[tri]


def own_normals(v):
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def own_areas(v):
    return 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)


def of_wall(w, name):
    return w.wall_id == w.names.index(name)


def edge_counts(tri):
    und = Counter()
    directed = Counter()
    for t in tri.tolist():
        for k in range(3):
            a, b = t[k], t[(k + 1) % 3]
            und[(min(a, b), max(a, b))] += 1
            directed[(a, b)] += 1
    return und, directed


def boundary_loops(tri):
    """Connected components of the boundary-edge graph, each as a list of edges."""
    und, _ = edge_counts(tri)
    bnd = [e for e, n in und.items() if n == 1]
    adj = defaultdict(list)
    for a, b in bnd:
        adj[a].append(b)
        adj[b].append(a)
    assert all(len(n) == 2 for n in adj.values()), "boundary vertex of degree != 2"
    seen, loops = set(), []
    for start in adj:
        if start in seen:
            continue
        stack, comp = [start], set()
        while stack:
            v = stack.pop()
            if v not in comp:
                comp.add(v)
                stack.extend(adj[v])
        seen |= comp
        loops.append([e for e in bnd if e[0] in comp])
    return loops


def ordered_loop(edges):
    nxt = defaultdict(list)
    for a, b in edges:
        nxt[a].append(b)
        nxt[b].append(a)
    start = edges[0][0]
    order, prev, cur = [start], None, start
    while True:
        cand = [v for v in nxt[cur] if v != prev]
        prev, cur = cur, cand[0]
        if cur == start:
            return order
        order.append(cur)


# ---------------------------------------------------------------- naive nearest point
def closest_on_triangles(p, tris):
    """Nearest point of each triangle to each point: p (P, 3), tris (T, 3, 3) -> (P, T, 3)."""
    p = p[:, None, :]
    a, b, c = (tris[None, :, k, :] for k in range(3))
    ab, ac = b - a, c - a

    def dot(x, y):
        return np.einsum("ptk,ptk->pt", *np.broadcast_arrays(x, y))

    ap, bp, cp = p - a, p - b, p - c
    d1, d2, d3, d4, d5, d6 = dot(ab, ap), dot(ac, ap), dot(ab, bp), dot(ac, bp), dot(ab, cp), \
        dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        out = a + ab * (vb / den)[..., None] + ac * (vc / den)[..., None]
        regions = [  # applied in reverse of Ericson's test order, so his first test wins
            ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),
             b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)))[..., None]),
            ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * (d2 / (d2 - d6))[..., None]),
            ((d6 >= 0) & (d5 <= d6), np.broadcast_to(c, out.shape)),
            ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * (d1 / (d1 - d3))[..., None]),
            ((d3 >= 0) & (d4 <= d3), np.broadcast_to(b, out.shape)),
            ((d1 <= 0) & (d2 <= 0), np.broadcast_to(a, out.shape)),
        ]
        for mask, value in regions:
            out = np.where(mask[..., None], value, out)
    return out


def accessible(p, c, gate_open, hopper=True):
    """Points a particle can occupy: inside the container or hopper, above the open top, and,
    with the gate open, in the column under the container (where discharged particles fall)."""
    x, y, z = np.abs(p[:, 0]), np.abs(p[:, 1]), p[:, 2]
    ok = (z > c["H"]) | ((z >= 0) & (z <= c["H"]) & (x < c["L0"] / 2) & (y < c["W0"] / 2))
    if not hopper:
        return ok
    zo = -max(drops(c))
    if c["theta"] > 0:
        t = math.tan(math.radians(c["theta"]))
        hx = np.maximum(c["L1"] / 2, c["L0"] / 2 + z / t)
        hy = np.maximum(c["W1"] / 2, c["W0"] / 2 + z / t)
        ok |= (z < 0) & (z >= zo) & (x < hx) & (y < hy)
    if gate_open:
        ok |= (z < zo) & (x < c["L0"] / 2) & (y < c["W0"] / 2)
    return ok


def nearest_is(point_set, target, tris, tol):
    """For each point: is the nearest point of the surface ``tris`` (to within tol) ``target``?"""
    cp = closest_on_triangles(point_set, tris)
    dist = np.linalg.norm(cp - point_set[:, None, :], axis=2)
    dmin = dist.min(axis=1, keepdims=True)
    at_min = dist <= dmin + tol
    off = np.linalg.norm(cp - target, axis=2) > tol
    return ~np.any(at_min & off, axis=1)


def brute_edge_convex(w, c, gate_open, hopper=True, eps=1e-5, n=96):
    tact = w.active[w.wall_id]
    tris = coords(w, tact)
    tn = own_normals(coords(w))
    result = np.zeros(w.n_edges, dtype=bool)
    phi = 2 * np.pi * (np.arange(n) + 0.37) / n
    for e, (i, j) in enumerate(w.edges):
        if not np.any(tact[w.edge_triangles[e][w.edge_triangles[e] >= 0]]):
            continue
        p, q = w.vertices[i], w.vertices[j]
        m = 0.5 * (p + q)
        u = (q - p) / np.linalg.norm(q - p)
        b1 = np.cross(u, [0.3, 0.5, 0.8])
        b1 /= np.linalg.norm(b1)
        b2 = np.cross(u, b1)
        d = np.cos(phi)[:, None] * b1 + np.sin(phi)[:, None] * b2
        adjacent = [t for t in w.edge_triangles[e] if t >= 0 and tact[t]]
        along_normal = np.any(np.abs(d @ tn[adjacent].T) > 1 - 1e-9, axis=1)
        pts = m + eps * d
        keep = accessible(pts, c, gate_open, hopper) & ~along_normal
        if keep.any():
            result[e] = nearest_is(pts[keep], m, tris, 1e-6 * eps).any()
    return result


def fibonacci_sphere(n):
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    r = np.sqrt(1 - z * z)
    a = np.pi * (1 + 5 ** 0.5) * k
    return np.stack([r * np.cos(a), r * np.sin(a), z], axis=1)


DIRECTIONS = fibonacci_sphere(6000)


def brute_vertex_convex(w, c, gate_open, hopper=True, eps=1e-5):
    tact = w.active[w.wall_id]
    tris = coords(w, tact)
    used = np.zeros(w.n_vertices, dtype=bool)
    used[w.triangles[tact].ravel()] = True
    result = np.zeros(w.n_vertices, dtype=bool)
    for v in np.nonzero(used)[0]:
        pts = w.vertices[v] + eps * DIRECTIONS
        keep = accessible(pts, c, gate_open, hopper)
        if keep.any():
            result[v] = nearest_is(pts[keep], w.vertices[v], tris, 1e-6 * eps).any()
    return result


# ---------------------------------------------------------------- analytic expectations
def hopper_area(c):
    """Area of the hopper walls from trapezoid formulas (strips included)."""
    L0, W0, L1, W1, th = c["L0"], c["W0"], c["L1"], c["W1"], math.radians(c["theta"])
    if th == 0:
        return L0 * W0 - L1 * W1
    t, s = math.tan(th), 1 / math.sin(th)  # s: slant length per unit drop
    hx, hy = drops(c)
    hm, h = min(hx, hy), max(hx, hy)
    Lm, Wm = L0 - 2 * hm / t, W0 - 2 * hm / t
    upper = 2 * (W0 + Wm) / 2 * hm * s + 2 * (L0 + Lm) / 2 * hm * s
    d = h - hm
    if hx >= hy:   # x-walls keep sloping (width W1), y-walls become vertical strips
        lower = 2 * W1 * d * s + 2 * (Lm + L1) / 2 * d
    else:
        lower = 2 * L1 * d * s + 2 * (Wm + W1) / 2 * d
    return upper + lower


def expected_vertex_convex(w, c, gate_open, hopper=True):
    v = w.vertices
    top = np.isclose(v[:, 2], c["H"]) & np.isclose(np.abs(v[:, 0]), c["L0"] / 2) \
        & np.isclose(np.abs(v[:, 1]), c["W0"] / 2)
    if not hopper or not gate_open or c["theta"] == 0:
        return top
    corner = np.isclose(v[:, 2], -max(drops(c))) & np.isclose(np.abs(v[:, 0]), c["L1"] / 2) \
        & np.isclose(np.abs(v[:, 1]), c["W1"] / 2)
    return top | corner


def edge_classes(w, c):
    """Boolean masks over w.edges: top rim, orifice rim, kink between sloped and vertical hopper
    faces, coplanar pairs, container/hopper (or floor) junction."""
    v = w.vertices
    a, b = v[w.edges[:, 0]], v[w.edges[:, 1]]
    tn = own_normals(coords(w))
    two = w.edge_triangles[:, 1] >= 0
    n0 = tn[w.edge_triangles[:, 0]]
    n1 = tn[np.where(two, w.edge_triangles[:, 1], 0)]
    top = np.isclose(a[:, 2], c["H"]) & np.isclose(b[:, 2], c["H"])
    zo = -max(drops(c)) if c.get("hopper", True) else None
    on_rim = lambda p: (np.isclose(np.abs(p[:, 0]), c["L1"] / 2) & (np.abs(p[:, 1]) <= c["W1"] / 2
                        + 1e-12)) | (np.isclose(np.abs(p[:, 1]), c["W1"] / 2)
                                     & (np.abs(p[:, 0]) <= c["L1"] / 2 + 1e-12))
    axis_aligned = np.sum(np.isclose(a, b), axis=1) >= 2
    rim = (np.isclose(a[:, 2], zo) & np.isclose(b[:, 2], zo) & on_rim(a) & on_rim(b)
           & axis_aligned) if zo is not None else np.zeros(len(a), bool)
    vertical0, vertical1 = np.isclose(n0[:, 2], 0, atol=1e-12), np.isclose(n1[:, 2], 0, atol=1e-12)
    hop = w.names.index("hopper") if "hopper" in w.names else -1
    both_hopper = two & (w.wall_id[w.edge_triangles[:, 0]] == hop) & \
        (w.wall_id[np.where(two, w.edge_triangles[:, 1], 0)] == hop)
    kink = both_hopper & (vertical0 != vertical1) & np.isclose(a[:, 2], b[:, 2])
    coplanar = two & (np.einsum("ij,ij->i", n0, n1) > 1 - 1e-12)
    outline = lambda p: np.isclose(np.abs(p[:, 0]), c["L0"] / 2) | \
        np.isclose(np.abs(p[:, 1]), c["W0"] / 2)
    junction = np.isclose(a[:, 2], 0) & np.isclose(b[:, 2], 0) & outline(a) & outline(b) \
        & axis_aligned
    return dict(top=top, rim=rim, kink=kink, coplanar=coplanar, junction=junction)


# ---------------------------------------------------------------- generated walls
@pytest.mark.parametrize("c", CASES, ids=IDS)
def test_areas_match_analytic(c):
    w = build_walls(geometry(c))
    assert w.names == ["container", "hopper", "gate"]
    area = own_areas(coords(w))
    container = area[of_wall(w, "container")].sum()
    assert container == pytest.approx(2 * (c["L0"] + c["W0"]) * c["H"], rel=1e-12)
    assert area[of_wall(w, "hopper")].sum() == pytest.approx(hopper_area(c), rel=1e-12)
    assert area[of_wall(w, "gate")].sum() == pytest.approx(c["L1"] * c["W1"], rel=1e-12)
    # projected on the horizontal, the hopper is exactly the annulus between box and orifice
    hop = of_wall(w, "hopper")
    projected = (area[hop] * np.abs(own_normals(coords(w, hop))[:, 2])).sum()
    assert projected == pytest.approx(c["L0"] * c["W0"] - c["L1"] * c["W1"], rel=1e-12)
    assert w.area() == pytest.approx(area.sum(), rel=1e-14)
    assert np.allclose(w.triangle_areas(), area, rtol=1e-14, atol=0)


def test_flat_closed_floor_without_hopper():
    c = dict(PAPER, theta=0.0)
    w = build_walls(geometry(c, hopper=False))
    assert w.names == ["container"]
    v = coords(w)
    n = own_normals(v)
    floor = np.all(np.isclose(v[:, :, 2], 0.0), axis=1)
    assert np.allclose(n[floor], [0, 0, 1])
    assert own_areas(v[floor]).sum() == pytest.approx(c["L0"] * c["W0"], rel=1e-12)
    assert own_areas(v).sum() == pytest.approx(2 * (c["L0"] + c["W0"]) * c["H"]
                                               + c["L0"] * c["W0"], rel=1e-12)
    loops = boundary_loops(w.triangles)
    assert len(loops) == 1 and all(np.isclose(w.vertices[list(e), 2], c["H"]).all()
                                   for e in loops[0])
    assert np.array_equal(w.edge_convex, edge_classes(w, dict(c, hopper=False))["top"])
    assert np.array_equal(w.vertex_convex, expected_vertex_convex(w, c, True, hopper=False))
    assert np.array_equal(w.edge_convex, brute_edge_convex(w, c, True, hopper=False))
    assert np.array_equal(w.vertex_convex, brute_vertex_convex(w, c, True, hopper=False))
    with pytest.raises(ValueError, match="no orifice"):
        orifice_z(geometry(c, hopper=False))


@pytest.mark.parametrize("c", CASES, ids=IDS)
def test_normals_unit_inward_and_at_base_angle(c):
    w = build_walls(geometry(c))
    v = coords(w)
    n = own_normals(v)
    assert np.allclose(np.linalg.norm(w.normals, axis=1), 1, atol=1e-14)
    assert np.allclose(w.normals, n, atol=1e-12)
    centroid = v.mean(axis=1)

    box = of_wall(w, "container")
    axis = np.argmax(np.abs(n[box]), axis=1)
    assert np.allclose(np.abs(n[box]).max(axis=1), 1)
    assert np.all(n[box][np.arange(box.sum()), axis] * centroid[box][np.arange(box.sum()), axis]
                  < 0), "container normals must point towards the axis"

    assert np.allclose(n[of_wall(w, "gate")], [0, 0, 1])

    hop = of_wall(w, "hopper")
    th = math.radians(c["theta"])
    nh, ch = n[hop], centroid[hop]
    if th == 0:
        assert np.allclose(nh, [0, 0, 1])
        return
    sloped = nh[:, 2] > 1e-9
    assert np.allclose(nh[sloped, 2], math.cos(th), atol=1e-12)        # n . z = cos(theta)
    horiz = nh[sloped, :2]
    assert np.allclose(np.linalg.norm(horiz, axis=1), math.sin(th), atol=1e-12)
    assert np.all(np.einsum("ij,ij->i", horiz, ch[sloped, :2]) < 0), "not towards the axis"
    # every vertex of a sloped triangle lies on the plane through the container's bottom edge
    # at the base angle: z = -(L0/2 - |x|) tan(theta) on the x-walls (same for y)
    vs = v[hop][sloped]
    for k, half in ((0, c["L0"] / 2), (1, c["W0"] / 2)):
        on_side = np.abs(horiz[:, k]) > 1e-9
        depth = (half - np.abs(vs[on_side][:, :, k])) * math.tan(th)
        assert np.allclose(vs[on_side][:, :, 2], -depth, atol=1e-14)
    strips = ~sloped
    hx, hy = drops(c)
    if np.isclose(hx, hy):
        assert not strips.any()
    else:
        assert np.allclose(nh[strips, 2], 0, atol=1e-12)
        k = 1 if hx > hy else 0                        # the shorter pair becomes vertical
        half = (c["L1"], c["W1"])[k] / 2
        assert np.allclose(np.abs(v[hop][strips][:, :, k]), half)
        assert np.allclose(np.abs(nh[strips, k]), 1)
        assert np.all(nh[strips, k] * ch[strips, k] < 0)


@pytest.mark.parametrize("c", CASES, ids=IDS)
def test_orifice_is_exactly_L1_by_W1_at_the_analytic_depth(c):
    g = geometry(c, gate=False)
    w = build_walls(g)
    zo = -max(drops(c))
    assert orifice_z(g) == pytest.approx(zo, abs=1e-15)
    assert w.vertices[:, 2].min() == pytest.approx(zo, abs=1e-15)
    loops = boundary_loops(w.triangles)
    assert len(loops) == 2
    low = [lp for lp in loops if np.allclose(w.vertices[np.array(lp).ravel(), 2], zo)]
    assert len(low) == 1
    order = ordered_loop(low[0])
    p = w.vertices[order]
    assert len(order) == 4
    assert np.allclose(np.sort(np.abs(p[:, 0])), c["L1"] / 2)
    assert np.allclose(np.sort(np.abs(p[:, 1])), c["W1"] / 2)
    x, y = p[:, 0], p[:, 1]
    shoelace = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    assert shoelace == pytest.approx(c["L1"] * c["W1"], rel=1e-12)
    perimeter = np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1).sum()
    assert perimeter == pytest.approx(2 * (c["L1"] + c["W1"]), rel=1e-12)
    lo, hi = domain_bounds(g, below=0.02)
    assert np.allclose(lo, [-c["L0"] / 2, -c["W0"] / 2, zo - 0.02])
    assert np.allclose(hi, [c["L0"] / 2, c["W0"] / 2, c["H"]])
    assert np.allclose(domain_bounds(g)[0], w.vertices.min(0))
    assert np.allclose(domain_bounds(g)[1], w.vertices.max(0))


@pytest.mark.parametrize("c", CASES, ids=IDS)
def test_watertight_except_top_and_orifice(c):
    for gate in (False, True):
        w = build_walls(geometry(c, gate=gate))
        und, directed = edge_counts(w.triangles)
        assert set(und.values()) <= {1, 2}
        assert max(directed.values()) == 1, "a shared edge traversed twice the same way"
        loops = boundary_loops(w.triangles)
        assert len(loops) == (1 if gate else 2)
        top = [lp for lp in loops if np.allclose(w.vertices[np.array(lp).ravel(), 2], c["H"])]
        assert len(top) == 1
        length = sum(np.linalg.norm(w.vertices[a] - w.vertices[b]) for a, b in top[0])
        assert length == pytest.approx(2 * (c["L0"] + c["W0"]), rel=1e-12)
        # the package's topology arrays agree with this count
        assert sorted(und) == [tuple(e) for e in w.edges.tolist()]
        for e, (i, j) in enumerate(w.edges.tolist()):
            tris = sorted(t for t, tri in enumerate(w.triangles.tolist()) if i in tri and j in tri)
            assert list(w.edge_triangles[e][w.edge_triangles[e] >= 0]) == tris
        for t, tri in enumerate(w.triangles.tolist()):
            for k in range(3):
                pair = sorted((tri[k], tri[(k + 1) % 3]))
                assert w.edges[w.triangle_edges[t, k]].tolist() == pair


@pytest.mark.parametrize("c", CASES, ids=IDS)
def test_edge_convex_by_class(c):
    for gate_open in (True, False):
        w = build_walls(geometry(c, gate=not gate_open))
        cls = edge_classes(w, c)
        assert cls["top"].sum() == 4 and cls["rim"].sum() == 4
        assert cls["junction"].sum() == 4
        hx, hy = drops(c)
        assert cls["kink"].sum() == (0 if np.isclose(hx, hy) else 2)
        expected = cls["top"] | (cls["rim"] & gate_open) | cls["kink"]
        assert np.array_equal(w.edge_convex, expected)
        assert not w.edge_convex[cls["coplanar"]].any()
        assert not w.edge_convex[cls["junction"]].any()
        assert cls["coplanar"].sum() >= 4 + (2 if not gate_open else 3)


@pytest.mark.parametrize("c", CASES, ids=IDS)
def test_vertex_convex_exact_sets(c):
    for gate_open in (True, False):
        w = build_walls(geometry(c, gate=not gate_open))
        expected = expected_vertex_convex(w, c, gate_open)
        assert np.array_equal(w.vertex_convex, expected)
        corners = 8 if gate_open and c["theta"] > 0 else 4
        assert expected.sum() == corners


@pytest.mark.parametrize("c", CASES, ids=IDS)
def test_feature_flags_match_brute_force_nearest_point(c):
    for gate_open in (True, False):
        w = build_walls(geometry(c))
        if gate_open:
            w.set_active("gate", False)
        assert np.array_equal(w.edge_convex, brute_edge_convex(w, c, gate_open))
        assert np.array_equal(w.vertex_convex, brute_vertex_convex(w, c, gate_open))


@pytest.mark.parametrize("c", CASES, ids=IDS)
def test_set_active_gate_matches_a_build_without_gate(c):
    w = build_walls(geometry(c))
    ref = build_walls(geometry(c, gate=False))
    closed_edges, closed_vertices = w.edge_convex.copy(), w.vertex_convex.copy()
    w.set_active("gate", False)
    assert not w.active[w.names.index("gate")]
    assert np.array_equal(w.vertices, ref.vertices)      # the gate adds no vertex of its own
    assert np.array_equal(w.vertex_convex, ref.vertex_convex)
    key = lambda walls: {tuple(map(tuple, walls.vertices[e])): bool(f)
                         for e, f in zip(walls.edges, walls.edge_convex)}
    mine, theirs = key(w), key(ref)
    assert {k: mine[k] for k in theirs} == theirs
    gate_only = set(mine) - set(theirs)
    assert len(gate_only) == 1 and not any(mine[k] for k in gate_only)   # the gate's diagonal
    tact = w.active[w.wall_id]
    assert np.all(tact[w.edge_owner[w.edge_owner >= 0]])
    assert np.all(tact[w.vertex_owner[w.vertex_owner >= 0]])
    w.set_active("gate", True)
    assert np.array_equal(w.edge_convex, closed_edges)
    assert np.array_equal(w.vertex_convex, closed_vertices)
    with pytest.raises(KeyError, match="gaet"):
        w.set_active("gaet", False)


def test_owners_are_lowest_active_incident_triangle():
    w = build_walls(geometry(dict(PAPER, theta=30.0)))
    for e, ts in enumerate(w.edge_triangles):
        assert w.edge_owner[e] == min(t for t in ts if t >= 0)
    for v in range(w.n_vertices):
        assert w.vertex_owner[v] == min(t for t, tri in enumerate(w.triangles) if v in tri)


def test_concatenate_welds_within_tolerance_and_rejects_bad_orientation():
    quad_a = WallMesh("a", np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float),
                      np.array([[0, 1, 2], [0, 2, 3]]))
    jitter = 1e-12
    quad_b = WallMesh("b", np.array([[1, jitter, 0], [2, 0, 0], [2, 1, 0], [1, 1 - jitter, 0]],
                                    float), np.array([[0, 1, 2], [0, 2, 3]]))
    w = Walls.concatenate([quad_a, quad_b], weld_tol=1e-9)
    assert w.n_vertices == 6 and w.n_triangles == 4
    shared = [e for e, (i, j) in enumerate(w.edges)
              if np.allclose(w.vertices[[i, j], 0], 1.0)]
    assert len(shared) == 1 and np.all(w.edge_triangles[shared[0]] >= 0)
    assert not w.edge_convex[shared[0]]                     # coplanar across walls
    assert w.edge_convex.sum() == 6                          # the outline of the 2 x 1 sheet
    assert w.vertex_convex.sum() == 4                        # its corners
    flipped = WallMesh("b", quad_b.vertices, quad_b.triangles[:, ::-1])
    with pytest.raises(ValueError, match="inconsistently oriented"):
        Walls.concatenate([quad_a, flipped], weld_tol=1e-9)
    merged = Walls.concatenate([w, build_walls(geometry(dict(PAPER, theta=30.0)))])
    assert merged.names == ["a", "b", "container", "hopper", "gate"]


def test_ridge_and_valley_of_a_bent_sheet():
    # two faces meeting at the x axis; the second bent down (ridge) or up (valley) by 30 degrees
    for bend, convex in ((-1, True), (1, False)):
        s = math.sin(math.radians(30)) * bend
        v = np.array([[0, 0, 0], [0, 1, 0], [-1, 0, 0], [-1, 1, 0],
                      [math.cos(math.radians(30)), 0, s], [math.cos(math.radians(30)), 1, s]])
        tri = np.array([[0, 1, 3], [0, 3, 2], [0, 4, 5], [0, 5, 1]])
        w = Walls.concatenate([WallMesh("s", v, tri)])
        assert np.allclose(w.normals[:2], [0, 0, 1])
        e = [k for k, (i, j) in enumerate(w.edges)
             if np.allclose(w.vertices[[i, j], 0], 0) and np.allclose(w.vertices[[i, j], 2], 0)]
        assert len(e) == 1 and w.edge_convex[e[0]] == convex


# ---------------------------------------------------------------- STL
def write_stl(path, vectors, ascii):
    m = stl_mesh.Mesh(np.zeros(len(vectors), dtype=stl_mesh.Mesh.dtype))
    m.vectors[:] = vectors
    m.update_normals()
    m.save(str(path), mode=Mode.ASCII if ascii else Mode.BINARY)


def match_by_centroid(v_a, v_b):
    ca, cb = v_a.mean(axis=1), v_b.mean(axis=1)
    idx = np.argmin(np.linalg.norm(ca[:, None] - cb[None], axis=2), axis=1)
    assert np.allclose(ca, cb[idx], atol=1e-8)
    assert len(set(idx.tolist())) == len(idx)
    return idx


@pytest.mark.parametrize("ascii", [False, True], ids=["binary", "ascii"])
def test_stl_round_trip(tmp_path, ascii):
    w = build_walls(geometry(dict(PAPER, theta=45.0), gate=False))
    path = tmp_path / ("walls_ascii.stl" if ascii else "walls.stl")
    write_stl(path, coords(w) * 1e3, ascii)            # millimetres in the file
    u = load_stl(path, "user", scale=1e-3)
    assert u.names == ["user"] and u.n_triangles == w.n_triangles
    assert u.n_vertices == w.n_vertices                 # float32 corners welded back together
    assert own_areas(coords(u)).sum() == pytest.approx(own_areas(coords(w)).sum(), rel=1e-6)
    idx = match_by_centroid(coords(w), coords(u))
    assert np.allclose(u.normals[idx], w.normals, atol=1e-6)
    assert len(boundary_loops(u.triangles)) == 2
    assert u.edge_convex.sum() == w.edge_convex.sum() == 8
    assert u.vertex_convex.sum() == 8


def test_save_stl_writes_what_load_stl_reads(tmp_path):
    w = build_walls(geometry(dict(PAPER, theta=60.0)))
    for binary in (True, False):
        path = tmp_path / f"out_{binary}.stl"
        save_stl(w, path, binary=binary, names=["hopper", "gate"])
        u = load_stl(path, "hg")
        keep = of_wall(w, "hopper") | of_wall(w, "gate")
        assert u.area() == pytest.approx(own_areas(coords(w, keep)).sum(), rel=1e-6)
        idx = match_by_centroid(coords(w, keep), coords(u))
        assert np.allclose(u.normals[idx], w.normals[keep], atol=1e-6)


def cube(outward=True):
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = []
    for a, b, c, d in quads:            # these quads are wound with normals out of the cube
        tris += [(a, b, c), (a, c, d)]
    tris = np.array(tris)
    return corners[tris if outward else tris[:, ::-1]]


def test_stl_orientation_repair_and_flip(tmp_path):
    v = cube()
    v[[1, 4, 9]] = v[[1, 4, 9]][:, ::-1]               # three facets written the wrong way
    path = tmp_path / "cube.stl"
    write_stl(path, v, ascii=False)
    w = load_stl(path, "obstacle")
    out = w.vertices[w.triangles].mean(axis=1) - 0.5
    assert np.all(np.einsum("ij,ij->i", w.normals, out) > 0)   # majority: particles outside
    assert w.edge_convex.sum() == 12 and w.vertex_convex.sum() == 8   # a convex obstacle
    inside = load_stl(path, "vessel", flip=True)
    out = inside.vertices[inside.triangles].mean(axis=1) - 0.5
    assert np.all(np.einsum("ij,ij->i", inside.normals, out) < 0)
    assert not inside.edge_convex.any() and not inside.vertex_convex.any()
    # an open sheet with one flipped facet keeps the side most of its area has
    sheet = build_walls(geometry(dict(PAPER, theta=30.0), gate=False))
    sv = coords(sheet)
    sv[3] = sv[3][::-1]
    path = tmp_path / "sheet.stl"
    write_stl(path, sv, ascii=True)
    s = load_stl(path, "sheet")
    idx = match_by_centroid(coords(sheet), coords(s))
    assert np.allclose(s.normals[idx], sheet.normals, atol=1e-6)


@pytest.mark.parametrize("kind", ["random", "text", "empty", "no_facets", "missing",
                                  "non_manifold"])
def test_bad_stl_raises_value_error_naming_the_file(tmp_path, kind):
    path = tmp_path / f"bad_{kind}.stl"
    if kind == "random":
        path.write_bytes(np.random.default_rng(1).bytes(300))
    elif kind == "text":
        path.write_text("this is not an STL file\njust words\n")
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "no_facets":
        path.write_text("solid nothing\nendsolid nothing\n")
    elif kind == "non_manifold":
        fin = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[1, 0, 0], [0, 0, 0], [0, -1, 0]],
                        [[0, 0, 0], [1, 0, 0], [0, 0, 1]]], float)
        write_stl(path, fin, ascii=False)
    with pytest.raises(ValueError) as exc:
        load_stl(path, "user")
    message = str(exc.value)
    assert path.name in message and "\n" not in message


def test_vertex_cone_margin_two_algorithms_agree():
    # the vectorised candidate search (valence <= 24) and Wolfe's nearest point (above) must give
    # the same margin max_d min_i(-d . e_i) on random direction sets, flat and one-sided ones too
    from polysq_cli.state.walls import _max_margin, _max_margin_one

    rng = np.random.default_rng(0)
    for trial in range(600):
        e = rng.normal(size=(int(rng.integers(2, 13)), 3))
        if trial % 3 == 1:
            e[:, 2] = -np.abs(e[:, 2]) - rng.uniform(0, 1)
        elif trial % 3 == 2:
            e[:, 2] = 0.0
        e /= np.linalg.norm(e, axis=1, keepdims=True)
        m_enum = max(float(_max_margin(e[None])[0][0]), 0.0)
        m_wolfe, d = _max_margin_one(e)
        assert m_wolfe == pytest.approx(m_enum, abs=1e-9)
        if m_wolfe > 0:
            assert np.min(-e @ d) == pytest.approx(m_wolfe, abs=1e-9)


@pytest.mark.parametrize("height, convex", [(0.0, False), (0.3, True), (-0.3, False)])
def test_high_valence_fan_centre(height, convex):
    # a disc fanned round its centre (valence 40): flat -> not convex; a cone whose apex points
    # into the particle side (+z) -> convex; the apex of a funnel -> concave
    k = 40
    a = 2 * np.pi * np.arange(k) / k
    v = np.vstack([[0, 0, height], np.stack([np.cos(a), np.sin(a), np.zeros(k)], axis=1)])
    tri = np.array([[0, 1 + i, 1 + (i + 1) % k] for i in range(k)])
    w = Walls.concatenate([WallMesh("fan", v, tri)])
    assert np.all(w.normals[:, 2] > 0)
    centre = int(np.argmin(np.linalg.norm(w.vertices - [0, 0, height], axis=1)))
    assert w.vertex_convex[centre] == convex
    assert w.vertex_convex.sum() == k + convex    # the rim vertices are free corners too
