"""Particle - triangle-mesh contact (kernels/geom_mesh.py) against independent references.

References: the analytic plane (geom_wall.plane_contact) for flat floors; closed forms for
spheres at edges and vertices; poses built from the KKT conditions of the minimum translational
distance (a body placed so that its support point in -n lies at depth delta below the feature
along n: the exact answer is then delta and n); and brute force (tests/reference/mesh_ref.py:
dense surface sampling with zoom refinement, no closed-form support point, no solver under test).
"""

import math
import zlib

import numba
import numpy as np
import pytest

from polysq_cli.config.schema import Container, Gate, Geometry, Hopper
from polysq_cli.geometry.mesh import build_walls, orifice_z
from polysq_cli.kernels.constants import ELLIPSOID
from polysq_cli.kernels.geom_mesh import (EDGE, FACE, VERTEX, N_FACE_VALUES, N_SLOTS,
                                          N_SLOT_VALUES, geom_mesh, mesh_candidates,
                                          mesh_contacts, mesh_regions, vertex_edge_csr)
from polysq_cli.kernels.geom_wall import plane_contact
from polysq_cli.shapes import Shape
from polysq_cli.state.shapes import Shapes
from polysq_cli.state.walls import WallMesh, Walls
from tests.reference.contact_ref import support_local
from tests.reference.mesh_ref import (SampledBody, edge_ref, face_ref, gauge_edge_overlap,
                                      vertex_ref)

D = 0.005
SHAPES = {
    "sphere": Shape.preset("sphere", d_eq=D),
    "ellipsoid": Shape.preset("ellipsoid", d_eq=D),
    "cube": Shape.preset("cube", d_eq=D),  # n1 = n2 = 6
    "pebble": Shape.preset("pebble", d_eq=D),
}


def make_rng(*key):
    return np.random.default_rng(zlib.crc32(repr(key).encode()))


def random_rotation(rng):
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def support_point(shape, R, u):
    """World offset from the origin of the support point in the world direction u (NumPy closed
    form of tests/reference/contact_ref.py)."""
    return R @ support_local((R.T @ u)[None], shape.semi_axes, shape.n1, shape.n2)[0]


def place(shape, R, P, n, depth):
    """Origin putting the support point in direction -n at P - depth n (KKT pose)."""
    return np.asarray(P, float) - depth * np.asarray(n, float) - support_point(shape, R, -n)


def contacts(walls, shape_list, origins, rots, **kw):
    table = Shapes.from_shapes(shape_list)
    origins = np.asarray(origins, float).reshape(-1, 3)
    ids = np.arange(len(shape_list)) if len(shape_list) == len(origins) else \
        np.zeros(len(origins), np.int64)
    return mesh_contacts(walls, table, origins, np.asarray(rots, float).reshape(-1, 9), ids,
                         **kw)


def one(walls, shape, O, R, **kw):
    return contacts(walls, [shape], [O], [R], **kw)


def angle_deg(a, b):
    return math.degrees(math.acos(min(1.0, max(-1.0, float(np.dot(a, b))))))


# ---------------------------------------------------------------------------- meshes
def quad_tris(p, outward):
    """Two triangles of the planar quad p (4, 3), wound so the normal is along ``outward``."""
    p = np.asarray(p, float)
    tris = np.array([[p[0], p[1], p[2]], [p[0], p[2], p[3]]])
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]).sum(axis=0)
    return tris if n @ outward > 0 else tris[:, ::-1]


def soup(name, tris, active=True):
    t = np.asarray(tris, float).reshape(-1, 3)
    return WallMesh(name, t, np.arange(len(t)).reshape(-1, 3), active=active)


def floor(n, half=0.012):
    """Square floor z = 0 of n x n quads (two triangles each, diagonals alternating so interior
    vertices have 4 or 8 triangles)."""
    g = np.linspace(-half, half, n + 1)
    tris = []
    for i in range(n):
        for j in range(n):
            p = [(g[i], g[j], 0), (g[i + 1], g[j], 0), (g[i + 1], g[j + 1], 0), (g[i], g[j + 1], 0)]
            if (i + j) % 2:
                p = p[1:] + p[:1]
            tris.append(quad_tris(p, (0, 0, 1)))
    return Walls.concatenate([soup("floor", np.concatenate(tris))])


