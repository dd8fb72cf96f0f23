"""Shared helpers of the reliability tests: the real CLI in a subprocess, integrity checks of a
run folder after a crash, and the comparison of two runs' outputs."""

from __future__ import annotations

import csv
import fcntl
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pandas as pd

from polysq_cli.io.checkpoint import checkpoint_problem
from polysq_cli.io.trajectory import FRAME_FIELDS, read_trajectory
from polysq_cli.pipeline.stages import DISCHARGE_COLUMNS, SERIES_COLUMNS

ROOT = Path(__file__).resolve().parents[2]
MINI = Path(__file__).with_name("mini_spheres.yaml")
STAGES = ("01_packing", "02_discharge")


def env(threads: int = 1) -> dict:
    """The environment of a ``polysq`` child: this checkout first on the path, one numba thread
    (the same in every run compared, and fast on a shared machine)."""
    e = dict(os.environ)
    e["PYTHONPATH"] = str(ROOT) + os.pathsep + e.get("PYTHONPATH", "")
    e["NUMBA_NUM_THREADS"] = str(threads)
    e.pop("PYTHONDONTWRITEBYTECODE", None)
    return e


def polysq_cmd(*args) -> list[str]:
    return [sys.executable, "-m", "polysq_cli", *map(str, args)]


def polysq(*args, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(polysq_cmd(*args), cwd=cwd, env=env(), capture_output=True, text=True,
                          timeout=timeout)


def as_foreground() -> None:
    """``preexec_fn`` of a child that a test interrupts with SIGINT: Ctrl-C reaches it as it
    reaches a command typed at a terminal. A shell script's background job (CI's test runner,
    for one) starts with SIGINT ignored, its children inherit that, and Python then installs no
    handler: the interrupt would be lost and the child run to its end (seen in CI)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def popen(*args, cwd: Path, **kw) -> subprocess.Popen:
    return subprocess.Popen(polysq_cmd(*args), cwd=cwd, env=env(), preexec_fn=as_foreground,
                            **kw)


def stderr_lines(proc) -> list[str]:
    return [ln for ln in proc.stderr.splitlines() if ln.strip()]


def mini_case(folder: Path, name: str = "case.yaml", text: str | None = None,
              replace: dict[str, str] | None = None) -> Path:
    """The mini case written to ``folder/name``; ``replace`` maps old -> new text. Its output
    directory stays ``runs``, relative: run it with ``cwd=folder`` and its run folder is
    ``folder/runs/<case>-<hash8>``, the same name wherever ``folder`` is (so run folders can
    be copied between tests)."""
    text = MINI.read_text() if text is None else text
    for old, new in (replace or {}).items():
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text)
    return path


def run_folder(folder: Path) -> Path:
    (only,) = [p for p in (folder / "runs").iterdir() if p.is_dir()]
    return only


def snapshot(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` with the bytes of its files (None for folders)."""
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(root.rglob("*"))}


# -- integrity of the files a run leaves ---------------------------------------------------------
CSV_COLUMNS = {"series.csv": SERIES_COLUMNS, "discharge.csv": DISCHARGE_COLUMNS}


def check_csv(path: Path) -> int:
    """A complete CSV of the run: header, every line terminated, every field a number; returns
    the number of rows. pandas must read it to the same shape."""
    text = path.read_text(encoding="utf-8")
    assert text.endswith("\n"), f"{path}: last line not terminated (truncated)"
    rows = list(csv.reader(text.splitlines()))
    assert rows[0] == CSV_COLUMNS[path.name], f"{path}: header {rows[0]}"
    for k, row in enumerate(rows[1:], start=2):
        assert len(row) == len(rows[0]), f"{path}:{k}: {len(row)} fields: {row}"
        for field in row:
            float(field)  # numbers only in these files (nan is a number too)
    df = pd.read_csv(path)
    assert df.shape == (len(rows) - 1, len(rows[0])), path
    return len(rows) - 1


