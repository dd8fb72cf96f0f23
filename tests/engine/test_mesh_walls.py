"""Mesh walls in the engine give the same motion as analytic planes."""

import math

import numpy as np
import pytest

from polysq_cli.engine.scene import MaterialSpec, Planes, Scene
from polysq_cli.engine.step import advance, prime
from polysq_cli.shapes import Shape
from polysq_cli.state.walls import Walls, WallMesh

MAT = MaterialSpec(2500.0, 5e8, 0.25, 0.4, 0.0, 0.3, restitution=0.6)


def floor_mesh(size=0.05, n=4):
    xs = np.linspace(-size, size, n + 1)
    verts = np.array([(x, y, 0.0) for y in xs for x in xs])
    tris = []
    for j in range(n):
        for i in range(n):
            a = j * (n + 1) + i
            tris += [(a, a + 1, a + n + 2), (a, a + n + 2, a + n + 1)]
    return Walls.concatenate([WallMesh("floor", verts, np.array(tris))])


@pytest.mark.parametrize("name", ["sphere", "cube", "pebble"])
def test_bouncing_and_sliding_on_a_mesh_floor_equals_the_analytic_plane(name):
    shape = Shape.preset(name, d_eq=0.005)

    def run(use_mesh):
        sc = Scene.build([shape], [MAT], 1, dt=2e-6, gravity=(0, 0, -9.81),
                         planes=None if use_mesh else Planes.of([0, 0, 0], [0, 0, 1]))
        if use_mesh:
            sc.walls = floor_mesh()
        sc.place(0, (0.0011, -0.0007, 0.006), (0.9, 0.3, 0.2, 0.1), vel=(0.3, 0.1, -0.5),
                 omega=(5.0, -3.0, 2.0))
        prime(sc)
        advance(sc, 6000)
        return sc.particles.pos[0].copy(), sc.particles.vel[0].copy()

    (p_plane, v_plane), (p_mesh, v_mesh) = run(False), run(True)
    assert np.allclose(p_mesh, p_plane, atol=1e-9)
    assert np.allclose(v_mesh, v_plane, atol=1e-7)
    assert p_plane[2] > 0.0  # free fall would end at z = -0.7 mm: it bounced
