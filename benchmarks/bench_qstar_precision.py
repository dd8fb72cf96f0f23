"""Work-precision of Q* for a reduced hopper: run time against the error of the mean flow rate.

    .venv/bin/python benchmarks/bench_qstar_precision.py [--jobs 2] [--sweep FILE]

Runs the sweep ``benchmarks/work_precision_hopper.yaml`` (150 pebbles, the quick-start hopper;
the default time step and the reference, 0.05 Rayleigh steps, over 32 insertion seeds each; a
coarser step, the Newton tolerance and the neighbour skin each varied alone from the defaults
over 4 seeds) with ``polysq sweep``, then prints per setting the mean Q* over the seeds, its
standard error, the mean wall time per case, and the deviation of the mean from the reference
with its standard error. One bed's Q* scatters by about 8 %, so a setting's error is resolved
only where it exceeds the standard errors. Finished cases are reused on rerun.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

HERE = Path(__file__).resolve().parent
REFERENCE = "dt 0.05 t_R"


def setting(case: dict) -> str:
    """The setting of a case: an extra case's name without the seed suffix; a grid case's time
    step (the grid crosses seeds with the default step and the reference)."""
    if case["name"].startswith("wp-"):
        return case["name"].rsplit("-s", 1)[0]
    fraction = case["params"].get("time_step.rayleigh_fraction", 0.15)
    return "defaults" if fraction == 0.15 else f"dt {fraction:g} t_R"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", default=str(HERE / "work_precision_hopper.yaml"))
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    subprocess.run([sys.executable, "-m", "polysq_cli", "sweep", args.sweep, "--jobs",
                    str(args.jobs), "--quiet"], check=False)
    from polysq_cli.sweep.expand import load_sweep

    plan = load_sweep(args.sweep)
    record = json.loads((plan.folder / "sweep.json").read_text())
    groups: dict[str, list[dict]] = defaultdict(list)
    for case in record["cases"]:
        groups[setting(case)].append(case)

    def wall_time(case) -> float | None:
        """Simulation wall time of a finished case: its stages' done.json, summed."""
        done = sorted((plan.folder / case["folder"]).glob("[0-9][0-9]_*/done.json"))
        return sum(json.loads(d.read_text())["wall_time_s"] for d in done) if done else None

    def stats(cases):
        q = [c["q_star_kg_s"] for c in cases if c["q_star_kg_s"] is not None]
        wall = [w for c in cases if (w := wall_time(c)) is not None]
        mean = sum(q) / len(q) if q else math.nan
        sem = (math.sqrt(sum((x - mean) ** 2 for x in q) / (len(q) - 1) / len(q))
               if len(q) > 1 else math.nan)
        return mean, sem, (sum(wall) / len(wall) if wall else math.nan), len(q)

    ref, ref_sem, _, _ = stats(groups.get(REFERENCE, []))
    print(f"{'setting':16s} {'runs':>4s} {'Q* mean kg/s':>13s} {'std err':>9s} "
          f"{'vs ref':>8s} {'+-':>6s} {'wall s/case':>11s}")
    for name, cases in sorted(groups.items()):
        mean, sem, wall, n = stats(cases)
        dev = (mean - ref) / ref if ref == ref and ref else math.nan
        # Standard error of the deviation: independent seeds in both settings.
        dev_sem = math.hypot(sem, ref_sem) / ref if name != REFERENCE and ref else 0.0
        print(f"{name:16s} {n:4d} {mean:13.5g} {sem:9.2g} {dev:+8.1%} {dev_sem:6.1%} "
              f"{wall:11.1f}")
    print(f"reference: {REFERENCE} (0.05 Rayleigh steps), std err {ref_sem:.2g} kg/s")


if __name__ == "__main__":
    main()