A_BOX, B_BOX, H_BOX = 0.006, 0.008, 0.006


def pedestal():
    """Open-bottom box |x| <= a, |y| <= b, -h <= z <= 0 seen from outside: top and four sides,
    normals outward. Top rim and vertical edges are convex ridges, top corners convex vertices."""
    a, b, h = A_BOX, B_BOX, H_BOX
    tris = [quad_tris([(-a, -b, 0), (a, -b, 0), (a, b, 0), (-a, b, 0)], (0, 0, 1))]
    for sx, sy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        if sx:
            p = [(sx * a, -b, 0), (sx * a, b, 0), (sx * a, b, -h), (sx * a, -b, -h)]
        else:
            p = [(-a, sy * b, 0), (a, sy * b, 0), (a, sy * b, -h), (-a, sy * b, -h)]
        tris.append(quad_tris(p, (sx, sy, 0)))
    return Walls.concatenate([soup("pedestal", np.concatenate(tris))])


def hopper(gate=False):
    g = Geometry(container=Container(length=0.075, width=0.075, height=0.1),
                 hopper=Hopper(base_angle_deg=30.0, orifice_length=0.025, orifice_width=0.025),
                 gate=Gate(enabled=gate))
    return g, build_walls(g)


def vertex_id(w, p):
    d = np.linalg.norm(w.vertices - np.asarray(p, float), axis=1)
    assert d.min() < 1e-12
    return int(np.argmin(d))


def edge_id(w, p, q):
    a, b = sorted((vertex_id(w, p), vertex_id(w, q)))
    return int(np.nonzero((w.edges[:, 0] == a) & (w.edges[:, 1] == b))[0][0])


def edge_frame(w, e):
    """(E, n_A, t_A, Phi) of a convex edge as the kernel parametrises its arc, computed here
    from the raw triangles: t_A points in face A's plane away from A across the edge."""
    a_tri = int(w.edge_owner[e])
    va, vb = w.vertices[w.edges[e]]
    third = w.vertices[[v for v in w.triangles[a_tri] if v not in w.edges[e]][0]]
    n_a = w.normals[a_tri]
    u = unit(vb - va)
    t_a = -unit((third - va) - ((third - va) @ u) * u)
    others = [t for t in w.edge_triangles[e] if t >= 0 and t != a_tri and
              w.active[w.wall_id[t]]]
    phi = math.pi if not others else math.atan2(w.normals[others[0]] @ t_a,
                                                w.normals[others[0]] @ n_a)
    return va, n_a, t_a, phi


# ---------------------------------------------------------------------------- flat floors
FLOORS = {"2 triangles": floor(1), "fine": floor(8)}


@pytest.mark.parametrize("floor_name", list(FLOORS))
@pytest.mark.parametrize("shape_name", ["sphere", "cube", "pebble"])
def test_floor_gives_one_contact_equal_to_the_analytic_plane(floor_name, shape_name):
    """Random poses plus poses whose deepest point lies exactly over a diagonal, an edge between
    quads and shared vertices (4 and 8 triangles): one FACE contact, same overlap, normal and
    point as the infinite plane z = 0."""
    w = FLOORS[floor_name]
    shape = SHAPES[shape_name]
    rng = make_rng("floor", floor_name, shape_name)
    step = 0.024 / (1 if floor_name == "2 triangles" else 8)
    targets = [(0.0, 0.0), (0.5 * step, 0.5 * step) if floor_name == "fine" else (0.003, 0.003),
               (0.0, 0.5 * step) if floor_name == "fine" else (-0.004, -0.004),
               (step, 0.0) if floor_name == "fine" else (0.0015, 0.0015),
               (step, step) if floor_name == "fine" else (0.0, 0.0)]
    targets += [tuple(rng.uniform(-0.007, 0.007, 2)) for _ in range(40)]
    origins, rots = [], []
    for x, y in targets:
        R = np.eye(3) if len(origins) < 2 else random_rotation(rng)
        off = support_point(shape, R, np.array([0.0, 0.0, -1.0]))
        depth = rng.uniform(0.001, 0.02) * D
        origins.append(np.array([x - off[0], y - off[1], -depth - off[2]]))
        rots.append(R)
    out = contacts(w, [shape], origins, rots)
    assert out["n_failed"] == 0
    assert np.array_equal(out["particle"], np.arange(len(origins)))
    assert np.all(out["kind"] == FACE)
    table = Shapes.from_shapes([shape])
    for k, (O, R) in enumerate(zip(origins, rots)):
        ov, x, y, z = plane_contact(tuple(O), tuple(R.ravel()), tuple(table.semi_axes[0]),
                                    shape.n1, shape.n2, shape_name == "sphere", 0.0, 0.0, 0.0,
                                    0.0, 0.0, 1.0)
        assert out["overlap"][k] == pytest.approx(ov, rel=1e-12, abs=1e-18)
        assert np.array_equal(out["normal"][k], [0.0, 0.0, 1.0])
        assert np.allclose(out["point"][k], [x, y, z], rtol=0, atol=1e-15)
        assert w.triangle_active()[out["feature"][k]]


