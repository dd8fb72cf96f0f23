"""Follow one elastic cube-on-plane impact step by step: the change of kinetic + Hertz energy and
the contact point in the body frame after each step (RESULTS.md, "Elastic impacts of blocky
bodies").

    .venv/bin/python benchmarks/probe_impact_switch.py SEED DT_RATIO     # e.g. 3 0.15

The set-up is ``bench_stress.impact``'s (``impact_scene``): no gravity, restitution 1, no
friction, 10 m/s along -z from 1.2 bounding radii above the plane.
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_stress as bs  # noqa: E402
from polysq_cli.engine.step import advance, prime  # noqa: E402
from polysq_cli.kernels.quat import quat_to_rot  # noqa: E402


def main() -> None:
    seed, dt_ratio = int(sys.argv[1]), float(sys.argv[2])
    scene, _ = bs.impact_scene("cube", "plane", 10.0, True, dt_ratio, seed)
    r = float(scene.shapes.r_bound[0])
    prime(scene)
    p = scene.particles
    e0 = prev = bs.kinetic_energy(scene)
    touched = False
    for step in range(1, 2000):
        advance(scene, 1)
        e = bs.kinetic_energy(scene) + bs.elastic_energy(scene)
        n_contacts = scene.contacts.wall_p.size
        if n_contacts:
            touched = True
            rot = np.array(quat_to_rot(*p.quat[0])).reshape(3, 3)
            body = rot.T @ (scene.scratch["plane_point"][0] - p.pos[0]) / r
            print(f"step {step:4d}  overlap {scene.scratch['plane_overlap'][0]:.3e} m  "
                  f"dE/E0 {(e - prev) / e0:+.2e}  contact point / r_bound "
                  f"{np.array2string(body, precision=3)}")
        elif touched:
            print(f"step {step:4d}  apart  dE/E0 {(e - prev) / e0:+.2e}")
            break
        prev = e
    print(f"energy after / before - 1: {(bs.kinetic_energy(scene) - e0) / e0:+.3e}")


if __name__ == "__main__":
    main()
