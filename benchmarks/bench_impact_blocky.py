"""Elastic impacts of a cube-like body (n = 6) and a sphere at 10 m/s on a plane and on a mesh face,
for several time steps and orientations: the energy error after the rebound (issue 8, the stress
matrix's failing rows).

    .venv/bin/python benchmarks/bench_impact_blocky.py

Uses ``bench_stress.impact`` (no gravity, restitution 1, no friction); prints dE/E per case.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_stress as bs  # noqa: E402


def main() -> None:
    for shape in ("cube", "sphere"):
        for feature in ("plane", "face"):
            for dt_ratio in (0.15, 0.1, 0.075, 0.05):
                for seed in (3, 4, 5):
                    row = bs.impact(shape, feature, 10.0, True, dt_ratio=dt_ratio, seed=seed)
                    print(f"{shape:7s} {feature:6s} dt {dt_ratio:5.3f} t_R  seed {seed}  "
                          f"dE/E {row.energy:+.2e}  steps {row.steps:4d}  {row.outcome}",
                          flush=True)


if __name__ == "__main__":
    main()
