"""Particle - triangle-mesh wall contact geometry: faces, convex edges, convex vertices.

Contract
--------
Inputs are the arrays of ``state.walls.Walls`` (normals point INTO the particle domain) and the
particle / shape tables (geometric origin, shape -> world rotation). Every contact is the
penetration of the particle into the wall next to ONE feature, measured as a minimum
translational distance (MTD) over the feature's cone of outward normals N:

    delta = min over n in N of f(n),    f(n) = n . (E - X*(n)),

X*(n) being the particle's support point in direction -n (closed form, PHYSICS.md §3, through
``geom_wall.plane_contact``) and E a point of the feature: f(n) is how far the particle must
move along n to clear the plane through E with normal n. N is {n_t} for a face; the arc from
n_A to n_B through t_A (in face A's plane, pointing away from A across the edge) for a convex
ridge; the half turn from n_A to -n_A for a free edge of a sheet; the Voronoi cone
K = {n : n . e_i < 0 for every active edge e_i leaving v} for a convex vertex. Which kind of
KKT point the minimiser is names the feature:

* FACE t: delta = n_t . (V0 - X*), the analytic plane's value; the face's contact when
  delta > 0 and the foot of X* lies in t: s_k <= 0 for its edges k, s_k = m_k . (X* - P_k),
  m_k the unit in-plane normal of edge k pointing out of t.
* EDGE e (convex): with n(phi) = cos(phi) n_A + sin(phi) t_A the envelope theorem gives
  f'(phi) = n'(phi) . (E - X*), so f'(0) = -s_A and f'(Phi) = s_B: the minimum is inside the
  arc exactly when s_A > 0 and s_B > 0, both feet beyond the edge. The arc is sampled (8
  intervals per half turn), then f'(phi) = 0 is solved by Illinois steps safeguarded by
  bisection. The foot P of X* on the edge line must lie on the segment.
* VERTEX v (convex): an interior minimum over K means X* is the nearest surface point Y to v
  (v - Y parallel to n): Newton on Y - v - lam grad g(Y) = 0, g(Y) = 1 from the point where
  the ray from v along grad g(v) leaves the particle; delta = |v - Y|,
  n = -grad g(Y) / |grad g(Y)|; the vertex's contact when n . e_i < 0 for all e_i.

At every hand-over the two definitions coincide (the arc's ends are the faces; a foot at the
end of an edge is the vertex solution), so overlap and normal are continuous for every convex
shape, not only for spheres, and face versus edge decide from the same stored s values, so
exactly one of them claims. (The simpler edge measure "min of the gauge on the segment, then
the distance to the surface along grad g" agrees only to second order there: at 1-3 % overlap
its normal turns by up to 1.5-5 degrees at the hand-over for cubes; see the tests.)

Sheets: walls are two-sided sheets. A triangle is seen from behind (normal -n_t, support point
in +n_t) when the particle's centroid is behind its plane and behind the planes of its
neighbours across convex ridges (the back of a ridge face is closed by the other face); free
edges reach round to -n_A accordingly.

Counting: edge e is solved by the row of ``edge_owner[e]``, vertex v by the row of
``vertex_owner[v]``, so each is counted once (the candidate list must then hold the owner,
which it does when it holds every triangle within r_bound). Triangles connected through
coplanar edges (non-convex, normals within the walls' angle tolerance) form a flat region
(``mesh_regions``) whose lowest triangle supplies the support direction and the side of the
sheet for all of them, so the region has one foot, bit for bit, however ill-conditioned the
support point (blocky particles on float32 STL). A foot within BAND r_bound of a coplanar edge
is given to a side by the owner's computation, which both faces repeat identically; a foot
within SNAP r_bound of a vertex of a flat fan (bounded by non-convex edges) goes to the fan's
lowest triangle. A foot on a concave edge counts for each face: two walls are touched. So a
particle over the diagonal or a shared vertex of a flat floor gets exactly one contact, the
analytic plane's.

Spheres (class SPHERE) take closed forms: edge delta = r - |C - P| with P the closest point of
the line, vertex delta = r - |C - v|; the classification is shared with the general path.

Candidates are (particle, triangle) rows in CSR form sorted by particle, holding every active
triangle within r_bound of the particle's origin: ``mesh_candidates`` culls all pairs with an
exact point-triangle distance, O(N T) (reuse its list while origins move less than pad / 2).
Inactive triangles, and edges and vertices with no active triangle, take no part.

Limitations: the MTD is local to a feature (it does not see the far ends of faces and edges);
the vertex Newton needs the depth below the particle's smallest radius of curvature (false at
the 0.01 mm rim of the hemisphere preset, or at depths of tens of % of r_bound): it then keeps
the ray estimate and counts a failure; at an edge end versus a vertex cone two independent
solves decide, so a contact can be dropped or doubled in a band of rounding width (~1e-15 m).
Support points need n1, n2 > 1.
"""

import math

import numba
import numpy as np

from polysq_cli.kernels._jit import jit
from polysq_cli.kernels.finite import finite
from polysq_cli.kernels.constants import SPHERE
from polysq_cli.kernels.geom_sq import surface_along, solve_sym3
from polysq_cli.kernels.geom_wall import plane_contact
from polysq_cli.kernels.quat import rot_apply, rot_apply_t
from polysq_cli.kernels.shapefn import octant_axes, sq_gauge_grad, sq_gauge_hess

# Feature kinds of a mesh contact.
FACE = 0
EDGE = 1
VERTEX = 2
# Per candidate row: slot 0 the face, 1..3 the owned edges k, 4..6 the owned vertices k; each
# slot holds overlap, normal (3), point (3).
N_SLOTS = 7
N_SLOT_VALUES = 7
# Per candidate row: delta, X* (3), s_0..s_2, back (1.0 when seen from behind the sheet).
N_FACE_VALUES = 8
# Feet closer than BAND * r_bound to a coplanar edge are decided from the owner's foot, and feet
# closer than SNAP * r_bound to a flat-fan vertex go to the fan's lowest triangle: both are far
# above rounding and cover normals that differ by up to ~1e-5 rad (float32 STL).
BAND = 1e-4
SNAP = 1e-4
# Arc samples per half turn before the 1-D solve, and its bracket tolerance (rad).
ARC_SAMPLES = 8
ARC_TOL = 1e-12
# Longest fan walked round a vertex.
MAX_FAN = 256
# Particle chunks of geom_mesh's parallel loop: few, since each chunk's call passes 30 arrays (16
# against 256 chunks: the 6000-sphere hopper's mesh geometry 142 -> 110 us on one thread, about
# 95 -> 78 us on two).
CHUNKS = 16

_ZERO3 = (0.0, 0.0, 0.0)
_IDENT = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


@jit
def _unit_cross(ax, ay, az, bx, by, bz):
    """Unit a x b (zero vector when a and b are parallel)."""
    cx = ay * bz - az * by
    cy = az * bx - ax * bz
    cz = ax * by - ay * bx
    m = math.sqrt(cx * cx + cy * cy + cz * cz)
    if m == 0.0:
        return 0.0, 0.0, 0.0
    return cx / m, cy / m, cz / m


@jit(inline="always")
def _edge_out(vertices, triangles, normals, t, k):
    """Start P_k (3) and unit in-plane normal m_k (3) of local edge k of triangle t, pointing out
    of t (edge direction x n for the counter-clockwise winding)."""
    i0 = triangles[t, k]
    i1 = triangles[t, (k + 1) % 3]
    px, py, pz = vertices[i0, 0], vertices[i0, 1], vertices[i0, 2]
    mx, my, mz = _unit_cross(vertices[i1, 0] - px, vertices[i1, 1] - py, vertices[i1, 2] - pz,
                             normals[t, 0], normals[t, 1], normals[t, 2])
    return px, py, pz, mx, my, mz