@pytest.mark.parametrize("shape_name", ["cube", "pebble"])
def test_noisy_flat_floor_still_gives_one_contact(shape_name):
    """Interior vertices moved by up to 3 nm (neighbouring normals differ by ~1e-6 rad, like a
    float32 STL): near a flat face a cube's support point moves like angle^(1/5), i.e. by tens of
    micrometres, yet each flat region shares one foot, so every pose over vertices, diagonals
    and edges (and 10 nm off them) still gives exactly one contact."""
    base = floor(8)
    rng = make_rng("noisy", shape_name)
    v = base.vertices.copy()
    inner = (np.abs(v[:, 0]) < 0.0119) & (np.abs(v[:, 1]) < 0.0119)
    v[inner, 2] += rng.uniform(-3e-9, 3e-9, inner.sum())
    w = Walls.concatenate([WallMesh("floor", v, base.triangles)])
    assert not np.any(w.edge_convex[w.edge_triangles[:, 1] >= 0])
    shape = SHAPES[shape_name]
    step = 0.003
    targets = [(i * step, j * step) for i in range(-2, 3) for j in range(-2, 3)]
    targets += [((i + 0.5) * step, (j + 0.5) * step) for i in range(-2, 2) for j in range(-2, 2)]
    targets += [(i * step, (j + 0.5) * step) for i in range(-2, 3) for j in range(-2, 2)]
    origins, rots = [], []
    for x, y in targets:
        for R in (np.eye(3), random_rotation(rng)):
            off = support_point(shape, R, np.array([0.0, 0.0, -1.0]))
            for d in (np.zeros(2), rng.normal(size=2) * 1e-8):
                origins.append(np.array([x + d[0] - off[0], y + d[1] - off[1], -1e-5 - off[2]]))
                rots.append(R)
    out = contacts(w, [shape], origins, rots)
    assert np.array_equal(out["particle"], np.arange(len(origins)))
    assert np.all(out["kind"] == FACE)
    assert np.allclose(out["overlap"], 1e-5, rtol=0, atol=1e-7)


# ---------------------------------------------------------------------------- spheres: closed forms
def test_sphere_at_the_orifice_rim_gets_one_edge_contact():
    """Gate disabled: the rim is a free edge. Overlap r - dist(centre, edge), normal along
    centre minus closest point, point = closest point; also from below the sheet."""
    g, w = hopper(gate=False)
    zo = orifice_z(g)
    p, q = (0.0125, -0.0125, zo), (0.0125, 0.0125, zo)
    e = edge_id(w, p, q)
    assert w.edge_convex[e]
    E, n_a, t_a, _ = edge_frame(w, e)
    r = SHAPES["sphere"].rx_plus
    for phi in (0.3, 1.0, math.pi / 2, 2.3, 2.9):
        u = math.cos(phi) * n_a + math.sin(phi) * t_a
        foot = np.array([0.0125, 0.002, zo])
        C = foot + 0.97 * r * u
        out = one(w, SHAPES["sphere"], C, np.eye(3))
        assert list(out["kind"]) == [EDGE] and out["feature"][0] == e
        dist = np.linalg.norm(np.cross(C - np.array(p), unit(np.subtract(q, p))))
        assert out["overlap"][0] == pytest.approx(r - dist, rel=1e-12)
        assert np.allclose(out["normal"][0], u, atol=1e-12)
        assert np.allclose(out["point"][0], foot, atol=1e-15)