def check_h5(path: Path) -> None:
    """Opens with h5py and every dataset reads back (checksums verified where present)."""
    with h5py.File(path, "r") as f:
        names = []
        f.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset)
                     else None)
        for name in names:
            f[name][()]
    if path.name.startswith(("checkpoint.h5", "final.h5")):
        assert checkpoint_problem(path) is None, checkpoint_problem(path)
    if path.name == "trajectory.h5":
        t = read_trajectory(path)
        frames = len(t["time"])
        assert all(t[name].shape[0] == frames for name in FRAME_FIELDS), path
        assert np.all(np.diff(t["time"]) > 0), path


def check_run_folder(folder: Path) -> dict:
    """Everything a killed run left in ``folder`` is readable as the current file: every .h5
    (and .h5.prev) opens and reads, every .csv parses completely, every .json loads, and the
    folder lock is free. Returns {relative path: rows} of the CSVs."""
    rows = {}
    for path in sorted(folder.rglob("*")):
        if not path.is_file() or path.name.startswith("."):
            continue  # temporaries of atomic writes are never the current file
        rel = str(path.relative_to(folder))
        if path.suffix == ".h5" or path.name.endswith(".h5.prev"):
            try:
                check_h5(path)
            except OSError as exc:
                raise AssertionError(f"{rel} cannot be read: {exc}") from None
        elif path.suffix == ".csv":
            rows[rel] = check_csv(path)
        elif path.suffix == ".json":
            json.loads(path.read_text())
    with open(folder / ".lock", "a+") as fh:  # a killed holder has released it
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
    return rows


# -- comparing two runs -------------------------------------------------------------------------
def _frames(path: Path) -> dict:
    with h5py.File(path, "r") as f:
        out = {f"frames/{k}": f["frames"][k][()] for k in f["frames"]}
        out.update({f"static/{k}": f["static"][k][()] for k in f["static"]})
    return out


def _final_state(path: Path) -> dict:
    with h5py.File(path, "r") as f:
        out = {}
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()])
                     if isinstance(obj, h5py.Dataset) else None)
        out["attrs"] = {k: f.attrs[k] for k in ("time", "step", "rng_state", "counters")}
    return out


def assert_same_outputs(got: Path, ref: Path) -> None:
    """The outputs of run folder ``got`` equal those of ``ref``: CSVs byte for byte, every
    trajectory dataset and final state bit for bit, and the summary's fit (not wall times)."""
    for stage in STAGES:
        for name in ("series.csv", "discharge.csv"):
            a, b = got / stage / name, ref / stage / name
            assert a.exists() == b.exists(), (stage, name)
            if b.exists():
                assert a.read_bytes() == b.read_bytes(), f"{stage}/{name} differs"
        fa, fb = _frames(got / stage / "trajectory.h5"), _frames(ref / stage / "trajectory.h5")
        assert fa.keys() == fb.keys()
        for key in fb:
            assert fa[key].dtype == fb[key].dtype and np.array_equal(fa[key], fb[key]), \
                f"{stage}/trajectory.h5 {key} differs"
        sa, sb = _final_state(got / stage / "final.h5"), _final_state(ref / stage / "final.h5")
        assert sa.keys() == sb.keys()
        for key in sb:
            if key == "attrs":
                assert sa[key] == sb[key], f"{stage}/final.h5 attributes differ"
            else:
                assert np.array_equal(sa[key], sb[key]), f"{stage}/final.h5 {key} differs"
        da = json.loads((got / stage / "done.json").read_text())
        db = json.loads((ref / stage / "done.json").read_text())
        for key in ("stage_hash", "finished", "steps", "sim_time_s", "newton_failures"):
            assert da[key] == db[key], (stage, key)
    qa = json.loads((got / "02_discharge" / "summary.json").read_text())
    qb = json.loads((ref / "02_discharge" / "summary.json").read_text())
    for key in ("q_star_kg_s", "window_time_s", "r2", "fit_points", "bed_mass_kg",
                "discharged_mass_kg", "finished", "steps"):
        assert qa[key] == qb[key], f"summary.json {key}: {qa[key]} != {qb[key]}"
    assert qb["q_star_kg_s"] is not None and qb["q_star_kg_s"] > 0


def leftovers(folder: Path) -> list[str]:
    """Files a finished run must not keep: temporaries and checkpoints."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                  if p.name.endswith(".tmp") or p.name.startswith("checkpoint.h5")
                  or p.name.endswith(".prev"))
