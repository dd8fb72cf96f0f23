"""Microseconds per particle for particle-mesh contacts near the hopper walls.

    .venv/bin/python benchmarks/bench_mesh.py [--particles 20000]

Particles of each class are placed at random heights against the four sloped hopper walls of
the paper geometry (theta = 30 deg, gate open), touching or just apart; one call of
kernels.geom_mesh.mesh_contacts (candidate cull included) is timed.
"""

import argparse
import time

import numpy as np

from polysq_cli.config.schema import Gate, Geometry, Hopper
from polysq_cli.geometry.mesh import build_walls
from polysq_cli.kernels.geom_mesh import mesh_contacts
from polysq_cli.kernels.pose import geometric_pose
from polysq_cli.pipeline.insertion import random_quaternions
from polysq_cli.shapes import Shape
from polysq_cli.state.shapes import Shapes


def scene(shape, n, rng, walls):
    table = Shapes.from_shapes([shape])
    # A point on a random sloped wall, then a step along its inward normal.
    tri = rng.integers(0, walls.triangles.shape[0], n)
    keep = walls.names.index("hopper")
    tri = tri[walls.wall_id[tri] == keep]
    bary = rng.dirichlet([1, 1, 1], tri.size)
    foot = np.einsum("kj,kjd->kd", bary, walls.vertices[walls.triangles[tri]])
    gap = rng.uniform(-0.3, 0.3, tri.size) * shape.d_eq * 0.1
    origin = foot + walls.normals[tri] * (shape.bounding_radius * 0.8 + gap[:, None])
    quat = random_quaternions(rng, tri.size)
    o, rot = np.zeros_like(origin), np.zeros((tri.size, 9))
    sid = np.zeros(tri.size, np.int64)
    # The placed points are used as mass centres; only the pose matters for the timing.
    geometric_pose(origin, quat, sid, table.centroid, table.q_principal, o, rot)
    return table, o, rot, sid


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--particles", type=int, default=20000)
    args = ap.parse_args()
    walls = build_walls(Geometry(hopper=Hopper(base_angle_deg=30.0), gate=Gate(enabled=False)))
    rng = np.random.default_rng(4)
    print(f"{'shape':12s} {'particles':>9s} {'contacts':>9s} {'us/particle':>12s} {'failed':>7s}")
    for name in ("sphere", "ellipsoid", "cube", "pebble"):
        table, o, rot, sid = scene(Shape.preset(name, d_eq=0.005), args.particles, rng, walls)
        mesh_contacts(walls, table, o[:10], rot[:10], sid[:10])  # compile / load
        t = time.perf_counter()
        res = mesh_contacts(walls, table, o, rot, sid)
        dt = time.perf_counter() - t
        print(f"{name:12s} {o.shape[0]:9d} {res['overlap'].size:9d} {dt / o.shape[0] * 1e6:12.2f}"
              f" {res['n_failed']:7d}")


if __name__ == "__main__":
    main()