def test_sphere_at_an_orifice_corner_gets_one_vertex_contact():
    """The orifice corner of a sloped hopper with the gate open is reachable from below the
    sheets (walls.py); and the top corner of the pedestal from outside."""
    g, w = hopper(gate=False)
    zo = orifice_z(g)
    cases = [(w, (0.0125, 0.0125, zo), unit([0.3, 0.3, -1.5])),
             (w, (-0.0125, 0.0125, zo), unit([-0.2, 0.35, -1.5]))]
    box = pedestal()
    cases += [(box, (A_BOX, B_BOX, 0.0), unit([1.0, 1.0, 1.0])),
              (box, (-A_BOX, B_BOX, 0.0), unit([-0.4, 1.0, 0.7]))]
    r = SHAPES["sphere"].rx_plus
    for walls, corner, u in cases:
        v = vertex_id(walls, corner)
        assert walls.vertex_convex[v]
        C = np.array(corner) + 0.98 * r * u
        out = one(walls, SHAPES["sphere"], C, np.eye(3))
        assert list(out["kind"]) == [VERTEX] and out["feature"][0] == v
        assert out["overlap"][0] == pytest.approx(0.02 * r, rel=1e-9)
        assert np.allclose(out["normal"][0], u, atol=1e-12)
        assert np.array_equal(out["point"][0], walls.vertices[v])


def test_sphere_under_the_sheet_touches_the_back_of_the_face():
    """Below the open orifice, next to the rim: the nearest point of the hopper wall is inside
    the face, so the contact is that face's back, normal -n."""
    g, w = hopper(gate=False)
    zo = orifice_z(g)
    e = edge_id(w, (0.0125, -0.0125, zo), (0.0125, 0.0125, zo))
    E, n_a, t_a, _ = edge_frame(w, e)
    r = SHAPES["sphere"].rx_plus
    F = np.array([0.0125, 0.001, zo]) - 0.2 * r * t_a  # on the face, 0.2 r up the slope
    C = F - 0.9 * r * n_a
    out = one(w, SHAPES["sphere"], C, np.eye(3))
    assert list(out["kind"]) == [FACE]
    assert out["overlap"][0] == pytest.approx(0.1 * r, rel=1e-9)
    assert np.allclose(out["normal"][0], -n_a, atol=1e-12)


# ---------------------------------------------------------------------------- fast = general path
def feature_poses(walls, shape, rng, n_each):
    """KKT poses at random faces (top), ridge edges and top corners of the pedestal, and at the
    hopper's orifice rim: (origins, rotations, expected kind, expected feature, depth, normal,
    point)."""
    poses = []
    top = [t for t in range(len(walls.triangles)) if walls.normals[t, 2] > 0.5]
    for _ in range(n_each):
        R = random_rotation(rng)
        depth = rng.uniform(0.002, 0.02) * D
        Q = np.array([rng.uniform(-0.5, 0.5) * A_BOX, rng.uniform(-0.5, 0.5) * B_BOX, 0.0])
        n = np.array([0.0, 0.0, 1.0])
        t = [t for t in top if _in_triangle(walls, t, Q)][0]
        poses.append((place(shape, R, Q, n, depth), R, FACE, t, depth, n,
                      Q - depth * n))
    for _ in range(n_each):
        R = random_rotation(rng)
        depth = rng.uniform(0.002, 0.02) * D
        which = rng.integers(2)
        if which == 0:  # top / +x side ridge
            e = edge_id(walls, (A_BOX, -B_BOX, 0), (A_BOX, B_BOX, 0))
            P = np.array([A_BOX, rng.uniform(-0.4, 0.4) * B_BOX, 0.0])
        else:  # vertical ridge at (a, b)
            e = edge_id(walls, (A_BOX, B_BOX, 0), (A_BOX, B_BOX, -H_BOX))
            P = np.array([A_BOX, B_BOX, -rng.uniform(0.3, 0.7) * H_BOX])
        E, n_a, t_a, phi_end = edge_frame(walls, e)
        phi = rng.uniform(0.15, 0.85) * phi_end
        n = math.cos(phi) * n_a + math.sin(phi) * t_a
        poses.append((place(shape, R, P, n, depth), R, EDGE, e, depth, n, P))
    for _ in range(n_each):
        R = random_rotation(rng)
        depth = rng.uniform(0.002, 0.02) * D
        V = np.array([A_BOX, B_BOX, 0.0])
        v = vertex_id(walls, V)
        n = unit(rng.uniform(0.35, 1.0, 3))
        poses.append((place(shape, R, V, n, depth), R, VERTEX, v, depth, n, V))
    return poses


