"""Start-up with a warm kernel cache: import, scene set-up and the first steps, in fresh processes.

    .venv/bin/python benchmarks/bench_startup.py [--runs 3] [--case configs/quickstart.yaml]
        [--steps 10]

Each run is a new Python process (so nothing is compiled or loaded yet in it) that imports the
engine, builds the scene of the case's first stage with its particles placed on a lattice in
the container (no insertion schedule: only the kernels are timed), and advances ``--steps``
steps. One warm-up process first fills numba's cache if it is cold; its times are printed too
but not used. Printed per run: import, scene and first-steps seconds, and their sum.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy as np
from polysq_cli.config.load import load_case
from polysq_cli.engine.scene import scene_from_case
from polysq_cli.engine.step import advance
from polysq_cli.state.particles import ACTIVE
t1 = time.perf_counter()
case, _ = load_case(sys.argv[1])
scene = scene_from_case(case)
p = scene.particles
box = case.geometry.container
side = max(1, int(round(p.n ** (1.0 / 3.0))) + 1)
gap = min(box.length, box.width) / (side + 1)
for i in range(p.n):
    ix, iy, iz = i % side, i // side % side, i // side ** 2
    centre = ((ix - 0.5 * (side - 1)) * gap, (iy - 0.5 * (side - 1)) * gap,
              0.3 * box.height + iz * gap)
    scene.place(i, centre, (1.0, 0.0, 0.0, 0.0))
p.status[:] = ACTIVE
t2 = time.perf_counter()
advance(scene, int(sys.argv[2]))
t3 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "scene": t2 - t1, "steps": t3 - t2}))
"""


def one_run(case: str, steps: int) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, case, str(steps)], cwd=ROOT,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--case", default=str(ROOT / "configs" / "quickstart.yaml"))
    ap.add_argument("--steps", type=int, default=10)
    args = ap.parse_args(argv)
    print(f"case {Path(args.case).name}, {args.steps} steps per run")
    print(f"{'run':>8} {'import s':>9} {'scene s':>8} {'steps s':>8} {'total s':>8}")
    rows = []
    for r in range(args.runs + 1):
        t = one_run(args.case, args.steps)
        total = t["import"] + t["scene"] + t["steps"]
        label = "warm-up" if r == 0 else str(r)
        print(f"{label:>8} {t['import']:9.2f} {t['scene']:8.2f} {t['steps']:8.2f} {total:8.2f}")
        if r:
            rows.append(total)
    print(f"start-up with a warm cache: {min(rows):.2f}-{max(rows):.2f} s over {len(rows)} runs")


if __name__ == "__main__":
    main()
