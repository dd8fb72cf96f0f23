"""`polysq run` end to end on a tiny case: physics of the outputs, reruns, kill and resume."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest

from polysq_cli.config import load_case
from polysq_cli.geometry.mesh import orifice_z
from polysq_cli.pipeline.runner import run_case
from polysq_cli.state.particles import ACTIVE, DISCHARGED

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "tests" / "data" / "tiny_spheres.yaml"


def case_in(tmp_path, name="t.yaml"):
    text = TINY.read_text().replace("directory: runs", f"directory: {tmp_path / 'runs'}")
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("run")
    path = case_in(tmp)
    case, _ = load_case(path)
    results = run_case(case)
    folder = next((tmp / "runs").iterdir())
    return case, results, folder


def test_stages_finish_and_outputs_exist(finished):
    case, results, folder = finished
    assert [r.finished for r in results] == ["settled", "discharged"]
    for f in ("config.resolved.yaml", "manifest.json", "01_packing/trajectory.h5",
              "01_packing/series.csv", "01_packing/done.json", "02_discharge/discharge.csv",
              "02_discharge/summary.json", "02_discharge/trajectory.h5"):
        assert (folder / f).exists(), f
    assert not (folder / "01_packing" / "checkpoint.h5").exists()


def test_mass_is_conserved_and_the_curve_never_decreases(finished):
    case, results, folder = finished
    d = pd.read_csv(folder / "02_discharge" / "discharge.csv")
    assert list(d.columns) == ["time_s", "discharged_mass_kg", "discharged_fraction",
                               "n_discharged"]
    assert np.all(np.diff(d["discharged_mass_kg"]) >= 0)
    assert np.all(np.diff(d["time_s"]) > 0)
    with h5py.File(folder / "02_discharge" / "trajectory.h5") as f:
        status = f["frames/status"][-1]
        mass = f["static/mass"][:]
    inserted = mass.sum()
    remaining = mass[status == ACTIVE].sum()
    discharged = mass[status == DISCHARGED].sum()
    assert discharged + remaining == pytest.approx(inserted, rel=1e-12)
    summary = json.loads((folder / "02_discharge" / "summary.json").read_text())
    assert summary["discharged_mass_kg"] == pytest.approx(discharged, rel=1e-12)
    assert d["discharged_mass_kg"].iloc[-1] == pytest.approx(discharged, rel=1e-12)
    assert summary["discharged_fraction"] >= 0.95 - 1e-12 and not summary["jammed"]
    assert summary["q_star_kg_s"] > 0 and summary["r2"] > 0.9


def test_no_particle_passes_the_gate_and_the_bed_is_at_rest(finished):
    case, results, folder = finished
    z_gate = orifice_z(case.geometry)
    with h5py.File(folder / "01_packing" / "trajectory.h5") as f:
        pos = f["frames/pos"][:]
        status = f["frames/status"][:]
    inside = status == ACTIVE
    assert np.all(pos[..., 2][inside] > z_gate)
    series = pd.read_csv(folder / "01_packing" / "series.csv")
    last = series.iloc[-1]
    stop = case.stages[0].stop
    assert last["n_waiting"] == 0 and last["n_active"] == 60
    assert last["kinetic_energy_j"] / last["n_active"] < stop.kinetic_energy_per_particle
    assert last["max_speed_m_s"] < stop.max_speed
    assert series["newton_failures"].iloc[-1] == 0


def test_a_second_run_does_no_simulation_work(finished):
    case, results, folder = finished
    before = (folder / "02_discharge" / "discharge.csv").read_bytes()
    t = time.perf_counter()
    again = run_case(case)
    assert all(r.skipped for r in again)
    assert time.perf_counter() - t < 5.0
    assert (folder / "02_discharge" / "discharge.csv").read_bytes() == before


def test_kill_and_resume_gives_the_uninterrupted_outputs(finished, tmp_path):
    """kill -9 in the middle of packing, rerun: every output equals the uninterrupted run's."""
    case, results, folder = finished
    path = case_in(tmp_path)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "polysq_cli", "run", str(path), "--quiet"],
                            cwd=tmp_path, env=env)
    # Generous: on a loaded machine (the suite beside a benchmark) the child once took over
    # 120 s to its first checkpoint.
    deadline = time.time() + 600

    def checkpoint():
        return list((tmp_path / "runs").glob("*/01_packing/checkpoint.h5")) \
            if (tmp_path / "runs").exists() else []

    while time.time() < deadline and not checkpoint() and proc.poll() is None:
        time.sleep(0.05)
    assert checkpoint(), f"no packing checkpoint (run exited with {proc.poll()})"
    run_dir = checkpoint()[0].parents[1]
    time.sleep(0.5)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (run_dir / "01_packing" / "checkpoint.h5").exists()
    assert not (run_dir / "01_packing" / "done.json").exists()
    out = subprocess.run([sys.executable, "-m", "polysq_cli", "run", str(path), "--quiet"],
                         cwd=tmp_path, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    for rel in ("01_packing/series.csv", "02_discharge/series.csv",
                "02_discharge/discharge.csv"):
        assert (run_dir / rel).read_bytes() == (folder / rel).read_bytes(), rel
    for rel in ("01_packing/trajectory.h5", "02_discharge/trajectory.h5"):
        with h5py.File(run_dir / rel) as a, h5py.File(folder / rel) as b:
            for key in ("time", "pos", "quat", "vel", "omega", "status"):
                assert np.array_equal(a["frames"][key][:], b["frames"][key][:]), (rel, key)
    sa = json.loads((run_dir / "02_discharge" / "summary.json").read_text())
    sb = json.loads((folder / "02_discharge" / "summary.json").read_text())
    for key in ("q_star_kg_s", "r2", "discharged_mass_kg", "steps"):
        assert sa[key] == sb[key]
    shutil.rmtree(tmp_path / "runs")