def _in_triangle(w, t, Q):
    a, b, c = w.vertices[w.triangles[t]]
    n = w.normals[t]
    return all(np.cross(p1 - p0, n) @ (Q - p0) <= 0 for p0, p1 in ((a, b), (b, c), (c, a)))


def test_sphere_closed_forms_agree_with_the_general_path():
    """The same sphere as class SPHERE (closed forms) and as class ELLIPSOID (support points,
    1-D arc solve, vertex Newton): same contacts to 1e-9."""
    walls = pedestal()
    rng = make_rng("sphere-fast")
    sphere = SHAPES["sphere"]
    poses = feature_poses(walls, sphere, rng, 12)
    origins = [p[0] for p in poses]
    rots = [p[1] for p in poses]
    table = Shapes.from_shapes([sphere])
    fast = mesh_contacts(walls, table, origins, np.reshape(rots, (-1, 9)),
                         np.zeros(len(poses), np.int64))
    table.shape_class[:] = ELLIPSOID
    general = mesh_contacts(walls, table, origins, np.reshape(rots, (-1, 9)),
                            np.zeros(len(poses), np.int64))
    assert fast["n_failed"] == 0 and general["n_failed"] == 0
    for key in ("particle", "kind", "feature", "triangle"):
        assert np.array_equal(fast[key], general[key])
    assert np.array_equal(fast["particle"], np.arange(len(poses)))
    assert np.allclose(fast["overlap"], general["overlap"], rtol=1e-9, atol=0)
    assert np.allclose(fast["normal"], general["normal"], rtol=0, atol=1e-9)
    assert np.allclose(fast["point"], general["point"], rtol=0, atol=1e-9 * D)
    expected = np.array([p[2] for p in poses])
    assert np.array_equal(fast["kind"], expected)


# ---------------------------------------------------------------------------- brute force
@pytest.mark.parametrize("shape_name", ["ellipsoid", "cube", "pebble"])
def test_random_poses_against_brute_force(shape_name):
    """Faces, ridge edges and corners of the pedestal, random orientations, overlaps 0.2-2 % of
    d_eq: exactly the expected feature; overlap, normal and point equal to the KKT pose; and
    overlap and normal as dense surface sampling gives them (asked: 2 % and 2 degrees; they
    agree to ~1e-11 and ~5e-4 degrees, asserted: 1e-4 and 0.1 degree)."""
    walls = pedestal()
    shape = SHAPES[shape_name]
    rng = make_rng("brute", shape_name)
    poses = feature_poses(walls, shape, rng, 4)
    out = contacts(walls, [shape], [p[0] for p in poses], [p[1] for p in poses])
    assert out["n_failed"] == 0
    assert np.array_equal(out["particle"], np.arange(len(poses)))
    for k, (O, R, kind, feature, depth, n, point) in enumerate(poses):
        assert out["kind"][k] == kind and out["feature"][k] == feature
        assert out["overlap"][k] == pytest.approx(depth, rel=1e-7)
        assert angle_deg(out["normal"][k], n) < 1e-5
        assert np.allclose(out["point"][k], point, atol=1e-9 * D)
        body = SampledBody(O, R, shape.semi_axes, shape.n1, shape.n2)
        if kind == FACE:
            ov, _ = face_ref(body, walls.vertices[walls.triangles[feature]], walls.normals[feature])
            nrm = walls.normals[feature]
        elif kind == EDGE:
            E, n_a, t_a, phi_end = edge_frame(walls, feature)
            ov, nrm, _ = edge_ref(body, E, n_a, t_a, phi_end)
        else:
            ov, nrm, _ = vertex_ref(body, walls.vertices[feature])
        assert out["overlap"][k] == pytest.approx(ov, rel=1e-4)
        assert angle_deg(out["normal"][k], nrm) < 0.1


