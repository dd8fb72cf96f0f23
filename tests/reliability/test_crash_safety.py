"""Crash safety of `polysq run` (issue 8, part 4), on the real CLI in subprocesses.

* kill -9 at moments drawn from a seeded RNG in both stages (a random time after start, while
  it resumes; after a random number of series rows; right after a checkpoint write starts;
  right after the final state's write starts), then rerun: after every kill each current .h5
  opens and reads, each .csv parses completely, the lock is free; the finished run equals an
  uninterrupted one (CSVs byte for byte, trajectories, final states, Q*);
* damaged or foreign checkpoints (truncated, random bytes, flipped bytes, another case's) and a
  damaged final state are refused with one line and exit code 2, and nothing in the run folder
  changes; a damaged current checkpoint with a good previous one resumes from that;
* two `polysq run` on one run folder: the second gets one line and a non-zero exit, the first
  finishes with the outputs of a lone run.

The case (tests/reliability/mini_spheres.yaml) runs in about 3 s on one thread.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from tests.reliability._common import (STAGES, assert_same_outputs, check_run_folder,
                                       leftovers, mini_case, polysq, popen, run_folder,
                                       snapshot, stderr_lines)

@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """An uninterrupted run of the mini case: its run folder."""
    root = tmp_path_factory.mktemp("reference")
    case = mini_case(root)
    out = polysq("run", case, "--quiet", cwd=root)
    assert out.returncode == 0, out.stderr
    folder = run_folder(root)
    assert [p.name for p in sorted(folder.glob("0*_*"))] == list(STAGES)
    assert leftovers(folder) == []
    return folder


def series_rows(folder: Path, stage: str) -> int:
    return (folder / stage / "series.csv").read_bytes().count(b"\n") - 1


# -- kill -9 at chosen moments ------------------------------------------------------------------
@dataclass(frozen=True)
class Moment:
    """When to kill: ``kind`` "startup" (``value`` s after the process starts), "start" (as
    soon as this process writes the first file of the stage: creating or resuming its
    outputs), "rows" (once the stage's series.csv, rewritten by this process, has ``value``
    rows), "checkpoint" (as soon as the ``value``-th checkpoint write of this process in the
    stage has started: its temporary file exists) or "final" (as soon as the write of the
    stage's final.h5 started)."""

    stage: str
    kind: str
    value: float = 0.0


def draw_moments(seed: int, ref: Path, per_stage: int) -> list[Moment]:
    """``per_stage`` moments in each stage, in the order a run reaches them: the packing a
    startup kill, the discharge the start of its files, each stage one checkpoint write and
    its final write, the rest after random numbers of rows (at least 4 rows apart, so each
    needs new progress)."""
    rng = np.random.default_rng(seed)
    out = []
    for stage in STAGES:
        if stage == STAGES[0]:
            out.append(Moment(stage, "startup", float(rng.uniform(0.2, 1.5))))
        else:
            out.append(Moment(stage, "start"))
        total = series_rows(ref, stage)
        n_rows = per_stage - 3
        picks = np.sort(rng.choice(np.arange(2, total - 2), size=max(n_rows, 0), replace=False))
        rows = [int(picks[0])] if len(picks) else []
        for r in picks[1:]:
            rows.append(max(int(r), rows[-1] + 4))
        events = [Moment(stage, "rows", r) for r in rows if r < total - 1]
        spot = int(rng.integers(0, len(events) + 1))
        events.insert(spot, Moment(stage, "checkpoint", float(rng.integers(1, 3))))
        out += events + [Moment(stage, "final")]
    return out


def _stage_files(run_root: Path, stage: str) -> list[str]:
    names = []
    for d in run_root.glob(f"*/{stage}"):
        names += [p.name for p in d.iterdir()]
    return names


def _wrote_in_stage(runs: Path, stage: str, since_ns: int) -> bool:
    for d in runs.glob(f"*/{stage}"):
        for p in d.iterdir():
            try:
                if p.stat().st_mtime_ns >= since_ns:
                    return True
            except FileNotFoundError:
                pass
    return False


def kill_at(case: Path, cwd: Path, moment: Moment, timeout: float = 90.0,
            poll: float = 0.001) -> dict:
    """Start `polysq run`, SIGKILL it at ``moment``; what was there when it died."""
    runs = cwd / "runs"
    started_ns = time.time_ns()
    t0 = time.perf_counter()
    proc = popen("run", case, "--quiet", cwd=cwd, stdout=subprocess.DEVNULL,
                 stderr=subprocess.PIPE, text=True)
    seen_tmp = 0
    was_tmp = False
    how = "missed"
    while time.perf_counter() - t0 < timeout:
        if proc.poll() is not None:
            # Only a loaded machine lets a run slip past the moment and its fallback.
            assert proc.returncode == 0, f"the run failed before {moment}: {proc.stderr.read()}"
            proc.stderr.close()
            return dict(moment=moment, how="run ended first", temporaries=[],
                        wall=time.perf_counter() - t0)
        names = _stage_files(runs, moment.stage) if runs.exists() else []
        if moment.kind == "startup":
            hit = time.perf_counter() - t0 >= moment.value
        elif moment.kind == "start":
            hit = _wrote_in_stage(runs, moment.stage, started_ns)
        elif "done.json" in names:
            hit, how = True, "stage ended first"  # kill right after the stage instead
        elif moment.kind == "rows":
            hit = False
            for series in runs.glob(f"*/{moment.stage}/series.csv"):
                try:
                    fresh = series.stat().st_mtime_ns >= started_ns
                    hit = fresh and series.read_bytes().count(b"\n") - 1 >= moment.value
                except FileNotFoundError:
                    pass
        elif moment.kind == "checkpoint":
            tmp = any(n.startswith(".checkpoint.h5.") and n.endswith(".tmp") for n in names)
            if tmp and not was_tmp:
                seen_tmp += 1
            was_tmp = tmp
            hit = tmp and seen_tmp >= moment.value
        else:  # "final"
            hit = any(n.startswith(".final.h5.") and n.endswith(".tmp") for n in names)
        if hit:
            proc.kill()
            proc.wait(timeout=30)
            proc.stderr.close()
            if how == "missed":
                how = "hit"
            tmps = [n for n in _stage_files(runs, moment.stage) if n.endswith(".tmp")]
            return dict(moment=moment, how=how, temporaries=tmps,
                        wall=time.perf_counter() - t0)
        time.sleep(poll)
    proc.kill()
    raise AssertionError(f"{moment} not reached in {timeout} s")


def kill_and_resume(tmp_path: Path, reference: Path, moments: list[Moment]) -> list[dict]:
    case = mini_case(tmp_path)
    log = []
    for moment in moments:
        event = kill_at(case, tmp_path, moment)
        log.append(event)
        if (tmp_path / "runs").exists():
            folder = run_folder(tmp_path)
            rows = check_run_folder(folder)
            # Nothing a killed run leaves is ever "done" while it is not.
            for stage in STAGES:
                if (folder / stage / "done.json").exists():
                    assert (folder / stage / "final.h5").exists()
            event["rows"] = rows
    out = polysq("run", case, "--quiet", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "Traceback" not in out.stderr
    folder = run_folder(tmp_path)
    assert folder.name == reference.name
    assert_same_outputs(folder, reference)
    assert leftovers(folder) == [], "checkpoints or temporaries left after the run finished"
    manifest = json.loads((folder / "manifest.json").read_text())
    assert [s["name"] for s in manifest["stages"]] == ["packing", "discharge"]
    return log


def _summarise(log: list[dict]) -> str:
    return "\n".join(f"{e['moment']}: {e['how']} after {e['wall']:.2f} s, temporaries "
                     f"{e['temporaries']}" for e in log)


def test_kill_9_at_random_moments_of_both_stages_then_resume(tmp_path, reference):
    moments = draw_moments(seed=8, ref=reference, per_stage=4)
    assert {m.stage for m in moments} == set(STAGES)
    log = kill_and_resume(tmp_path, reference, moments)
    report = _summarise(log)
    # The kills did land where they were meant to: inside a checkpoint write (its temporary
    # file outlived the process) and inside the discharge stage.
    assert any(e["moment"].kind == "checkpoint" and e["how"] == "hit"
               and any(t.startswith(".checkpoint.h5.") for t in e["temporaries"])
               for e in log), report
    assert any(e["moment"].stage == STAGES[1] and e["how"] == "hit" for e in log), report


@pytest.mark.parametrize("stage", STAGES)
def test_kill_9_while_a_stage_creates_its_files(tmp_path, reference, stage):
    """Regression: trajectory.h5 and series.csv used to be created in place, and a kill at this
    moment left an unreadable trajectory.h5 (HDF5 header half written) or an empty series.csv
    as the current file in about half of the tries."""
    base = tmp_path / "base"
    shutil.copytree(reference.parents[1], base)
    shutil.rmtree(run_folder(base) / STAGES[1])  # the packing is done: the discharge starts
    if stage == STAGES[0]:
        shutil.rmtree(base / "runs")
    for trial in range(4):
        work = tmp_path / f"try{trial}"
        shutil.copytree(base, work)
        event = kill_at(work / "case.yaml", work, Moment(stage, "start"), poll=0.0002)
        assert event["how"] == "hit", event
        folder = run_folder(work)
        check_run_folder(folder)
        assert not (folder / stage / "done.json").exists()
        shutil.rmtree(work)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_kill_9_at_many_random_moments(tmp_path, reference, seed):
    kill_and_resume(tmp_path, reference, draw_moments(seed=seed, ref=reference, per_stage=8))


# -- damaged and foreign checkpoints ------------------------------------------------------------
@pytest.fixture(scope="module")
def interrupted(tmp_path_factory) -> Path:
    """A mini case killed in its packing after at least two checkpoints (checkpoint.h5 and
    checkpoint.h5.prev exist): the folder holding the case file and runs/."""
    root = tmp_path_factory.mktemp("interrupted")
    case = mini_case(root)
    proc = popen("run", case, "--quiet", cwd=root, stdout=subprocess.DEVNULL,
                 stderr=subprocess.DEVNULL)
    deadline = time.time() + 90
    prev = None
    while time.time() < deadline and proc.poll() is None:
        found = list(root.glob("runs/*/01_packing/checkpoint.h5.prev"))
        if found:
            prev = found[0]
            break
        time.sleep(0.002)
    proc.kill()
    proc.wait()
    assert prev is not None, "no second checkpoint before the run ended"
    folder = prev.parents[1]
    assert not (folder / "01_packing" / "done.json").exists()
    check_run_folder(folder)
    return root


def _copy(src: Path, dst: Path) -> tuple[Path, Path]:
    shutil.copytree(src, dst)
    return dst / "case.yaml", run_folder(dst)


def _foreign_checkpoint(path: Path) -> None:
    """A real checkpoint of another case (the mini case with another seed)."""
    from polysq_cli.config import load_case
    from polysq_cli.engine.scene import scene_from_case
    from polysq_cli.io.checkpoint import save_checkpoint
    from polysq_cli.pipeline.runner import stage_hashes
    from polysq_cli.pipeline.stages import Counters

    other = mini_case(path.parent / "other", replace={"seed: 5": "seed: 6"})
    case, _ = load_case(other)
    save_checkpoint(path, scene_from_case(case), config_hash=stage_hashes(case)[0],
                    stage="packing", rng=np.random.default_rng(6), counters=Counters().as_dict())
    shutil.rmtree(path.parent / "other")


def _damage(path: Path, kind: str) -> None:
    raw = path.read_bytes()
    if kind == "truncated":
        path.write_bytes(raw[: len(raw) // 2])
    elif kind == "random-bytes":
        path.write_bytes(np.random.default_rng(0).integers(0, 256, len(raw), np.uint8).tobytes())
    elif kind == "flipped-bytes":  # inside the data: only the checksums can tell
        data = bytearray(raw)
        for k in range(len(data) // 2, len(data) // 2 + 64):
            data[k] ^= 0x5A
        path.write_bytes(bytes(data))
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "foreign":
        path.unlink()
        _foreign_checkpoint(path)
    else:
        raise ValueError(kind)


@pytest.mark.parametrize("kind", ["truncated", "random-bytes", "flipped-bytes", "empty",
                                  "foreign"])
def test_a_bad_checkpoint_is_refused_with_one_line(tmp_path, interrupted, kind):
    case, folder = _copy(interrupted, tmp_path / "run")
    ckpt = folder / "01_packing" / "checkpoint.h5"
    (folder / "01_packing" / "checkpoint.h5.prev").unlink()
    _damage(ckpt, kind)
    before = snapshot(folder)
    out = polysq("run", case, "--quiet", cwd=case.parent)
    assert out.returncode == 2, out
    lines = stderr_lines(out)
    assert len(lines) == 1, out.stderr
    assert "Traceback" not in out.stderr + out.stdout
    named = f"{folder.name}/01_packing/checkpoint.h5"  # as the case names it: relative
    assert named in lines[0] and "--force" in lines[0], lines[0]
    want = {"foreign": "belongs to config"}.get(kind, "checkpoint")
    assert want in lines[0], lines[0]
    assert snapshot(folder) == before, "a refused checkpoint must leave the run folder as it was"


def test_following_the_advice_after_a_refusal_gives_the_lone_run(tmp_path, interrupted,
                                                                 reference):
    case, folder = _copy(interrupted, tmp_path / "run")
    _damage(folder / "01_packing" / "checkpoint.h5", "truncated")
    _damage(folder / "01_packing" / "checkpoint.h5.prev", "random-bytes")
    out = polysq("run", case, "--quiet", cwd=case.parent)
    assert out.returncode == 2 and len(stderr_lines(out)) == 1, out.stderr
    assert "checkpoint.h5 and checkpoint.h5.prev" in out.stderr, out.stderr
    for name in ("checkpoint.h5", "checkpoint.h5.prev"):
        (folder / "01_packing" / name).unlink()
    out = polysq("run", case, "--quiet", cwd=case.parent)
    assert out.returncode == 0, out.stderr
    assert_same_outputs(folder, reference)


def test_a_damaged_current_checkpoint_falls_back_to_the_previous(tmp_path, interrupted,
                                                                 reference):
    case, folder = _copy(interrupted, tmp_path / "run")
    _damage(folder / "01_packing" / "checkpoint.h5", "truncated")
    out = polysq("run", case, cwd=case.parent)  # not quiet: the warning is shown
    assert out.returncode == 0, out.stderr
    warnings = [ln for ln in stderr_lines(out) if ln.startswith("warning:")]
    assert len(warnings) == 1 and "previous checkpoint" in warnings[0], out.stderr
    assert "Traceback" not in out.stderr
    assert_same_outputs(folder, reference)


@pytest.mark.parametrize("kind", ["truncated", "foreign"])
def test_a_bad_final_state_of_a_done_stage_is_refused(tmp_path, reference, kind):
    shutil.copytree(reference.parents[1], tmp_path / "run")
    case, folder = tmp_path / "run" / "case.yaml", run_folder(tmp_path / "run")
    final = folder / "01_packing" / "final.h5"
    _damage(final, kind)
    before = snapshot(folder)
    out = polysq("run", case, "--quiet", cwd=case.parent)
    assert out.returncode == 2, out
    (line,) = stderr_lines(out)
    assert f"{folder.name}/01_packing/final.h5" in line and "done.json" in line, line
    assert "Traceback" not in out.stderr
    assert snapshot(folder) == before


# -- two runs, one folder -----------------------------------------------------------------------
def test_a_second_run_on_the_same_folder_is_refused_and_the_first_is_unharmed(tmp_path,
                                                                               reference):
    case = mini_case(tmp_path)
    first = popen("run", case, "--quiet", cwd=tmp_path, stdout=subprocess.DEVNULL,
                  stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 90
    while time.time() < deadline and not list(tmp_path.glob("runs/*/01_packing/series.csv")):
        assert first.poll() is None, first.stderr.read()
        time.sleep(0.01)
    # Paused, the first run keeps its lock however slow the second is to start.
    first.send_signal(signal.SIGSTOP)
    try:
        second = polysq("run", case, "--quiet", cwd=tmp_path, timeout=60)
    finally:
        first.send_signal(signal.SIGCONT)
    assert first.poll() is None, "the first run ended before the second tried: no overlap"
    assert second.returncode != 0
    (line,) = stderr_lines(second)
    assert "another polysq run is using this run folder" in line, line
    assert "Traceback" not in second.stderr
    _, err = first.communicate(timeout=120)
    assert first.returncode == 0, err
    assert_same_outputs(run_folder(tmp_path), reference)


# -- the state a writer killed in an HDF5 flush can leave -----------------------------------------
def test_a_trajectory_with_one_dataset_a_frame_longer_reads_as_its_complete_frames(tmp_path):
    """Observed after kill -9 in a flush: ``time`` one frame longer than ``pos`` (HDF5 writes the
    datasets' new lengths in its own order). Readers and a resume see the complete frames only.
    """
    import h5py

    from polysq_cli.io.trajectory import TrajectoryWriter, read_trajectory

    path = tmp_path / "trajectory.h5"
    rng = np.random.default_rng(1)
    frames = [(0.1 * k, rng.normal(size=(4, 3)), rng.normal(size=(4, 4)),
               rng.normal(size=(4, 3)), rng.normal(size=(4, 3)), np.zeros(4)) for k in range(1, 6)]
    with TrajectoryWriter(path, {"mass": np.ones(4)}, 4) as w:
        for fr in frames:
            w.append(*fr)
    with h5py.File(path, "r+") as f:  # the torn state: time has a sixth entry, nothing else
        f["frames/time"].resize(6, axis=0)
        f["frames/time"][5] = 0.6
    t = read_trajectory(path)
    assert len(t["time"]) == 5 and all(t[k].shape[0] == 5 for k in ("pos", "quat", "status"))
    with TrajectoryWriter.resume(path, 4, up_to_time=10.0) as w:
        assert w.frames == 5
        w.append(0.6, *frames[0][1:])
    assert len(read_trajectory(path)["time"]) == 6
