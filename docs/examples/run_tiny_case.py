"""Run the tiny hopper case and read every kind of output it writes.

    .venv/bin/python docs/examples/run_tiny_case.py [--out DIR]

1. Copy docs/examples/tiny_case.yaml into DIR with its output folder set to DIR/runs.
2. ``polysq validate`` it, then ``polysq run`` it: packing, then discharge (seconds).
3. Read the run folder DIR/runs/tiny-case-<hash8>/: the flow rate Q* from summary.json, the
   discharged-mass curve from discharge.csv, the time series from series.csv and the particle
   trajectories from trajectory.h5 (docs/outputs.md lists every column and dataset).
4. Run it again: both stages are found done and skipped.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import h5py
import pandas as pd
import yaml

from polysq_cli.config import load_case
from polysq_cli.config.load import load_yaml, run_folder_name

EXAMPLES = Path(__file__).resolve().parent


def polysq(*args, expect: int = 0) -> subprocess.CompletedProcess:
    """Run ``polysq ARGS`` (the installed command line), print what it prints, check its exit
    code."""
    print("$ polysq " + " ".join(map(str, args)), flush=True)
    proc = subprocess.run([sys.executable, "-m", "polysq_cli", *map(str, args)],
                          capture_output=True, text=True)
    print(proc.stdout + proc.stderr, end="", flush=True)
    if proc.returncode != expect:
        raise SystemExit(f"polysq {args[0]} exited with {proc.returncode}, expected {expect}")
    return proc


def copy_case(out: Path) -> Path:
    """tiny_case.yaml in ``out``, writing its runs to out/runs."""
    data = load_yaml((EXAMPLES / "tiny_case.yaml").read_text(encoding="utf-8"))
    data["output"]["directory"] = str(out / "runs")
    path = out / "tiny_case.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def main(argv=None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None,
                        help="folder for the case and its runs (default: a new temporary folder)")
    args = parser.parse_args(argv)
    out = (args.out or Path(tempfile.mkdtemp(prefix="polysq-tiny-run-"))).resolve()
    out.mkdir(parents=True, exist_ok=True)

    path = copy_case(out)
    polysq("validate", path)
    polysq("run", path, "--quiet")
    case, _ = load_case(path)
    run = Path(case.output.directory) / run_folder_name(case)
    print(f"run folder: {run}")

    summary = json.loads((run / "02_discharge" / "summary.json").read_text())
    print(f"Q* = {summary['q_star_kg_s']:.5g} kg/s (R^2 = {summary['r2']:.4f}, fitted over "
          f"{summary['window_time_s'][0]:.4f}-{summary['window_time_s'][1]:.4f} s), "
          f"{100 * summary['discharged_fraction']:.1f} % of {summary['bed_mass_kg']:.4g} kg "
          f"discharged, finished: {summary['finished']}")

    curve = pd.read_csv(run / "02_discharge" / "discharge.csv")
    print(f"discharge.csv: {len(curve)} rows; last: "
          + ", ".join(f"{k} = {v:.4g}" for k, v in curve.iloc[-1].items()))

    series = pd.read_csv(run / "01_packing" / "series.csv")
    last = series.iloc[-1]
    print(f"packing series.csv: {len(series)} rows; at t = {last['time_s']:.4f} s: "
          f"{int(last['n_active'])} particles, kinetic energy {last['kinetic_energy_j']:.3g} J, "
          f"{int(last['contacts'])} particle contacts, {int(last['wall_contacts'])} wall contacts")

    with h5py.File(run / "02_discharge" / "trajectory.h5", "r") as f:
        print("trajectory.h5 datasets: " + ", ".join(
            f"{g}/{name} {f[g][name].shape}" for g in ("static", "frames") for name in f[g]))
        status = f["frames/status"][-1]
        print(f"last frame at t = {f['frames/time'][-1]:.4f} s: {int((status == 2).sum())} of "
              f"{status.size} particles discharged")

    again = polysq("run", path)                # both stages are done: skipped
    assert again.stderr.count("skipped") == 2, again.stderr
    return run


if __name__ == "__main__":
    main()