# ---------------------------------------------------------------------------- rolling over a ridge
@pytest.mark.parametrize("shape_name", ["sphere", "cube", "pebble"])
def test_rolling_over_a_convex_edge_is_continuous(shape_name):
    """The particle is turned rigidly about the top / +x ridge of the pedestal through 200
    positions, from resting on the top face to resting on the side face. Rotating the body about
    the edge line by d alpha turns f(phi) into f(phi - d alpha) on the fixed arc, so on the edge
    the overlap is constant and the normal turns by d alpha; on a face the normal is fixed and
    the overlap changes by at most |f'| d alpha <= dist(deepest point, edge line) d alpha. A
    face / edge hand-over that disagreed would break these bounds by a finite jump."""
    walls = pedestal()
    shape = SHAPES[shape_name]
    e = edge_id(walls, (A_BOX, -B_BOX, 0), (A_BOX, B_BOX, 0))
    E, n_a, t_a, phi_end = edge_frame(walls, e)
    R0 = random_rotation(make_rng("roll", shape_name))
    P = np.array([A_BOX, 0.0, 0.0])
    depth = 0.01 * D
    n_mid = math.cos(phi_end / 2) * n_a + math.sin(phi_end / 2) * t_a
    O_mid = place(shape, R0, P, n_mid, depth)
    alphas = np.linspace(-phi_end / 2 - 0.25, phi_end / 2 + 0.25, 200)
    origins, rots = [], []
    for a in alphas:
        Ra = rot_y(a)  # the edge runs along y
        origins.append(P + Ra @ (O_mid - P))
        rots.append(Ra @ R0)
    out = contacts(walls, [shape], origins, rots)
    assert out["n_failed"] == 0
    assert np.array_equal(out["particle"], np.arange(200)), "exactly one contact per position"
    kinds = out["kind"]
    assert kinds[0] == FACE and kinds[-1] == FACE and np.any(kinds == EDGE)
    assert walls.normals[out["feature"][0], 2] > 0.99
    assert walls.normals[out["feature"][-1], 0] > 0.99
    edge_rows = kinds == EDGE
    assert np.all(out["feature"][edge_rows] == e)
    assert np.allclose(out["overlap"][edge_rows], depth, rtol=1e-9)
    da = alphas[1] - alphas[0]
    turn = np.array([angle_deg(a, b) for a, b in zip(out["normal"][:-1], out["normal"][1:])])
    assert np.all(np.radians(turn) <= da * (1 + 1e-6) + 1e-9)
    u = unit(walls.vertices[walls.edges[e, 1]] - walls.vertices[walls.edges[e, 0]])
    deep = np.where(edge_rows[:, None], out["point"] - out["overlap"][:, None] * out["normal"],
                    out["point"]) - E
    lever = np.linalg.norm(deep - (deep @ u)[:, None] * u, axis=1)
    jump = np.abs(np.diff(out["overlap"]))
    assert np.all(jump <= 1.05 * da * np.maximum(lever[:-1], lever[1:]) + 1e-12 * D)


def test_hand_over_from_face_to_edge_is_exact_where_the_gauge_measure_jumps():
    """Cube, overlap 3 % of d_eq, the top face's deepest point right at the ridge: just inside
    it is a FACE contact, just beyond an EDGE contact with the same overlap and normal. The
    gauge measure of the original design (P = argmin of g on the segment, normal -grad g(P),
    overlap along grad g; brute force) would turn the normal by degrees there."""
    walls = pedestal()
    shape = SHAPES["cube"]
    e = edge_id(walls, (A_BOX, -B_BOX, 0), (A_BOX, B_BOX, 0))
    depth = 0.03 * D
    z = np.array([0.0, 0.0, 1.0])
    gauge_turn = []
    for i in range(6):
        R = random_rotation(make_rng("hand-over", i))
        kinds = []
        for dx in (-1e-11, 1e-11):
            O = place(shape, R, np.array([A_BOX + dx, 0.0, 0.0]), z, depth)
            out = one(walls, shape, O, R)
            assert len(out["kind"]) == 1
            assert out["overlap"][0] == pytest.approx(depth, rel=1e-6)
            assert angle_deg(out["normal"][0], z) < 1e-4
            kinds.append(out["kind"][0])
        assert kinds == [FACE, EDGE]
        body = SampledBody(O, R, shape.semi_axes, shape.n1, shape.n2)
        gov, gn, _ = gauge_edge_overlap(body, walls.vertices[walls.edges[e, 0]],
                                        walls.vertices[walls.edges[e, 1]])
        gauge_turn.append(angle_deg(gn, z))
    assert max(gauge_turn) > 1.0


