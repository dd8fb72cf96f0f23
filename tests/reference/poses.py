"""Random near-contact poses per pair class, shared by the contact benchmark and stress tests.

Each pose orients both bodies at random and places body j along a random direction u so that
the support gap along u is -depth, with depth drawn from [-2 %, +5 %] of d_eq: about half the
poses overlap, the rest are near misses inside the bounding spheres.
"""

from __future__ import annotations

import numpy as np

from polysq_cli.api import Shape
from polysq_cli.kernels.constants import N_HIST
from polysq_cli.kernels.geom_pairs import geom_polysq_polysq, geom_sphere_sphere, geom_sq_sq
from polysq_cli.state.shapes import Shapes

D = 0.005

PAIR_CLASSES = {
    "sphere": (Shape.preset("sphere", d_eq=D), Shape.preset("sphere", d_eq=0.8 * D)),
    "ellipsoid": (Shape.preset("ellipsoid", d_eq=D), Shape.preset("ellipsoid", d_eq=D)),
    "sq n=2 (3:1:1)": (Shape.superquadric(3, 1, 1).with_d_eq(D),
                       Shape.superquadric(1, 1, 1).with_d_eq(D)),
    "sq n=4": (Shape.preset("sphere", d_eq=D, blockiness=4),
               Shape.preset("sphere", d_eq=D, blockiness=4)),
    "sq n=6": (Shape.preset("cube", d_eq=D), Shape.preset("cube", d_eq=D)),
    "sq n=10": (Shape.preset("cube", d_eq=D, blockiness=10),
                Shape.preset("cube", d_eq=D, blockiness=10)),
    "sq 1:5 n=4": (Shape.superquadric(5, 1, 1, 4, 4).with_d_eq(D),
                   Shape.superquadric(1, 5, 1, 4, 4).with_d_eq(D)),
    "polysq pebble": (Shape.preset("pebble", d_eq=D), Shape.preset("pebble", d_eq=D)),
    "polysq pebble n=10": (Shape.preset("pebble", d_eq=D, blockiness=10),
                           Shape.preset("pebble", d_eq=D, blockiness=10)),
    "polysq hemisphere": (Shape.preset("hemisphere", d_eq=D), Shape.preset("hemisphere", d_eq=D)),
    "polysq eighth cylinder / sphere": (Shape.preset("eighth_cylinder", d_eq=D),
                                        Shape.preset("sphere", d_eq=D)),
}


def kernel_for(si: Shape, sj: Shape):
    klass = max(si.shape_class, sj.shape_class)
    return {0: geom_sphere_sphere, 1: geom_sq_sq, 2: geom_sq_sq, 3: geom_polysq_polysq}[klass]


def random_rotations(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    R = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                  2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                  2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1)
    return R


def make_scene(si: Shape, sj: Shape, n: int, seed: int):
    """Arrays for ``n`` independent pairs (particles 2k, 2k + 1), as the pair kernels take them."""
    from tests.reference.contact_ref import support_value  # noqa: PLC0415

    rng = np.random.default_rng(seed)
    rot = random_rotations(rng, 2 * n)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    depth = rng.uniform(-0.02, 0.05, n) * D
    origin = np.zeros((2 * n, 3))
    for k in range(n):
        Ri = rot[2 * k].reshape(3, 3)
        Rj = rot[2 * k + 1].reshape(3, 3)
        hi = support_value(u[k][None], np.zeros(3), Ri, tuple(si.semi_axes), si.n1, si.n2)[0]
        hj = support_value(-u[k][None], np.zeros(3), Rj, tuple(sj.semi_axes), sj.n1, sj.n2)[0]
        origin[2 * k + 1] = (hi + hj - depth[k]) * u[k]
    table = Shapes.from_shapes([si, sj])
    scene = dict(
        rows=np.arange(n, dtype=np.int64),
        pair_i=np.arange(0, 2 * n, 2, dtype=np.int64),
        pair_j=np.arange(1, 2 * n, 2, dtype=np.int64),
        origin=origin, rot=rot, shape_id=np.tile([0, 1], n).astype(np.int64),
        semi_axes=table.semi_axes, blockiness=table.blockiness, r_bound=table.r_bound,
    )
    return scene


def run(kernel, scene, hist=None, tol=1e-12, max_iter=50):
    n = scene["rows"].size
    hist = np.zeros((n, N_HIST)) if hist is None else hist
    out = dict(touch=np.zeros(n, bool), overlap=np.zeros(n), normal=np.zeros((n, 3)),
               point=np.zeros((n, 3)), status=np.zeros(n, np.int64),
               iters=np.zeros(n, np.int64))
    failures = kernel(scene["rows"], scene["pair_i"], scene["pair_j"], scene["origin"],
                      scene["rot"], scene["shape_id"], scene["semi_axes"], scene["blockiness"],
                      scene["r_bound"], np.full(scene["origin"].shape[0], np.nan), hist, tol,
                      max_iter, out["touch"], out["overlap"],
                      out["normal"], out["point"], out["status"], out["iters"])
    out["failures"] = failures
    out["hist"] = hist
    return out