@jit(inline="always")
def _side(vertices, triangles, normals, t, k, x, y, z):
    """Side value s = m_k . (X - P_k) of the point X for local edge k of t (m; > 0 outside)."""
    px, py, pz, mx, my, mz = _edge_out(vertices, triangles, normals, t, k)
    return mx * (x - px) + my * (y - py) + mz * (z - pz)


@jit(inline="always")
def _back_side(t, gx, gy, gz, vertices, triangles, normals, tri_active, edge_triangles,
               triangle_edges, edge_convex):
    """True when the particle is on the back of triangle t's sheet: its centroid G is behind
    t's plane and behind the plane of every active neighbour across a convex ridge of t (the
    back of a ridge face is closed by the other face, so it is never reached)."""
    i0 = triangles[t, 0]
    if (normals[t, 0] * (gx - vertices[i0, 0]) + normals[t, 1] * (gy - vertices[i0, 1])
            + normals[t, 2] * (gz - vertices[i0, 2])) >= 0.0:
        return False
    for k in range(3):
        e = triangle_edges[t, k]
        if not edge_convex[e]:
            continue
        o = edge_triangles[e, 1] if edge_triangles[e, 0] == t else edge_triangles[e, 0]
        if o < 0 or not tri_active[o]:
            continue
        j0 = triangles[o, 0]
        if (normals[o, 0] * (gx - vertices[j0, 0]) + normals[o, 1] * (gy - vertices[j0, 1])
                + normals[o, 2] * (gz - vertices[j0, 2])) >= 0.0:
            return False
    return True


@jit(inline="always")
def _face_support(O, R, semi, n1, n2, sphere, G, vertices, triangles, normals, tri_active,
                  edge_triangles, triangle_edges, edge_convex, tri_region, t):
    """Deepest point against triangle t's plane from the particle's side of the sheet.

    The side and the support direction come from the representative of t's flat region
    (``tri_region``), so every triangle of a flat region has the same foot bit for bit, however
    ill-conditioned the support point (blocky faces); the overlap uses t's own plane.
    Returns (back, delta, x, y, z): back is True on the back of the sheet (``_back_side``; the
    normal is then -n_t), delta (m) the overlap on that side, (x, y, z) the support point (m)."""
    rep = tri_region[t]
    back = _back_side(rep, G[0], G[1], G[2], vertices, triangles, normals, tri_active,
                      edge_triangles, triangle_edges, edge_convex)
    sign = -1.0 if back else 1.0
    i0 = triangles[rep, 0]
    d, x, y, z = plane_contact(O, R, semi, n1, n2, sphere, vertices[i0, 0], vertices[i0, 1],
                               vertices[i0, 2], sign * normals[rep, 0], sign * normals[rep, 1],
                               sign * normals[rep, 2])
    if rep != t:
        i0 = triangles[t, 0]
        d = sign * (normals[t, 0] * (vertices[i0, 0] - x) + normals[t, 1] * (vertices[i0, 1] - y)
                    + normals[t, 2] * (vertices[i0, 2] - z))
    return back, d, x, y, z


@jit(inline="always")
def _local_edge(triangle_edges, t, e):
    for k in range(3):
        if triangle_edges[t, k] == e:
            return k
    return -1


@jit(inline="always")
def _local_vertex(triangles, t, v):
    for k in range(3):
        if triangles[t, k] == v:
            return k
    return -1


@jit(inline="always")
def _coplanar(e, edge_triangles, tri_active, normals, edge_convex, coplanar_cos):
    """True for a non-convex edge between two active, coplanar triangles (a quad diagonal)."""
    if edge_convex[e]:
        return False
    a = edge_triangles[e, 0]
    b = edge_triangles[e, 1]
    if a < 0 or b < 0 or not (tri_active[a] and tri_active[b]):
        return False
    return (normals[a, 0] * normals[b, 0] + normals[a, 1] * normals[b, 1]
            + normals[a, 2] * normals[b, 2]) >= coplanar_cos


@jit
def _owner_side(e, O, R, semi, n1, n2, sphere, G, vertices, triangles, normals, tri_active,
                edge_triangles, triangle_edges, edge_convex, tri_region, edge_owner):
    """Side value of the owner triangle's own foot for coplanar edge e: one computation that
    both faces of e repeat identically, so they never both (or neither) claim a foot on e."""
    o = edge_owner[e]
    back, d, x, y, z = _face_support(O, R, semi, n1, n2, sphere, G, vertices, triangles, normals,
                                     tri_active, edge_triangles, triangle_edges, edge_convex,
                                     tri_region, o)
    return _side(vertices, triangles, normals, o, _local_edge(triangle_edges, o, e), x, y, z)


@jit
def _fan(v, t, triangles, triangle_edges, edge_triangles, tri_active, normals, edge_convex,
         coplanar_cos):
    """Walk round vertex v from triangle t across coplanar edges.

    Returns (lowest triangle index of that flat fan, True when the walk stopped at a convex edge).
    """
    k = _local_vertex(triangles, t, v)
    low = t
    convex = False
    for direction in range(2):
        cur = t
        e = triangle_edges[t, k] if direction == 0 else triangle_edges[t, (k + 2) % 3]
        for _ in range(MAX_FAN):
            if not _coplanar(e, edge_triangles, tri_active, normals, edge_convex, coplanar_cos):
                if edge_convex[e]:
                    convex = True
                break
            nxt = edge_triangles[e, 1] if edge_triangles[e, 0] == cur else edge_triangles[e, 0]
            if nxt == t:
                return low, convex
            low = min(low, nxt)
            kk = _local_vertex(triangles, nxt, v)
            e1 = triangle_edges[nxt, kk]
            e = triangle_edges[nxt, (kk + 2) % 3] if e1 == e else e1
            cur = nxt
    return low, convex


