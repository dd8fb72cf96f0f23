"""`polysq sweep` stopped by SIGTERM (a batch scheduler, `kill`) behaves like Ctrl-C (SIGINT):
the case processes are stopped and reaped (none is left running, orphaned), the cases are
marked pending in sweep.json, the sweep says how to resume and exits with code 130, and a rerun
resumes the stopped cases from their checkpoints. Before, SIGTERM killed the coordinator at
once (exit -15) and left its `polysq run` children running."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from tests.reliability._common import MINI, polysq, popen

SWEEP = """name: sig
base: base.yaml
grid: {seed: [5, 6]}
output: {directory: out}
"""


def _children(parent: int) -> list[int]:
    """PIDs of the live `polysq_cli run` processes whose parent is ``parent``."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            cmdline = (stat.parent / "cmdline").read_bytes().split(b"\0")
        except (OSError, IndexError):
            continue
        if int(fields[1]) == parent and b"run" in cmdline and b"polysq_cli" in cmdline:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signalled_sweep_stops_its_cases_and_resumes(tmp_path, sig):
    # Packing runs its full max_time (1 s simulated, a few s of wall time), so that both cases
    # are seen packing at once: a stage's checkpoint is removed when the stage ends, and the
    # mini case's packing comes to rest in well under a second once the kernels are fast.
    stop = "max_time: 0.3, kinetic_energy_per_particle: 1.0e-7, max_speed: 0.03"
    mini = MINI.read_text()
    assert mini.count(stop) == 1
    endless = "max_time: 1.0, kinetic_energy_per_particle: 1.0e-30, max_speed: 1.0e-12"
    (tmp_path / "base.yaml").write_text(mini.replace(stop, endless))
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(SWEEP)
    folder = tmp_path / "out" / "sig"
    proc = popen("sweep", sweep, "--jobs", "2", "--threads", "1", "--quiet", cwd=tmp_path,
                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    children: list[int] = []
    try:
        deadline = time.time() + 120
        while time.time() < deadline:
            assert proc.poll() is None, proc.communicate()
            if len(list(folder.glob("*/01_packing/checkpoint.h5"))) == 2:
                break
            time.sleep(0.02)
        children = _children(proc.pid)
        assert len(children) == 2, children
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130, err
        assert "interrupted; rerun `polysq sweep" in err and "Traceback" not in err, err
        assert not [pid for pid in children if _alive(pid)], "case processes left running"
    finally:
        for pid in children:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
    state = json.loads((folder / "sweep.json").read_text())
    assert state["counts"] == {"pending": 2, "running": 0, "done": 0, "failed": 0}, state
    assert all("interrupted" in c["error"] for c in state["cases"]), state
    again = polysq("sweep", sweep, "--jobs", "2", "--threads", "1", "--quiet", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    state = json.loads((folder / "sweep.json").read_text())
    assert state["counts"]["done"] == 2, state
    resumed = 0
    for case in state["cases"]:
        log = (folder / case["folder"] / "run.log").read_text()
        # A case resumes its stopped stage from its checkpoint. One whose packing ended in the
        # moment between the two checkpoints being seen and the signal reaching it (its
        # discharge then had no checkpoint yet) skips the finished packing instead: nothing
        # finished is run again either way.
        assert "resuming from checkpoint.h5" in log or "done earlier" in log, log
        resumed += "resuming from checkpoint.h5" in log
        assert case["q_star_kg_s"] is not None and case["q_star_kg_s"] > 0
    assert resumed >= 1, "no case resumed from a checkpoint"