# ---------------------------------------------------------------------------- valleys, gate, misses
def test_concave_valley_between_container_and_hopper_gives_two_faces():
    g, w = hopper(gate=True)
    theta = math.radians(30.0)
    n_wall = np.array([-1.0, 0.0, 0.0])
    n_hop = np.array([-math.sin(theta), 0.0, math.cos(theta)])
    J = np.array([0.0375, 0.003, 0.0])  # on the junction edge
    for shape_name in ("sphere", "cube", "pebble"):
        shape = SHAPES[shape_name]
        r = shape.bounding_radius
        R = random_rotation(make_rng("valley", shape_name))
        # Place the particle in the valley: move it off both planes until each overlap is ~1 %.
        O = J + 2 * r * unit(n_wall + n_hop)
        for _ in range(60):
            hw = (J - O - support_point(shape, R, -n_wall)) @ n_wall
            hh = (J - O - support_point(shape, R, -n_hop)) @ n_hop
            A = np.array([n_wall, n_hop])
            O = O + np.linalg.lstsq(A, [hw - 0.01 * D, hh - 0.01 * D], rcond=None)[0]
        out = one(w, shape, O, R)
        assert list(out["kind"]) == [FACE, FACE]
        walls_hit = sorted(w.names[w.wall_id[t]] for t in out["feature"])
        assert walls_hit == ["container", "hopper"]
        assert np.allclose(out["overlap"], 0.01 * D, rtol=1e-9)


def test_nothing_when_clear_and_nothing_from_an_inactive_gate():
    g, w = hopper(gate=True)
    zo = orifice_z(g)
    sphere = SHAPES["sphere"]
    r = sphere.rx_plus
    on_gate = np.array([0.001, -0.002, zo + 0.99 * r])
    out = one(w, sphere, on_gate, np.eye(3))
    assert list(out["kind"]) == [FACE] and w.names[w.wall_id[out["feature"][0]]] == "gate"
    assert out["overlap"][0] == pytest.approx(0.01 * r, rel=1e-9)
    w.set_active("gate", False)
    assert len(one(w, sphere, on_gate, np.eye(3))["kind"]) == 0
    assert len(one(w, SHAPES["cube"], on_gate, random_rotation(make_rng("gate")))["kind"]) == 0
    for shape_name in ("sphere", "cube", "pebble"):
        out = one(floor(8), SHAPES[shape_name], (0.001, 0.002, 1.02 * D / 2 + 0.001),
                  random_rotation(make_rng("clear", shape_name)))
        assert len(out["kind"]) == 0
    out = one(pedestal(), SHAPES["pebble"], (A_BOX + 0.004, B_BOX + 0.004, 0.004), np.eye(3))
    assert len(out["kind"]) == 0


# ---------------------------------------------------------------------------- plumbing
def test_candidates_match_brute_force_distances():
    walls = floor(8)
    rng = make_rng("cand")
    origins = rng.uniform([-0.015, -0.015, -0.004], [0.015, 0.015, 0.004], (50, 3))
    r_bound = np.array([0.0031])
    active = rng.random(50) > 0.2
    start = np.empty(51, np.int64)
    tri = np.empty(4000, np.int64)
    total = mesh_candidates(origins, np.zeros(50, np.int64), r_bound, active, 0.0005,
                            walls.vertices, walls.triangles, walls.normals,
                            walls.triangle_active(), start, tri)
    pts = walls.vertices[walls.triangles]
    for k in range(50):
        # Point-triangle distance by dense barycentric sampling (independent of Ericson's test).
        s = np.linspace(0, 1, 60)
        u, v = [x.ravel() for x in np.meshgrid(s, s)]
        keep = u + v <= 1
        bary = np.stack([1 - u[keep] - v[keep], u[keep], v[keep]], 1)
        d = np.linalg.norm(np.einsum("sk,tkd->tsd", bary, pts) - origins[k], axis=2).min(axis=1)
        got = set(tri[start[k]:start[k + 1]])
        if not active[k]:
            assert not got
            continue
        # Sampling overestimates a distance by less than the grid step (~50 um here).
        assert {t for t in range(len(pts)) if d[t] < 0.0036} <= got
        assert got <= {t for t in range(len(pts)) if d[t] < 0.0036 + 1e-4}
    assert total == start[-1]


