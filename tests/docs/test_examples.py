"""The scripts of docs/examples/ run and do what the user guide says they do.

Together they are the guide's steps after installation: write a new case with another hopper and
shape and validate it (new_case.py), run a tiny case and read its outputs (run_tiny_case.py),
run a tiny sweep and read its report (tiny_sweep.py), draw the shape pictures
(render_presets.py). Each runs as a user would run it, in a subprocess, writing only into a
temporary folder. One numba thread each: on a shared machine numba's spinning threads make small
runs many times slower (docs/performance.md).
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import h5py
import jsonschema
import pandas as pd
import pytest

from polysq_cli.api import PRESET_NAMES
from polysq_cli.config import CaseError, load_case
from polysq_cli.config.load import load_yaml

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "docs" / "examples"
OUTPUTS_DOC = (ROOT / "docs" / "outputs.md").read_text(encoding="utf-8")
SWEEPS_DOC = (ROOT / "docs" / "sweeps.md").read_text(encoding="utf-8")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
MAX_PNG_BYTES = 100 * 1024


def run_example(script: str, tmp_path: Path, *args) -> str:
    """Run docs/examples/SCRIPT --out TMP/out from TMP; return its stdout (fails with its
    output when the exit code is not 0)."""
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, str(EXAMPLES / script), "--out",
                           str(tmp_path / "out"), *map(str, args)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"{script} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def documented(name: str, text: str) -> bool:
    return f"`{name}`" in text or f"`/static/{name}`" in text or f"`/frames/{name}`" in text


def test_new_case_writes_a_valid_case_with_another_hopper_and_shape(tmp_path):
    out = run_example("new_case.py", tmp_path)
    path = tmp_path / "out" / "hopper45-blocky.yaml"
    case, warnings = load_case(path)
    quick, _ = load_case(ROOT / "configs" / "quickstart.yaml")
    assert case.geometry.hopper.base_angle_deg == 45.0 != quick.geometry.hopper.base_angle_deg
    assert case.species[0].shape != quick.species[0].shape
    assert case.species[0].shape.rx == (1.0, 0.6) and case.species[0].shape.blockiness == 4
    assert "$ polysq validate" in out and "polysq" in out and "hopper45-blocky" in out
    assert "shape class polysq" in out and "base angle 45 deg" in out
    # The modeline points at the committed schema, and the file passes it.
    first = path.read_text(encoding="utf-8").splitlines()[0]
    schema_path = Path(first.split("$schema=", 1)[1])
    assert first.startswith("# yaml-language-server: $schema=") and schema_path.is_file()
    schema = json.loads(schema_path.read_text(encoding="utf-8"))
    jsonschema.Draft7Validator(schema).validate(load_yaml(path.read_text(encoding="utf-8")))
    # The deliberate mistake: refused with one line naming the key.
    with pytest.raises(CaseError) as info:
        load_case(tmp_path / "out" / "broken.yaml")
    assert len(info.value.lines) == 1 and "base_angle_deg = 90.0" in info.value.lines[0]
    assert info.value.lines[0] in out


def test_run_tiny_case_runs_and_reads_every_output(tmp_path):
    out = run_example("run_tiny_case.py", tmp_path)
    run = Path(re.search(r"^run folder: (.+)$", out, re.M).group(1))
    assert run.is_dir() and (tmp_path / "out") in run.parents
    summary = json.loads((run / "02_discharge" / "summary.json").read_text())
    assert summary["finished"] == "discharged" and summary["q_star_kg_s"] > 0
    assert f"Q* = {summary['q_star_kg_s']:.5g} kg/s" in out
    curve = pd.read_csv(run / "02_discharge" / "discharge.csv")
    assert curve["discharged_mass_kg"].iloc[-1] == pytest.approx(summary["discharged_mass_kg"])
    # The rerun found both stages done.
    assert "packing: done earlier (settled), skipped" in out
    assert "discharge: done earlier (discharged), skipped" in out

    # docs/outputs.md names every column, key and dataset that the run wrote.
    names = set()
    for stage in ("01_packing", "02_discharge"):
        names |= set(pd.read_csv(run / stage / "series.csv").columns)
        names |= set(json.loads((run / stage / "done.json").read_text()))
        with h5py.File(run / stage / "trajectory.h5", "r") as f:
            names |= set(f.attrs) | set(f["static"]) | set(f["frames"])
    names |= set(curve.columns) | set(summary)
    manifest = json.loads((run / "manifest.json").read_text())
    names |= set(manifest) | {k for st in manifest["stages"] for k in st}
    missing = sorted(n for n in names if not documented(n, OUTPUTS_DOC))
    assert not missing, f"docs/outputs.md does not describe {missing}"
    for f in ("config.resolved.yaml", "run.log", "final.h5"):
        assert f in OUTPUTS_DOC


def test_tiny_sweep_runs_and_its_report_is_read(tmp_path):
    out = run_example("tiny_sweep.py", tmp_path)
    folder = tmp_path / "out" / "sweeps" / "tiny-sweep"
    table = pd.read_csv(folder / "report" / "flow_rates.csv")
    assert len(table) == 2 and set(table["status"]) == {"done"}
    assert sorted(table["base_angle_deg"]) == [45.0, 60.0]
    assert all(q > 0 and math.isfinite(q) for q in table["q_star_kg_s"])
    assert set(table["n_particles"]) == {25}
    for fig in ("discharged_mass.png", "q_star_vs_angle.png"):
        assert (folder / "report" / fig).stat().st_size > 0
    assert "q_star_kg_s" in out and "tiny-sweep-002" in out
    state = json.loads((folder / "sweep.json").read_text())
    assert state["counts"]["done"] == 2
    # docs/sweeps.md names every column of the table and every key of sweep.json.
    columns = set(table.columns) - set(state["parameters"])
    keys = set(state) | set(state["counts"]) | {k for c in state["cases"] for k in c}
    missing = sorted(n for n in columns | keys if f"`{n}`" not in SWEEPS_DOC)
    assert not missing, f"docs/sweeps.md does not describe {missing}"


def test_render_presets_draws_every_preset_small(tmp_path):
    out = run_example("render_presets.py", tmp_path)
    made = {p.name: p for p in (tmp_path / "out").iterdir()}
    expected = {f"preset_{name}.png" for name in PRESET_NAMES} | {"blockiness.png"}
    assert set(made) == expected
    for name, path in made.items():
        data = path.read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) < MAX_PNG_BYTES, (name, len(data))
        assert name in out
    # The committed pictures are the same set, each as small.
    committed = {p.name: p.stat().st_size for p in (ROOT / "docs" / "img").glob("*.png")}
    assert set(committed) == expected
    assert all(size < MAX_PNG_BYTES for size in committed.values()), committed
