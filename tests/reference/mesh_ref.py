"""Brute-force references for particle - triangle-mesh contact (tests/kernels/test_geom_mesh.py).

Nothing here uses the closed-form support point or the solvers under test. The particle surface
is sampled densely in the parametric angles of each octant (x = a cos^(2/n1) eta cos^(2/n2) omega,
y = b cos^(2/n1) eta sin^(2/n2) omega, z = c sin^(2/n1) eta), the best sample of an objective is
found in every octant and each is refined by repeated zooming of an 11 x 11 parameter grid; the
best of the eight refined points is the answer. On top of that:

* face: the deepest surface point below the triangle's plane whose foot lies in the triangle;
* edge: the minimum translational distance of the particle from the wedge of the edge,
  min over normals n on the arc of n . E + max over the surface of (-n . y), by a dense scan of
  the arc and golden-section refinement;
* vertex: the nearest surface point to the vertex (the vertex lies inside the particle);
* gauge: min over the edge segment of the particle's gauge by dense sampling (the simpler
  edge measure of the original design, used to show the face / edge jump it would have).
"""

import math

import numpy as np

HALF_PI = 0.5 * math.pi
OCTANTS = np.array([[sx, sy, sz] for sz in (1, -1) for sy in (1, -1) for sx in (1, -1)], float)


def gauge_local(p, semi, n1, n2):
    """Gauge g (dimensionless) of local points p (..., 3); g < 1 inside."""
    p = np.asarray(p, float)
    a = np.where(p[..., 0] >= 0, semi[0], semi[1])
    b = np.where(p[..., 1] >= 0, semi[2], semi[3])
    c = np.where(p[..., 2] >= 0, semi[4], semi[5])
    u, v, w = np.abs(p[..., 0]) / a, np.abs(p[..., 1]) / b, np.abs(p[..., 2]) / c
    return ((u ** n2 + v ** n2) ** (n1 / n2) + w ** n1) ** (1.0 / n1)


class SampledBody:
    """A poly-superquadric in a world pose, known only through its parametric surface."""

    def __init__(self, origin, R, semi, n1, n2, m=48):
        self.origin = np.asarray(origin, float)
        self.R = np.asarray(R, float).reshape(3, 3)
        self.semi = np.asarray(semi, float)
        self.n1, self.n2 = float(n1), float(n2)
        t = np.linspace(0.0, HALF_PI, m)
        self.eta, self.omega = [g.ravel() for g in np.meshgrid(t, t, indexing="ij")]
        self.step = HALF_PI / (m - 1)
        # (8, m*m, 3) world points of the coarse grid.
        self.coarse = np.stack([self.points(o, self.eta, self.omega) for o in range(8)])

    def points(self, octant, eta, omega):
        """World points of octant index ``octant`` (or an array of them) at parameters."""
        s = OCTANTS[octant]
        s = s if s.ndim == 2 else np.broadcast_to(s, (np.size(eta), 3))
        a = np.where(s[:, 0] > 0, self.semi[0], self.semi[1])
        b = np.where(s[:, 1] > 0, self.semi[2], self.semi[3])
        c = np.where(s[:, 2] > 0, self.semi[4], self.semi[5])
        ce = np.cos(eta).clip(0.0) ** (2.0 / self.n1)
        local = np.stack([s[:, 0] * a * ce * np.cos(omega).clip(0.0) ** (2.0 / self.n2),
                          s[:, 1] * b * ce * np.sin(omega).clip(0.0) ** (2.0 / self.n2),
                          s[:, 2] * c * np.sin(eta).clip(0.0) ** (2.0 / self.n1)], axis=-1)
        return self.origin + local @ self.R.T

    def maximise(self, objective, levels=14, shrink=0.45):
        """(value, world point) maximising ``objective(points (k, 3)) -> (k,)`` on the surface."""
        vals = objective(self.coarse.reshape(-1, 3)).reshape(8, -1)
        best = np.argmax(vals, axis=1)
        eta = self.eta[best].copy()
        omega = self.omega[best].copy()
        value = vals[np.arange(8), best]
        g = np.linspace(-1.0, 1.0, 11)
        de, do = [x.ravel() for x in np.meshgrid(g, g, indexing="ij")]
        octs = np.repeat(np.arange(8), de.size)
        span = 1.5 * self.step
        for _ in range(levels):
            e = np.clip(np.repeat(eta, de.size) + span * np.tile(de, 8), 0.0, HALF_PI)
            o = np.clip(np.repeat(omega, de.size) + span * np.tile(do, 8), 0.0, HALF_PI)
            v = objective(self.points(octs, e, o)).reshape(8, -1)
            k = np.argmax(v, axis=1)
            better = v[np.arange(8), k] >= value
            eta = np.where(better, e.reshape(8, -1)[np.arange(8), k], eta)
            omega = np.where(better, o.reshape(8, -1)[np.arange(8), k], omega)
            value = np.where(better, v[np.arange(8), k], value)
            span *= shrink
        j = int(np.argmax(value))
        return float(value[j]), self.points(j, np.array([eta[j]]), np.array([omega[j]]))[0]

    def support(self, u):
        """(max over the surface of u . y, maximiser) for a world direction u."""
        u = np.asarray(u, float)
        return self.maximise(lambda p: p @ u)

    def gauge(self, X):
        """Gauge at world points X (..., 3)."""
        return gauge_local((np.asarray(X, float) - self.origin) @ self.R, self.semi, self.n1,
                           self.n2)