def test_overflow_is_reported_and_the_wrapper_retries():
    walls = floor(8)
    shape = SHAPES["cube"]
    rng = make_rng("overflow")
    origins, rots = [], []
    for _ in range(30):
        R = random_rotation(rng)
        off = support_point(shape, R, np.array([0.0, 0.0, -1.0]))
        origins.append(np.array([*rng.uniform(-0.008, 0.008, 2), 0.0]) - off - [0, 0, 1e-5])
        rots.append(R)
    full = contacts(walls, [shape], origins, rots)
    tight = contacts(walls, [shape], origins, rots, capacity_hint=1)
    for key in ("particle", "kind", "feature", "overlap", "normal", "point"):
        assert np.array_equal(full[key], tight[key])
    assert len(full["kind"]) == 30
    # The kernel itself: returns the required count and fills the outputs with the first rows.
    table = Shapes.from_shapes([shape])
    n = len(origins)
    origins = np.array(origins)
    ids = np.zeros(n, np.int64)
    start = np.empty(n + 1, np.int64)
    tri = np.empty(10000, np.int64)
    m = mesh_candidates(origins, ids, table.r_bound, np.ones(n, bool), 0.0, walls.vertices,
                        walls.triangles, walls.normals, walls.triangle_active(), start, tri)
    vs, ve = vertex_edge_csr(walls.edges, len(walls.vertices))
    region = np.empty(len(walls.triangles), np.int64)
    assert mesh_regions(walls.edge_triangles, walls.triangle_active(), walls.normals,
                        walls.edge_convex, math.cos(walls.angle_tol), region) == 1
    outs = [np.full(5, -7, np.int64) for _ in range(4)] + [np.full(5, -7.0),
                                                           np.full((5, 3), -7.0),
                                                           np.full((5, 3), -7.0)]
    count = geom_mesh(start, tri[:m], origins, np.reshape(rots, (-1, 9)), ids, table.shape_class,
                      table.semi_axes, table.blockiness, table.r_bound, table.centroid,
                      np.ones(n, bool), walls.vertices, walls.triangles, walls.normals,
                      walls.triangle_active(), walls.edges, walls.edge_triangles,
                      walls.triangle_edges, walls.edge_convex, walls.vertex_convex,
                      walls.edge_owner, walls.vertex_owner, vs, ve, region,
                      math.cos(walls.angle_tol),
                      1e-12, 50, np.empty((m, N_FACE_VALUES)),
                      np.empty((m, N_SLOTS, N_SLOT_VALUES)), np.zeros(1, np.int64), *outs)
    assert count == 30
    for key, out in zip(("particle", "kind", "feature", "triangle", "overlap", "normal",
                         "point"), outs):
        assert np.array_equal(out, full[key][:5])


def test_results_do_not_depend_on_the_number_of_threads():
    g, w = hopper(gate=False)
    rng = make_rng("threads")
    shapes = [SHAPES[k] for k in ("sphere", "cube", "pebble")]
    table = Shapes.from_shapes(shapes)
    tri = np.nonzero(w.triangle_active())[0]
    n = 300
    sid = rng.integers(3, size=n)
    origins = np.array([w.vertices[w.triangles[t]].mean(axis=0) + w.normals[t] * 0.002
                        for t in rng.choice(tri, n)]) + rng.normal(size=(n, 3)) * 0.001
    rots = np.array([random_rotation(rng).ravel() for _ in range(n)])
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        serial = mesh_contacts(w, table, origins, rots, sid)
    finally:
        numba.set_num_threads(before)
    parallel = mesh_contacts(w, table, origins, rots, sid)
    assert len(serial["kind"]) > 100
    for key in ("particle", "kind", "feature", "triangle", "overlap", "normal", "point"):
        assert np.array_equal(serial[key], parallel[key])
