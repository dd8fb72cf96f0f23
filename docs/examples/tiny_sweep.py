"""Run a tiny sweep (two hopper angles) and read its report.

    .venv/bin/python docs/examples/tiny_sweep.py [--out DIR] [--jobs N]

1. Copy docs/examples/tiny_sweep.yaml and its base case tiny_case.yaml into DIR, with the sweep's
   output folder set to DIR/sweeps.
2. ``polysq sweep --dry-run`` lists the cases; ``polysq sweep`` runs them, N at a time (one
   ``polysq run`` process each, one numba thread each by default on 2 cores).
3. ``polysq report`` writes DIR/sweeps/tiny-sweep/report/: flow_rates.csv (one row per case)
   and the figures (discharged mass against time; Q* against the hopper angle).
4. Read flow_rates.csv and sweep.json from Python.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pandas as pd
import yaml

from polysq_cli.config.load import load_yaml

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


def copy_sweep(out: Path) -> Path:
    """tiny_sweep.yaml and tiny_case.yaml in ``out``; the sweep writes to out/sweeps."""
    shutil.copy(EXAMPLES / "tiny_case.yaml", out / "tiny_case.yaml")
    data = load_yaml((EXAMPLES / "tiny_sweep.yaml").read_text(encoding="utf-8"))
    data["output"]["directory"] = str(out / "sweeps")
    path = out / "tiny_sweep.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def main(argv=None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None,
                        help="folder for the sweep and its runs (default: a new temporary folder)")
    parser.add_argument("--jobs", type=int, default=2, help="cases run at once (default 2)")
    args = parser.parse_args(argv)
    out = (args.out or Path(tempfile.mkdtemp(prefix="polysq-tiny-sweep-"))).resolve()
    out.mkdir(parents=True, exist_ok=True)

    path = copy_sweep(out)
    polysq("sweep", path, "--dry-run")
    polysq("sweep", path, "--jobs", args.jobs, "--quiet")
    folder = out / "sweeps" / "tiny-sweep"
    polysq("report", folder)

    state = json.loads((folder / "sweep.json").read_text())
    print(f"sweep.json: {state['counts']}")
    table = pd.read_csv(folder / "report" / "flow_rates.csv")
    columns = ["case", "status", "base_angle_deg", "shape", "n_particles", "q_star_kg_s", "r2",
               "discharged_fraction"]
    print(table[columns].to_string(index=False))
    figures = sorted(p.name for p in (folder / "report").glob("*.png"))
    print(f"figures: {', '.join(figures)}")
    return folder


if __name__ == "__main__":
    main()