def face_ref(body, tri, normal):
    """Deepest surface point below the plane of triangle ``tri`` (3, 3) whose foot lies in it.
    Returns (overlap, point)."""
    a, b, c = np.asarray(tri, float)
    n = np.asarray(normal, float)

    def objective(p):
        depth = (a - p) @ n
        foot = p + depth[:, None] * n
        inside = np.ones(len(p), bool)
        for p0, p1 in ((a, b), (b, c), (c, a)):
            out = np.cross(p1 - p0, n)
            inside &= (foot - p0) @ out <= 0.0
        return np.where(inside, depth, -np.inf)

    return body.maximise(objective)


def edge_ref(body, E, n_a, t_a, phi_end, n_scan=61, n_golden=40):
    """MTD of the particle from the wedge of an edge through E: min over phi in [0, phi_end] of
    f = n . E + max_y (-n . y), n = cos(phi) n_a + sin(phi) t_a. Returns (overlap, normal,
    deepest point)."""
    E, n_a, t_a = (np.asarray(x, float) for x in (E, n_a, t_a))

    def f(phi):
        n = math.cos(phi) * n_a + math.sin(phi) * t_a
        h, y = body.support(-n)
        return n @ E + h, n, y

    phis = np.linspace(0.0, phi_end, n_scan)
    vals = [f(p)[0] for p in phis]
    j = int(np.argmin(vals))
    lo, hi = phis[max(j - 1, 0)], phis[min(j + 1, n_scan - 1)]
    gr = 0.6180339887498949
    c, d = hi - gr * (hi - lo), lo + gr * (hi - lo)
    fc, fd = f(c)[0], f(d)[0]
    for _ in range(n_golden):
        if fc < fd:
            hi, d, fd = d, c, fc
            c = hi - gr * (hi - lo)
            fc = f(c)[0]
        else:
            lo, c, fc = c, d, fd
            d = lo + gr * (hi - lo)
            fd = f(d)[0]
    return f(0.5 * (lo + hi))


def vertex_ref(body, V):
    """Nearest surface point to a vertex V inside the particle. Returns (overlap = distance,
    normal (V - y) / |V - y| pointing from the vertex into the particle, point y)."""
    V = np.asarray(V, float)
    neg, y = body.maximise(lambda p: -np.linalg.norm(p - V, axis=1))
    d = -neg
    return d, (V - y) / d, y


def gauge_edge_ref(body, P0, P1, n_samples=20001):
    """Minimum of the particle's gauge over the segment P0 P1 by dense sampling.
    Returns (g_min, point)."""
    s = np.linspace(0.0, 1.0, n_samples)[:, None]
    pts = np.asarray(P0, float) + s * (np.asarray(P1, float) - np.asarray(P0, float))
    g = body.gauge(pts)
    k = int(np.argmin(g))
    return float(g[k]), pts[k]


def gauge_edge_overlap(body, P0, P1, h=1e-9):
    """The original design's edge measure: P minimises the gauge on the segment (dense
    sampling), the overlap is the distance from P along grad g(P) to the surface (bisection) and
    the normal is -grad g / |grad g|. Returns (overlap, normal, P); overlap <= 0 if g(P) >= 1."""
    g, P = gauge_edge_ref(body, P0, P1)
    if g >= 1.0:
        return 0.0, np.zeros(3), P
    grad = np.array([(body.gauge(P + h * e) - body.gauge(P - h * e)) / (2 * h)
                     for e in np.eye(3)])
    u = grad / np.linalg.norm(grad)
    lo, hi = 0.0, 2.0 * float(np.max(body.semi))
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if body.gauge(P + mid * u) < 1.0 else (lo, mid)
    return 0.5 * (lo + hi), -u, P