@jit(inline="always")
def _tangential_gap(vertices, normals, t, v, x, y, z):
    """Distance (m) from the foot of X on t's plane to vertex v."""
    dx = x - vertices[v, 0]
    dy = y - vertices[v, 1]
    dz = z - vertices[v, 2]
    h = dx * normals[t, 0] + dy * normals[t, 1] + dz * normals[t, 2]
    dx -= h * normals[t, 0]
    dy -= h * normals[t, 1]
    dz -= h * normals[t, 2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@jit(inline="always")
def _face_claims(t, r, face, O, R, semi, n1, n2, sphere, G, rb, vertices, triangles, normals,
                 tri_active, edge_triangles, triangle_edges, edge_convex, tri_region, edge_owner,
                 coplanar_cos):
    """True when the foot stored in row r lies in triangle t under the counting rules."""
    band = BAND * rb
    p0 = True
    p1 = True
    p2 = True
    for k in range(3):
        e = triangle_edges[t, k]
        s = face[r, 4 + k]
        if _coplanar(e, edge_triangles, tri_active, normals, edge_convex, coplanar_cos) and \
                abs(s) <= band:
            so = _owner_side(e, O, R, semi, n1, n2, sphere, G, vertices, triangles, normals,
                             tri_active, edge_triangles, triangle_edges, edge_convex, tri_region,
                             edge_owner)
            ok = (so <= 0.0) if edge_owner[e] == t else (so > 0.0)
        else:
            ok = s <= 0.0
        if k == 0:
            p0 = ok
        elif k == 1:
            p1 = ok
        else:
            p2 = ok
    x = face[r, 1]
    y = face[r, 2]
    z = face[r, 3]
    for k in range(3):
        v = triangles[t, k]
        if _tangential_gap(vertices, normals, t, v, x, y, z) > 10.0 * SNAP * rb:
            continue
        low, convex = _fan(v, t, triangles, triangle_edges, edge_triangles, tri_active, normals,
                           edge_convex, coplanar_cos)
        if convex:
            continue
        # The fan's lowest triangle decides whether the foot is at v, for the whole fan.
        lb, ld, lx, ly, lz = _face_support(O, R, semi, n1, n2, sphere, G, vertices, triangles,
                                           normals, tri_active, edge_triangles, triangle_edges,
                                           edge_convex, tri_region, low)
        if _tangential_gap(vertices, normals, low, v, lx, ly, lz) > SNAP * rb:
            continue
        mine = low == t
        ka = k
        kb = (k + 2) % 3
        for kk in (ka, kb):
            if _coplanar(triangle_edges[t, kk], edge_triangles, tri_active, normals, edge_convex,
                         coplanar_cos):
                if kk == 0:
                    p0 = mine
                elif kk == 1:
                    p1 = mine
                else:
                    p2 = mine
    return p0 and p1 and p2


# ---------------------------------------------------------------------------- edge: 1-D MTD
@jit
def _arc_point(phi, O, R, semi, n1, n2, sphere, ex, ey, ez, nax, nay, naz, tax, tay, taz):
    """f(phi), f'(phi), support point (3) and normal n(phi) (3) on the arc of an edge."""
    c = math.cos(phi)
    s = math.sin(phi)
    nx = c * nax + s * tax
    ny = c * nay + s * tay
    nz = c * naz + s * taz
    f, x, y, z = plane_contact(O, R, semi, n1, n2, sphere, ex, ey, ez, nx, ny, nz)
    fp = (c * tax - s * nax) * (ex - x) + (c * tay - s * nay) * (ey - y) + \
        (c * taz - s * naz) * (ez - z)
    return f, fp, x, y, z, nx, ny, nz


@jit
def _edge_solve(O, R, semi, n1, n2, sphere, ex, ey, ez, nax, nay, naz, tax, tay, taz, phi_end,
                rb, tol, max_iter):
    """Minimise f(phi) = n(phi) . (E - X*(n(phi))) over [0, phi_end].

    n(phi) = cos(phi) n_A + sin(phi) t_A. The arc is sampled, then f'(phi) = 0 is solved by the
    Illinois method in the bracket next to the best sample (golden section on f when that
    bracket shows no sign change, e.g. two minima between samples); at most 2 max_iter steps.
    Returns (converged, f, nx, ny, nz, x, y, z): overlap (m), normal, support point (m).
    """
    m = max(2, int(math.ceil(ARC_SAMPLES * phi_end / math.pi)))
    h = phi_end / m
    best_j = -1
    best_f = math.inf
    best_fp = 0.0
    before_fp = 0.0
    next_fp = 0.0
    prev_fp = 0.0
    bf = bx = by = bz = bnx = bny = bnz = 0.0
    for j in range(m + 1):
        phi = phi_end if j == m else j * h
        f, fp, x, y, z, nx, ny, nz = _arc_point(phi, O, R, semi, n1, n2, sphere, ex, ey, ez, nax,
                                                nay, naz, tax, tay, taz)
        if j == best_j + 1:
            next_fp = fp
        if f < best_f:
            best_j = j
            best_f = f
            best_fp = fp
            before_fp = prev_fp
            bf, bx, by, bz, bnx, bny, bnz = f, x, y, z, nx, ny, nz
        prev_fp = fp
    if best_fp == 0.0 or (best_fp < 0.0 and best_j == m) or (best_fp > 0.0 and best_j == 0):
        return True, bf, bnx, bny, bnz, bx, by, bz
    if best_fp < 0.0:
        a = best_j * h
        b = phi_end if best_j + 1 == m else (best_j + 1) * h
        fa = best_fp
        fb = next_fp
    else:
        a = (best_j - 1) * h
        b = phi_end if best_j == m else best_j * h
        fa = before_fp
        fb = best_fp
    if not (fa < 0.0 < fb):
        return _edge_golden(max(0.0, best_j * h - h), min(phi_end, best_j * h + h), O, R, semi,
                            n1, n2, sphere, ex, ey, ez, nax, nay, naz, tax, tay, taz)
    ftol = tol * rb
    side = 0
    width = b - a
    f = fp = x = y = z = nx = ny = nz = 0.0
    for it in range(2 * max_iter):
        # Illinois steps, with a bisection whenever two steps did not halve the bracket: near a
        # blocky face the support point moves like phi^(1/(n - 1)) and f' is steep at its root.
        if it % 2 == 0 and it > 0 and b - a > 0.5 * width:
            c = 0.5 * (a + b)
        else:
            c = b - fb * (b - a) / (fb - fa)
            if not (a < c < b):
                c = 0.5 * (a + b)
        if it % 2 == 0:
            width = b - a
        f, fp, x, y, z, nx, ny, nz = _arc_point(c, O, R, semi, n1, n2, sphere, ex, ey, ez, nax,
                                                nay, naz, tax, tay, taz)
        if abs(fp) <= ftol or b - a <= ARC_TOL:
            return True, f, nx, ny, nz, x, y, z
        if fp < 0.0:
            a = c
            fa = fp
            if side == -1:
                fb *= 0.5
            side = -1
        else:
            b = c
            fb = fp
            if side == 1:
                fa *= 0.5
            side = 1
    return False, f, nx, ny, nz, x, y, z


@jit
def _edge_golden(lo, hi, O, R, semi, n1, n2, sphere, ex, ey, ez, nax, nay, naz, tax, tay, taz):
    """Golden-section minimisation of f over [lo, hi]; same return as ``_edge_solve``."""
    gr = 0.6180339887498949
    c = hi - gr * (hi - lo)
    d = lo + gr * (hi - lo)
    fc = _arc_point(c, O, R, semi, n1, n2, sphere, ex, ey, ez, nax, nay, naz, tax, tay, taz)[0]
    fd = _arc_point(d, O, R, semi, n1, n2, sphere, ex, ey, ez, nax, nay, naz, tax, tay, taz)[0]
    for _ in range(200):
        if hi - lo <= 1e-13:
            break
        if fc < fd:
            hi = d
            d = c
            fd = fc
            c = hi - gr * (hi - lo)
            fc = _arc_point(c, O, R, semi, n1, n2, sphere, ex, ey, ez, nax, nay, naz, tax, tay,
                            taz)[0]
        else:
            lo = c
            c = d
            fc = fd
            d = lo + gr * (hi - lo)
            fd = _arc_point(d, O, R, semi, n1, n2, sphere, ex, ey, ez, nax, nay, naz, tax, tay,
                            taz)[0]
    f, fp, x, y, z, nx, ny, nz = _arc_point(0.5 * (lo + hi), O, R, semi, n1, n2, sphere, ex, ey,
                                            ez, nax, nay, naz, tax, tay, taz)
    return True, f, nx, ny, nz, x, y, z


# ---------------------------------------------------------------------------- vertex: nearest point
@jit
def _nearest_merit(yx, yy, yz, lam, vx, vy, vz, semi, n1, n2, scale):
    a, b, c = octant_axes(yx, yy, yz, semi)
    g, gx, gy, gz = sq_gauge_grad(yx, yy, yz, a, b, c, n1, n2)
    rx = yx - vx - lam * gx
    ry = yy - vy - lam * gy
    rz = yz - vz - lam * gz
    r2 = (g - 1.0) * scale
    return rx * rx + ry * ry + rz * rz + r2 * r2


@jit
def _vertex_nearest(O, R, semi, n1, n2, Vx, Vy, Vz, scale, tol, max_iter):
    """Nearest surface point Y of the particle to a point V inside it (local Newton).

    Solves Y - v - lam grad g(Y) = 0, g(Y) = 1 in the shape frame (v = R^T (V - O)), from the
    nearest of the points where rays from v along grad g(v) and along the six local axes leave
    the body, with backtracking on the residual.
    Returns (status, depth, nx, ny, nz): status -1 when V is not inside (no contact), 0 converged,
    1 not converged (the ray estimate is returned); depth = |V - Y| (m); n = -grad g(Y) / |.|,
    world frame, pointing from V into the particle.
    """
    vx, vy, vz = rot_apply_t(R, Vx - O[0], Vy - O[1], Vz - O[2])
    a, b, c = octant_axes(vx, vy, vz, semi)
    g, gx, gy, gz = sq_gauge_grad(vx, vy, vz, a, b, c, n1, n2)
    if not g < 1.0:
        return -1, 0.0, 0.0, 0.0, 0.0
    gn = math.sqrt(gx * gx + gy * gy + gz * gz)
    if gn > 0.0:
        dx, dy, dz = gx / gn, gy / gn, gz / gn
    else:
        dx, dy, dz = 0.0, 0.0, 1.0
    ok, s0 = surface_along((vx, vy, vz), dx, dy, dz, _ZERO3, _IDENT, semi, n1, n2, -1, tol,
                           max_iter)
    # The gradient ray can leave a thin body through its far side (the hemisphere's 0.01 mm
    # sliver: 3 mm away instead of 13 um); the shortest exit along the six local axes is a
    # start near the right face.
    for axis in range(6):
        ex = (1.0 if axis == 0 else -1.0 if axis == 1 else 0.0)
        ey = (1.0 if axis == 2 else -1.0 if axis == 3 else 0.0)
        ez = (1.0 if axis == 4 else -1.0 if axis == 5 else 0.0)
        ok_a, s_a = surface_along((vx, vy, vz), ex, ey, ez, _ZERO3, _IDENT, semi, n1, n2, -1,
                                  tol, max_iter)
        if ok_a and s_a < s0:
            s0 = s_a
            dx, dy, dz = ex, ey, ez
    yx, yy, yz = vx + s0 * dx, vy + s0 * dy, vz + s0 * dz
    a, b, c = octant_axes(yx, yy, yz, semi)
    g, gx, gy, gz = sq_gauge_grad(yx, yy, yz, a, b, c, n1, n2)
    gg = gx * gx + gy * gy + gz * gz
    fnx, fny, fnz = rot_apply(R, -gx / math.sqrt(gg), -gy / math.sqrt(gg), -gz / math.sqrt(gg))
    fallback_depth = s0
    lam = ((yx - vx) * gx + (yy - vy) * gy + (yz - vz) * gz) / gg
    phi = _nearest_merit(yx, yy, yz, lam, vx, vy, vz, semi, n1, n2, scale)
    for _ in range(max_iter):
        a, b, c = octant_axes(yx, yy, yz, semi)
        g, gx, gy, gz, hxx, hyy, hzz, hxy, hxz, hyz = sq_gauge_hess(yx, yy, yz, a, b, c, n1, n2)
        rx = yx - vx - lam * gx
        ry = yy - vy - lam * gy
        rz = yz - vz - lam * gz
        r2 = g - 1.0
        if math.sqrt(rx * rx + ry * ry + rz * rz) <= tol * scale and abs(r2) <= tol:
            if not lam > 0.0:
                break
            gn = math.sqrt(gx * gx + gy * gy + gz * gz)
            nx, ny, nz = rot_apply(R, -gx / gn, -gy / gn, -gz / gn)
            depth = math.sqrt((yx - vx) ** 2 + (yy - vy) ** 2 + (yz - vz) ** 2)
            return 0, depth, nx, ny, nz
        # [I - lam H, -G; G^T, 0] (dY, dlam) = -(r1, r2), by the Schur complement on dlam.
        axx = 1.0 - lam * hxx
        ayy = 1.0 - lam * hyy
        azz = 1.0 - lam * hzz
        ok1, ux, uy, uz = solve_sym3(axx, ayy, azz, -lam * hxy, -lam * hxz, -lam * hyz,
                                      -rx, -ry, -rz)
        ok2, wx, wy, wz = solve_sym3(axx, ayy, azz, -lam * hxy, -lam * hxz, -lam * hyz,
                                      gx, gy, gz)
        den = gx * wx + gy * wy + gz * wz
        if not (ok1 and ok2) or den == 0.0:
            break
        dlam = (-r2 - (gx * ux + gy * uy + gz * uz)) / den
        sx = ux + dlam * wx
        sy = uy + dlam * wy
        sz = uz + dlam * wz
        step = math.sqrt(sx * sx + sy * sy + sz * sz)
        alpha = 1.0 if step <= 0.25 * scale else 0.25 * scale / step
        for _ in range(40):
            nyx = yx + alpha * sx
            nyy = yy + alpha * sy
            nyz = yz + alpha * sz
            nlam = lam + alpha * dlam
            phin = _nearest_merit(nyx, nyy, nyz, nlam, vx, vy, vz, semi, n1, n2, scale)
            if phin <= (1.0 - 1e-4 * alpha) * phi:
                break
            alpha *= 0.5
        if not finite(phin):
            break
        yx, yy, yz, lam, phi = nyx, nyy, nyz, nlam, phin
    return 1, fallback_depth, fnx, fny, fnz


# ---------------------------------------------------------------------------- one particle
@jit(inline="always")
def _find_row(cand_tri, c0, c1, t):
    for r in range(c0, c1):
        if cand_tri[r] == t:
            return r
    return -1


@jit(inline="always")
def _put(slot, r, j, overlap, nx, ny, nz, px, py, pz):
    slot[r, j, 0] = overlap
    slot[r, j, 1] = nx
    slot[r, j, 2] = ny
    slot[r, j, 3] = nz
    slot[r, j, 4] = px
    slot[r, j, 5] = py
    slot[r, j, 6] = pz


@jit(inline="always")
def _edge_row(r, t, k, e, c0, c1, cand_tri, O, R, semi, n1, n2, sphere, G, rb, vertices,
              triangles, normals, tri_active, edges, edge_triangles, triangle_edges, edge_convex,
              tri_region, tol, max_iter, face, slot):
    """Edge e (convex, owned by t = local edge k of row r): claim test, MTD, slot 1 + k.
    Returns 1 when the 1-D solve did not converge."""
    dA = face[r, 0]
    sA = face[r, 4 + k]
    if not (dA > 0.0 and sA > 0.0):
        return 0
    other = edge_triangles[e, 1] if edge_triangles[e, 0] == t else edge_triangles[e, 0]
    if other >= 0 and not tri_active[other]:
        other = -1
    ex, ey, ez, tax, tay, taz = _edge_out(vertices, triangles, normals, t, k)
    nax, nay, naz = normals[t, 0], normals[t, 1], normals[t, 2]
    if other < 0:
        phi_end = math.pi
    else:
        kb = _local_edge(triangle_edges, other, e)
        rB = _find_row(cand_tri, c0, c1, other)
        if rB >= 0:
            dB = face[rB, 0]
            sB = face[rB, 4 + kb]
            backB = face[rB, 7] > 0.5
        else:
            backB, dB, xb, yb, zb = _face_support(O, R, semi, n1, n2, sphere, G, vertices,
                                                  triangles, normals, tri_active, edge_triangles,
                                                  triangle_edges, edge_convex, tri_region, other)
            sB = _side(vertices, triangles, normals, other, kb, xb, yb, zb)
        # A ridge seen from behind one of its faces is that face's business.
        if face[r, 7] > 0.5 or backB or not (dB > 0.0 and sB > 0.0):
            return 0
        nbx, nby, nbz = normals[other, 0], normals[other, 1], normals[other, 2]
        phi_end = math.atan2(nbx * tax + nby * tay + nbz * taz, nbx * nax + nby * nay + nbz * naz)
        if not phi_end > 0.0:
            return 0
    q0 = edges[e, 0]
    q1 = edges[e, 1]
    ux = vertices[q1, 0] - vertices[q0, 0]
    uy = vertices[q1, 1] - vertices[q0, 1]
    uz = vertices[q1, 2] - vertices[q0, 2]
    length = math.sqrt(ux * ux + uy * uy + uz * uz)
    ux /= length
    uy /= length
    uz /= length
    failed = 0
    if sphere:
        tau = (O[0] - vertices[q0, 0]) * ux + (O[1] - vertices[q0, 1]) * uy + \
            (O[2] - vertices[q0, 2]) * uz
        wx = O[0] - vertices[q0, 0] - tau * ux
        wy = O[1] - vertices[q0, 1] - tau * uy
        wz = O[2] - vertices[q0, 2] - tau * uz
        dist = math.sqrt(wx * wx + wy * wy + wz * wz)
        if not dist > 0.0:
            return 0
        f = semi[0] - dist
        nx, ny, nz = wx / dist, wy / dist, wz / dist
    else:
        conv, f, nx, ny, nz, x, y, z = _edge_solve(O, R, semi, n1, n2, sphere, ex, ey, ez, nax,
                                                   nay, naz, tax, tay, taz, phi_end, rb, tol,
                                                   max_iter)
        failed = 0 if conv else 1
        tau = (x - vertices[q0, 0]) * ux + (y - vertices[q0, 1]) * uy + (z - vertices[q0, 2]) * uz
    if f > 0.0 and 0.0 <= tau <= length:
        _put(slot, r, 1 + k, f, nx, ny, nz, vertices[q0, 0] + tau * ux,
             vertices[q0, 1] + tau * uy, vertices[q0, 2] + tau * uz)
    return failed


@jit(inline="always")
def _vertex_row(r, k, v, O, R, semi, n1, n2, sphere, rb, vertices, edges, edge_owner,
                vertex_edge_start, vertex_edge, tol, max_iter, slot):
    """Vertex v (convex, owned by row r's triangle as its local vertex k): MTD, Voronoi-cone
    test, slot 4 + k. Returns 1 when the Newton solve did not converge."""
    vx, vy, vz = vertices[v, 0], vertices[v, 1], vertices[v, 2]
    wx = O[0] - vx
    wy = O[1] - vy
    wz = O[2] - vz
    dist = math.sqrt(wx * wx + wy * wy + wz * wz)
    if dist >= rb:
        return 0
    failed = 0
    if sphere:
        if not dist > 0.0:
            return 0
        f = semi[0] - dist
        nx, ny, nz = wx / dist, wy / dist, wz / dist
    else:
        status, f, nx, ny, nz = _vertex_nearest(O, R, semi, n1, n2, vx, vy, vz, rb, tol, max_iter)
        if status < 0:
            return 0
        failed = status
    if not f > 0.0:
        return 0
    for i in range(vertex_edge_start[v], vertex_edge_start[v + 1]):
        e = vertex_edge[i]
        if edge_owner[e] < 0:
            continue
        u = edges[e, 0] + edges[e, 1] - v
        if (nx * (vertices[u, 0] - vx) + ny * (vertices[u, 1] - vy)
                + nz * (vertices[u, 2] - vz)) >= 0.0:
            return failed
    _put(slot, r, 4 + k, f, nx, ny, nz, vx, vy, vz)
    return failed


# ---------------------------------------------------------------------------- array kernels
@jit
def _particle_range(k0, k1, cand_start, cand_tri, origin, rot, shape_id, shape_class, semi_axes,
                    blockiness, r_bound, centroid, active, vertices, triangles, normals,
                    tri_active, edges, edge_triangles, triangle_edges, edge_convex,
                    vertex_convex, edge_owner, vertex_owner, vertex_edge_start, vertex_edge,
                    tri_region, coplanar_cos, tol, max_iter, face, slot):
    """Face data and the contact slots of every candidate row of particles k0 .. k1 - 1 (no
    slots for inactive ones); returns the number of solves that did not converge. (One loop:
    a call per particle with these 30 arrays cost more than most of its rows.)"""
    fails = 0
    for k in range(k0, k1):
        c0 = cand_start[k]
        c1 = cand_start[k + 1]
        if c1 == c0:
            continue
        if not active[k]:
            for r in range(c0, c1):
                for j in range(N_SLOTS):
                    slot[r, j, 0] = 0.0
            continue
        s = shape_id[k]
        O = (origin[k, 0], origin[k, 1], origin[k, 2])
        R = (rot[k, 0], rot[k, 1], rot[k, 2], rot[k, 3], rot[k, 4], rot[k, 5], rot[k, 6],
             rot[k, 7], rot[k, 8])
        semi = (semi_axes[s, 0], semi_axes[s, 1], semi_axes[s, 2], semi_axes[s, 3],
                semi_axes[s, 4], semi_axes[s, 5])
        n1 = blockiness[s, 0]
        n2 = blockiness[s, 1]
        rb = r_bound[s]
        sphere = shape_class[s] == SPHERE
        cx, cy, cz = rot_apply(R, centroid[s, 0], centroid[s, 1], centroid[s, 2])
        G = (O[0] + cx, O[1] + cy, O[2] + cz)
        for r in range(c0, c1):
            t = cand_tri[r]
            for j in range(N_SLOTS):
                slot[r, j, 0] = 0.0
            face[r, 0] = -1.0
            for j in range(1, N_FACE_VALUES):
                face[r, j] = 0.0
            if not tri_active[t]:
                continue
            i0 = triangles[t, 0]
            dist = (normals[t, 0] * (O[0] - vertices[i0, 0])
                    + normals[t, 1] * (O[1] - vertices[i0, 1])
                    + normals[t, 2] * (O[2] - vertices[i0, 2]))
            if abs(dist) >= rb:
                continue
            back, d, x, y, z = _face_support(O, R, semi, n1, n2, sphere, G, vertices,
                                             triangles, normals, tri_active, edge_triangles,
                                             triangle_edges, edge_convex, tri_region, t)
            face[r, 0] = d
            face[r, 1] = x
            face[r, 2] = y
            face[r, 3] = z
            for kk in range(3):
                face[r, 4 + kk] = _side(vertices, triangles, normals, t, kk, x, y, z)
            face[r, 7] = 1.0 if back else 0.0
        for r in range(c0, c1):
            t = cand_tri[r]
            if not tri_active[t]:
                continue
            sign = -1.0 if face[r, 7] > 0.5 else 1.0
            if face[r, 0] > 0.0 and _face_claims(t, r, face, O, R, semi, n1, n2, sphere, G,
                                                 rb, vertices, triangles, normals, tri_active,
                                                 edge_triangles, triangle_edges, edge_convex,
                                                 tri_region, edge_owner, coplanar_cos):
                _put(slot, r, 0, face[r, 0], sign * normals[t, 0], sign * normals[t, 1],
                     sign * normals[t, 2], face[r, 1], face[r, 2], face[r, 3])
            for kk in range(3):
                e = triangle_edges[t, kk]
                if edge_convex[e] and edge_owner[e] == t:
                    fails += _edge_row(r, t, kk, e, c0, c1, cand_tri, O, R, semi, n1, n2,
                                       sphere, G, rb, vertices, triangles, normals, tri_active,
                                       edges, edge_triangles, triangle_edges, edge_convex,
                                       tri_region, tol, max_iter, face, slot)
            for kk in range(3):
                v = triangles[t, kk]
                if vertex_convex[v] and vertex_owner[v] == t:
                    fails += _vertex_row(r, kk, v, O, R, semi, n1, n2, sphere, rb, vertices,
                                         edges, edge_owner, vertex_edge_start, vertex_edge, tol,
                                         max_iter, slot)
    return fails


@jit
def _compact(cand_start, cand_tri, triangles, triangle_edges, slot, out_particle, out_kind,
             out_feature, out_triangle, out_overlap, out_normal, out_point):
    """Copy the filled slots to the output rows in (particle, candidate row, slot) order.
    Returns the number of contacts; when it exceeds the outputs' length, the rows past it are
    only counted (the outputs then hold the first ones: scratch, refilled by ``mesh_compact``
    once they have grown).

    One pass over the candidate rows, each row's particle found by walking cand_start along
    (most particles have no candidate row: a pass over the particles and then their rows
    paid a loop entry for each of them)."""
    cap = min(min(min(out_particle.shape[0], out_kind.shape[0]),
                  min(out_feature.shape[0], out_triangle.shape[0])),
              min(out_overlap.shape[0], min(out_normal.shape[0], out_point.shape[0])))
    n = 0
    k = 0
    for r in range(cand_tri.shape[0]):
        while cand_start[k + 1] <= r:
            k += 1
        t = cand_tri[r]
        for j in range(N_SLOTS):
            if not slot[r, j, 0] > 0.0:
                continue
            if n < cap:
                out_particle[n] = k
                out_triangle[n] = t
                if j == 0:
                    out_kind[n] = FACE
                    out_feature[n] = t
                elif j <= 3:
                    out_kind[n] = EDGE
                    out_feature[n] = triangle_edges[t, j - 1]
                else:
                    out_kind[n] = VERTEX
                    out_feature[n] = triangles[t, j - 4]
                out_overlap[n] = slot[r, j, 0]
                for d in range(3):
                    out_normal[n, d] = slot[r, j, 1 + d]
                    out_point[n, d] = slot[r, j, 4 + d]
            n += 1
    return n


@jit(inline="always")
def _chunk_start(c, n_chunks, cand_start):
    """First particle of chunk c of ``geom_mesh``'s n_chunks, which hold about equal numbers
    of candidate rows (the particle count n for c = n_chunks)."""
    n = cand_start.shape[0] - 1
    if c >= n_chunks:
        return n
    return np.searchsorted(cand_start[:n], c * cand_start[n] // n_chunks)


# Its serial compile differs from this one in the last bits (kernels._jit, serial twins).
@jit(parallel=True, twin=False)
def geom_mesh(cand_start, cand_tri, origin, rot, shape_id, shape_class, semi_axes, blockiness,
              r_bound, centroid, active, vertices, triangles, normals, tri_active, edges,
              edge_triangles, triangle_edges, edge_convex, vertex_convex, edge_owner,
              vertex_owner, vertex_edge_start, vertex_edge, tri_region, coplanar_cos, tol,
              max_iter, face, slot, n_failed, out_particle, out_kind, out_feature, out_triangle,
              out_overlap, out_normal, out_point):
    """Contacts of particles with a triangle-mesh wall: faces, convex edges, convex vertices.

    Algorithm and counting rules: module docstring. Parallel over particles; the output order
    (particle, candidate row, slot face / edges / vertices) and values do not depend on the
    number of threads.

    Parameters
    ----------
    cand_start : (N + 1,) int64
        Candidate rows of particle k are cand_start[k] .. cand_start[k + 1] - 1.
    cand_tri : (M,) int64
        Candidate triangle of each row; must include every active triangle within r_bound of the
        particle's origin (``mesh_candidates``).
    origin : (N, 3) float64
        Geometric origins, world frame, m.
    rot : (N, 9) float64
        Shape -> world rotations, row-major.
    shape_id : (N,) int64. shape_class : (S,) int64 (SPHERE takes the closed forms).
    semi_axes : (S, 6) float64
        rx+, rx-, ry+, ry-, rz+, rz-, m.
    blockiness : (S, 2) float64
        n1, n2 (> 1).
    r_bound : (S,) float64
        Bounding radius about the geometric origin, m.
    centroid : (S, 3) float64
        Centroid offset from the geometric origin, shape frame, m: it says which side of a
        sheet the particle is on.
    active : (N,) bool
        Inactive particles get no contacts.
    vertices, triangles, normals, edges, edge_triangles, triangle_edges : Walls arrays
        (V, 3) float64 m, (T, 3) int64, (T, 3) float64 unit (into the domain), (E, 2) int64,
        (E, 2) int64, (T, 3) int64.
    tri_active : (T,) bool
        Triangle belongs to an active wall (``Walls.triangle_active()``).
    edge_convex, vertex_convex : (E,) bool, (V,) bool. edge_owner, vertex_owner : (E,), (V,)
        int64 (Walls feature flags of the active surface).
    vertex_edge_start, vertex_edge : (V + 1,) int64, (2 E,) int64
        Edges at each vertex in CSR form (``vertex_edge_csr``).
    tri_region : (T,) int64
        Lowest triangle index of each active triangle's flat region (``mesh_regions``).
    coplanar_cos : float
        cos of the walls' angle tolerance: a non-convex edge whose normals agree this well is a
        coplanar diagonal.
    tol : float
        Relative tolerance of the 1-D and Newton solves (e.g. 1e-12).
    max_iter : int
        Iteration cap of each solve.
    face : (M, 8) float64, written
        Scratch: per row delta (m), support point (3, m), side values s_0..s_2 (m), back flag.
    slot : (M, 7, 7) float64, written
        Scratch: per row and slot (face, edge k, vertex k) overlap, normal (3), point (3).
    n_failed : (1,) int64, written
        Number of edge / vertex solves that did not converge (their best estimate is used).
    out_particle, out_kind, out_feature, out_triangle : (C,) int64, written
        Particle index; FACE / EDGE / VERTEX; triangle, edge or vertex index; triangle that
        reported it (the face itself, or the owner of the edge or vertex: its wall gives the
        wall velocity).
    out_overlap : (C,) float64, written
        Overlap, m (> 0).
    out_normal : (C, 3) float64, written
        Unit normal from the wall into the particle, world frame.
    out_point : (C, 3) float64, written
        Face: the particle's deepest point; edge / vertex: the touched point of the wall, m.

    Returns
    -------
    int
        Number of contacts. When it exceeds C the outputs hold the first C only; the scratch is
        still filled, so ``mesh_compact`` can fill larger outputs without recomputing.
    """
    n = cand_start.shape[0] - 1
    # Chunks of particles, so that the reference counts of a parallel loop's calls are paid
    # once per chunk, not per particle (kernels._jit), with about equal numbers of candidate
    # rows (the particles near the walls are not spread evenly over the indices: in the
    # 6000-sphere hopper the first half of the particles held 58 % of the rows). Each particle
    # writes only its own rows, so neither the chunking nor the thread count changes a value.
    n_chunks = min(n, CHUNKS)
    fails = 0
    for c in numba.prange(n_chunks):
        fails += _particle_range(_chunk_start(c, n_chunks, cand_start),
                                 _chunk_start(c + 1, n_chunks, cand_start), cand_start,
                                 cand_tri, origin, rot, shape_id, shape_class, semi_axes,
                                 blockiness, r_bound, centroid, active, vertices, triangles,
                                 normals, tri_active, edges, edge_triangles, triangle_edges,
                                 edge_convex, vertex_convex, edge_owner, vertex_owner,
                                 vertex_edge_start, vertex_edge, tri_region, coplanar_cos, tol,
                                 max_iter, face, slot)
    n_failed[0] = fails
    return _compact(cand_start, cand_tri, triangles, triangle_edges, slot, out_particle, out_kind,
                    out_feature, out_triangle, out_overlap, out_normal, out_point)


@jit
def mesh_compact(cand_start, cand_tri, triangles, triangle_edges, slot, out_particle, out_kind,
                 out_feature, out_triangle, out_overlap, out_normal, out_point):
    """Fill the outputs of ``geom_mesh`` again from its scratch ``slot`` (same arrays, same
    order), e.g. after an overflow. Returns the number of contacts (the first C written if
    more)."""
    return _compact(cand_start, cand_tri, triangles, triangle_edges, slot, out_particle, out_kind,
                    out_feature, out_triangle, out_overlap, out_normal, out_point)


@jit
def _root(parent, t):
    while parent[t] != t:
        parent[t] = parent[parent[t]]
        t = parent[t]
    return t


@jit
def mesh_regions(edge_triangles, tri_active, normals, edge_convex, coplanar_cos, region):
    """Flat regions of the active surface: triangles connected through coplanar edges
    (``_coplanar``: non-convex, both triangles active, normals within the angle tolerance).

    Parameters
    ----------
    edge_triangles : (E, 2) int64. tri_active : (T,) bool. normals : (T, 3) float64.
    edge_convex : (E,) bool. coplanar_cos : float, cos of the walls' angle tolerance.
    region : (T,) int64, written
        Lowest triangle index of each triangle's region (itself when alone or inactive).

    Returns
    -------
    int
        Number of regions.
    """
    n = region.shape[0]
    for t in range(n):
        region[t] = t
    for e in range(edge_triangles.shape[0]):
        if not _coplanar(e, edge_triangles, tri_active, normals, edge_convex, coplanar_cos):
            continue
        a = _root(region, edge_triangles[e, 0])
        b = _root(region, edge_triangles[e, 1])
        # The smaller root wins, so a root is always its region's lowest index.
        if a < b:
            region[b] = a
        elif b < a:
            region[a] = b
    count = 0
    for t in range(n):
        region[t] = _root(region, t)
        if region[t] == t:
            count += 1
    return count


@jit
def _point_triangle_dist2(px, py, pz, vertices, triangles, t):
    """Squared distance (m^2) from a point to triangle t (Ericson, Real-Time Collision Detection
    §5.1.5)."""
    a = triangles[t, 0]
    b = triangles[t, 1]
    c = triangles[t, 2]
    ax, ay, az = vertices[a, 0], vertices[a, 1], vertices[a, 2]
    abx, aby, abz = vertices[b, 0] - ax, vertices[b, 1] - ay, vertices[b, 2] - az
    acx, acy, acz = vertices[c, 0] - ax, vertices[c, 1] - ay, vertices[c, 2] - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        qx, qy, qz = ax, ay, az
    else:
        bpx, bpy, bpz = px - vertices[b, 0], py - vertices[b, 1], pz - vertices[b, 2]
        d3 = abx * bpx + aby * bpy + abz * bpz
        d4 = acx * bpx + acy * bpy + acz * bpz
        cpx, cpy, cpz = px - vertices[c, 0], py - vertices[c, 1], pz - vertices[c, 2]
        d5 = abx * cpx + aby * cpy + abz * cpz
        d6 = acx * cpx + acy * cpy + acz * cpz
        vc = d1 * d4 - d3 * d2
        vb = d5 * d2 - d1 * d6
        va = d3 * d6 - d5 * d4
        if d3 >= 0.0 and d4 <= d3:
            qx, qy, qz = vertices[b, 0], vertices[b, 1], vertices[b, 2]
        elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
            w = d1 / (d1 - d3)
            qx, qy, qz = ax + w * abx, ay + w * aby, az + w * abz
        elif d6 >= 0.0 and d5 <= d6:
            qx, qy, qz = vertices[c, 0], vertices[c, 1], vertices[c, 2]
        elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
            w = d2 / (d2 - d6)
            qx, qy, qz = ax + w * acx, ay + w * acy, az + w * acz
        elif va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0:
            w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
            qx = vertices[b, 0] + w * (vertices[c, 0] - vertices[b, 0])
            qy = vertices[b, 1] + w * (vertices[c, 1] - vertices[b, 1])
            qz = vertices[b, 2] + w * (vertices[c, 2] - vertices[b, 2])
        else:
            inv = 1.0 / (va + vb + vc)
            v = vb * inv
            w = vc * inv
            qx = ax + abx * v + acx * w
            qy = ay + aby * v + acy * w
            qz = az + abz * v + acz * w
    dx = px - qx
    dy = py - qy
    dz = pz - qz
    return dx * dx + dy * dy + dz * dz


@jit
def _count_candidates(k, write, offset, origin, shape_id, r_bound, pad, vertices, triangles,
                      normals, tri_active, cand_tri):
    reach = r_bound[shape_id[k]] * (1.0 + 1e-9) + pad
    px, py, pz = origin[k, 0], origin[k, 1], origin[k, 2]
    n = 0
    for t in range(triangles.shape[0]):
        if not tri_active[t]:
            continue
        i0 = triangles[t, 0]
        h = (normals[t, 0] * (px - vertices[i0, 0]) + normals[t, 1] * (py - vertices[i0, 1])
             + normals[t, 2] * (pz - vertices[i0, 2]))
        if abs(h) >= reach:
            continue
        if _point_triangle_dist2(px, py, pz, vertices, triangles, t) < reach * reach:
            if write:
                cand_tri[offset + n] = t
            n += 1
    return n


@jit(parallel=True)
def mesh_candidates(origin, shape_id, r_bound, active, pad, vertices, triangles, normals,
                    tri_active, cand_start, cand_tri):
    """All-pairs cull: for each active particle, the active triangles within r_bound + pad.

    Exact point-triangle distance from the geometric origin after a plane-distance reject;
    cost O(N T) cheap tests (N = 1e4 particles and T = 1e3 triangles: about 1e7 tests, tens of
    ms on one core), so reuse the list while no origin has moved more than pad / 2.

    Parameters
    ----------
    origin : (N, 3) float64, m. shape_id : (N,) int64. r_bound : (S,) float64, m.
    active : (N,) bool. pad : float, m (a skin, >= 0).
    vertices, triangles, normals : Walls arrays. tri_active : (T,) bool.
    cand_start : (N + 1,) int64, written
        CSR offsets (always written).
    cand_tri : (M,) int64, written
        Triangles in ascending order per particle; written only when they fit.

    Returns
    -------
    int
        Number of candidate rows; when it exceeds M nothing is written to cand_tri.
    """
    n = origin.shape[0]
    for k in numba.prange(n):
        cand_start[k + 1] = 0
        if active[k]:
            cand_start[k + 1] = _count_candidates(k, False, 0, origin, shape_id, r_bound, pad,
                                                  vertices, triangles, normals, tri_active,
                                                  cand_tri)
    cand_start[0] = 0
    for k in range(n):
        cand_start[k + 1] += cand_start[k]
    total = cand_start[n]
    if total > cand_tri.shape[0]:
        return total
    for k in numba.prange(n):
        if active[k]:
            _count_candidates(k, True, cand_start[k], origin, shape_id, r_bound, pad, vertices,
                              triangles, normals, tri_active, cand_tri)
    return total


# ---------------------------------------------------------------------------- Python wrappers
def vertex_edge_csr(edges, n_vertices):
    """(vertex_edge_start (V + 1,), vertex_edge (2 E,)) int64: the edges at each vertex, in
    ascending edge order."""
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    ends = edges.reshape(-1)
    ids = np.repeat(np.arange(len(edges), dtype=np.int64), 2)
    order = np.lexsort((ids, ends))
    start = np.zeros(n_vertices + 1, dtype=np.int64)
    np.cumsum(np.bincount(ends, minlength=n_vertices), out=start[1:])
    return start, np.ascontiguousarray(ids[order])


def _topology(walls):
    """(tri_active, vertex_edge_start, vertex_edge, coplanar_cos, region) of ``walls``: fixed
    while the walls' activity and feature flags are (a new ``edge_convex`` array or a changed
    ``active`` means a recomputation), so they are cached on the walls object instead of being
    rebuilt every step."""
    key = (walls.active.tobytes(), id(walls.edges), id(walls.edge_convex), id(walls.normals),
           len(walls.vertices), walls.angle_tol)
    cached = getattr(walls, "_contact_topology", None)
    if cached is not None and cached[0] == key:
        return cached[1]
    tri_active = np.ascontiguousarray(walls.active[walls.wall_id], dtype=np.bool_)
    vstart, vedge = vertex_edge_csr(walls.edges, len(walls.vertices))
    coplanar_cos = math.cos(walls.angle_tol)
    region = np.empty(len(walls.triangles), dtype=np.int64)
    mesh_regions(walls.edge_triangles, tri_active, walls.normals, walls.edge_convex, coplanar_cos,
                 region)
    value = (tri_active, vstart, vedge, coplanar_cos, region)
    walls._contact_topology = (key, value)
    return value


def candidate_lists(walls, origin, shape_id, r_bound, active, pad=0.0, capacity_hint=None):
    """(cand_start, cand_tri) from ``mesh_candidates``, growing the output until it fits.
    ``walls``: a ``state.walls.Walls`` (or any object with its arrays)."""
    origin = np.ascontiguousarray(origin, dtype=np.float64)
    n = origin.shape[0]
    tri_active = _topology(walls)[0]
    cap = 8 * n + 16 if capacity_hint is None else max(0, int(capacity_hint))
    cand_start = np.empty(n + 1, dtype=np.int64)
    while True:
        cand_tri = np.empty(cap, dtype=np.int64)
        total = mesh_candidates(origin, np.ascontiguousarray(shape_id, dtype=np.int64),
                                np.ascontiguousarray(r_bound, dtype=np.float64),
                                np.ascontiguousarray(active, dtype=np.bool_), float(pad),
                                walls.vertices, walls.triangles, walls.normals, tri_active,
                                cand_start, cand_tri)
        if total <= cap:
            return cand_start, cand_tri[:total].copy()
        cap = total


def mesh_contacts(walls, shapes, origin, rot, shape_id, active=None, pad=0.0, candidates=None,
                  tol=1e-12, max_iter=50, capacity_hint=None):
    """Particle-mesh contacts as arrays, growing the output until it fits.

    Plain-Python wrapper around ``mesh_candidates`` (unless ``candidates`` = (cand_start,
    cand_tri) is given) and ``geom_mesh``; on overflow it reallocates and refills from the
    scratch with ``mesh_compact`` (no recomputation).

    Parameters
    ----------
    walls : state.walls.Walls
        Or any object with its arrays and ``angle_tol``.
    shapes : state.shapes.Shapes
        Or any object with ``shape_class``, ``semi_axes``, ``blockiness``, ``r_bound``,
        ``centroid``.
    origin : (N, 3) geometric origins, m. rot : (N, 9) or (N, 3, 3) shape -> world rotations.
    shape_id : (N,) int. active : (N,) bool, default all.
    pad : float
        Extra reach of the candidate cull, m.
    tol, max_iter : solver settings (``geom_mesh``).
    capacity_hint : int, optional
        Initial number of output rows (default 2 N + 16).

    Returns
    -------
    dict
        ``particle, kind, feature, triangle`` (C,) int64, ``overlap`` (C,) m, ``normal`` (C, 3),
        ``point`` (C, 3) m, as in ``geom_mesh``, and ``n_failed`` (int).
    """
    origin = np.ascontiguousarray(origin, dtype=np.float64).reshape(-1, 3)
    n = origin.shape[0]
    rot = np.ascontiguousarray(rot, dtype=np.float64).reshape(n, 9)
    shape_id = np.ascontiguousarray(shape_id, dtype=np.int64).reshape(n)
    shape_class = np.ascontiguousarray(shapes.shape_class, dtype=np.int64)
    semi_axes = np.ascontiguousarray(shapes.semi_axes, dtype=np.float64).reshape(-1, 6)
    blockiness = np.ascontiguousarray(shapes.blockiness, dtype=np.float64).reshape(-1, 2)
    r_bound = np.ascontiguousarray(shapes.r_bound, dtype=np.float64)
    centroid = np.ascontiguousarray(shapes.centroid, dtype=np.float64).reshape(-1, 3)
    active = np.ones(n, dtype=np.bool_) if active is None else \
        np.ascontiguousarray(active, dtype=np.bool_)
    if not (np.all(np.isfinite(origin[active])) and np.all(np.isfinite(rot[active]))):
        raise ValueError("active particles have non-finite origins or rotations")
    if np.any(blockiness <= 1.0):
        raise ValueError("blockiness n1, n2 must be > 1 for the support point")
    if candidates is None:
        cand_start, cand_tri = candidate_lists(walls, origin, shape_id, r_bound, active, pad)
    else:
        cand_start = np.ascontiguousarray(candidates[0], dtype=np.int64)
        cand_tri = np.ascontiguousarray(candidates[1], dtype=np.int64)
        if cand_start.shape != (n + 1,) or cand_start[-1] != len(cand_tri):
            raise ValueError("candidates must be (cand_start (N + 1,), cand_tri (M,)) in CSR form")
    tri_active, vstart, vedge, coplanar_cos, region = _topology(walls)
    m = len(cand_tri)
    face = np.empty((m, N_FACE_VALUES))
    slot = np.empty((m, N_SLOTS, N_SLOT_VALUES))
    n_failed = np.zeros(1, dtype=np.int64)
    cap = 2 * n + 16 if capacity_hint is None else max(0, int(capacity_hint))

    def outputs(c):
        return (np.empty(c, np.int64), np.empty(c, np.int64), np.empty(c, np.int64),
                np.empty(c, np.int64), np.empty(c), np.empty((c, 3)), np.empty((c, 3)))

    out = outputs(cap)
    count = geom_mesh(cand_start, cand_tri, origin, rot, shape_id, shape_class, semi_axes,
                      blockiness, r_bound, centroid, active, walls.vertices, walls.triangles,
                      walls.normals, tri_active, walls.edges, walls.edge_triangles,
                      walls.triangle_edges, walls.edge_convex, walls.vertex_convex,
                      walls.edge_owner, walls.vertex_owner, vstart, vedge, region, coplanar_cos,
                      float(tol), int(max_iter), face, slot, n_failed, *out)
    if count > cap:
        out = outputs(count)
        count = mesh_compact(cand_start, cand_tri, walls.triangles, walls.triangle_edges, slot,
                             *out)
    names = ("particle", "kind", "feature", "triangle", "overlap", "normal", "point")
    result = {name: arr[:count].copy() for name, arr in zip(names, out)}
    result["n_failed"] = int(n_failed[0])
    return result
