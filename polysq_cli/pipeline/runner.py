"""``polysq run``: packing then discharge as checkpointed stages under runs/<case>-<hash8>/.

Layout (DESIGN.md §5)::

    runs/<case>-<hash8>/  config.resolved.yaml  manifest.json  run.log
      01_packing/    trajectory.h5  series.csv  checkpoint.h5  final.h5  done.json
      02_discharge/  trajectory.h5  series.csv  discharge.csv  checkpoint.h5  final.h5
                     summary.json  done.json

A stage is done when its done.json carries its stage hash (its own settings plus everything
upstream, output settings excluded); a rerun skips it, resumes an interrupted stage from its
checkpoint, and reruns stages whose inputs changed.

Crash safety: every file is either replaced atomically (checkpoints, final.h5, done.json,
summary.json, manifest.json, and series.csv / trajectory.h5 when a stage resumes) or appended
to and flushed row by row (series.csv, discharge.csv, trajectory.h5 frames), so a process killed
at any moment leaves readable files; a resume cuts the appended files back to the checkpoint.
Temporary files (``.<name>.*.tmp``) left by a killed process are removed by the next run. A
checkpoint or final state that cannot be used (damaged, of another case or program version) is
refused with one line naming the file (``RunError``) rather than silently replaced.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import math
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from polysq_cli import __version__
from polysq_cli.config.derive import case_rayleigh_time_step
from polysq_cli.config.load import config_hash, resolved, resolved_yaml, run_folder_name
from polysq_cli.config.schema import Case, DischargeStage, PackingStage
from polysq_cli.engine.dispatch import describe as describe_dispatch
from polysq_cli.engine.scene import Scene, scene_from_case
from polysq_cli.geometry.mesh import orifice_z
from polysq_cli.io.checkpoint import (CHECKPOINT_NAME, PREV_SUFFIX, load_checkpoint,
                                      save_checkpoint)
from polysq_cli.io.durable import one_line, write_atomic
from polysq_cli.io.series import SeriesWriter
from polysq_cli.io.trajectory import TrajectoryWriter
from polysq_cli.pipeline.guard import GuardStop, StateGuard
from polysq_cli.pipeline.insertion import Box
from polysq_cli.pipeline.stages import (DISCHARGE_COLUMNS, SERIES_COLUMNS, Counters,
                                        StageWriters, flow_rate, run_discharge, run_packing)
from polysq_cli.state.particles import WAITING


# Diagnostic checkpoint of a guarded stop (beside guard.json), in the stage folder.
GUARD_CHECKPOINT = "guard.h5"


class RunError(Exception):
    """A run that cannot proceed (locked folder, unwritable output, a damaged checkpoint, a bed
    that does not fit): one line for the user."""


def stage_hashes(case: Case) -> list[str]:
    """Hash of each stage: the physics of the case (output and guard settings excluded) and the
    stages up to and including this one."""
    data = resolved(case)
    data.pop("output", None)
    data.pop("guard", None)
    stages = data.pop("stages")
    out = []
    for k in range(len(stages)):
        blob = json.dumps({"case": data, "stages": stages[: k + 1]}, sort_keys=True)
        out.append(hashlib.sha256(blob.encode()).hexdigest())
    return out


@dataclass
class StageResult:
    name: str
    kind: str
    finished: str
    skipped: bool
    resumed: bool
    steps: int
    sim_time: float
    wall_time: float
    summary: dict | None = None
    solver: dict | None = None


@contextlib.contextmanager
def folder_lock(folder: Path):
    """An exclusive lock on the run folder, so two runs cannot write it at once."""
    path = folder / ".lock"
    fh = open(path, "a+")
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.close()
        raise RunError(f"{folder}: another polysq run is using this run folder; wait for it "
                       "or stop it") from None
    try:
        yield
    finally:
        fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
        fh.close()


def _insertion_box(case: Case, stage: PackingStage) -> Box:
    c = case.geometry.container
    return Box(np.array([-c.length / 2, -c.width / 2, stage.insertion.region_bottom * c.height]),
               np.array([c.length / 2, c.width / 2, c.height]))


def _static(scene: Scene) -> dict:
    p = scene.particles
    sh = scene.shapes
    return dict(shape_id=p.shape_id, material_id=p.material_id, mass=p.mass, inertia=p.inertia,
                r_eq=p.r_eq, semi_axes=sh.semi_axes, blockiness=sh.blockiness,
                centroid=sh.centroid, q_principal=sh.q_principal)


def run_case(case: Case, *, force: bool = False, progress=None, log=None) -> list[StageResult]:
    """Run every stage of ``case``; returns one result per stage."""
    root = Path(case.output.directory)
    folder = root / run_folder_name(case)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunError(f"output.directory: cannot create {folder}: {exc.strerror}") from None
    if not os.access(folder, os.W_OK):
        raise RunError(f"output.directory: {folder} is not writable")
    try:
        with folder_lock(folder):
            return _run_locked(case, folder, force, progress, log)
    except OSError as exc:  # disk full, permissions changed under a running case, ...
        where = exc.filename or folder
        raise RunError(f"{where}: {exc.strerror or one_line(exc)}") from None


def _remove_stale_temporaries(folder: Path) -> None:
    """Temporary files of atomic writes (``.<name>.*.tmp``) that a killed process left behind.
    Only called under the folder lock, so no live writer owns them."""
    for tmp in [*folder.glob(".*.tmp"), *folder.glob("[0-9][0-9]_*/.*.tmp")]:
        tmp.unlink(missing_ok=True)


def _manifest_stages(path: Path) -> dict[str, dict]:
    """The per-stage entries of an earlier manifest.json, by stage name ({} when unreadable)."""
    try:
        old = json.loads(path.read_text())
        return {e["name"]: e for e in old.get("stages", []) if isinstance(e, dict) and "name" in e}
    except (OSError, ValueError, AttributeError, TypeError, KeyError):
        return {}


def _log(log, text):
    if log is not None:
        log(text)


def _run_locked(case: Case, folder: Path, force: bool, progress, log) -> list[StageResult]:
    _remove_stale_temporaries(folder)
    write_atomic(folder / "config.resolved.yaml", resolved_yaml(case))
    manifest_path = folder / "manifest.json"
    earlier = _manifest_stages(manifest_path)
    manifest = dict(polysq=__version__, python=platform.python_version(),
                    numpy=np.__version__, config_hash=config_hash(case),
                    started=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                    pair_geometry=describe_dispatch(), stages=[])
    hashes = stage_hashes(case)
    scene = scene_from_case(case)
    results = []
    previous_final: tuple[Path, str, str] | None = None
    for k, stage in enumerate(case.stages):
        sdir = folder / f"{k + 1:02d}_{stage.name}"
        sdir.mkdir(exist_ok=True)
        done_path = sdir / "done.json"
        h = hashes[k]
        if not force and done_path.exists():
            done = _read_done(done_path)
            if done.get("stage_hash") == h:
                try:
                    load_checkpoint(sdir / "final.h5", scene, config_hash=h, stage=stage.name)
                except ValueError as exc:
                    raise RunError(f"{exc}; {sdir.name} is marked done but its final state "
                                   f"cannot be used: delete {done_path} to run the stage again, "
                                   "or rerun with --force") from None
                # A run killed between done.json and the clean-up leaves these behind.
                for name in (CHECKPOINT_NAME, CHECKPOINT_NAME + PREV_SUFFIX,
                             "final.h5" + PREV_SUFFIX):
                    (sdir / name).unlink(missing_ok=True)
                previous_final = (sdir / "final.h5", h, stage.name)
                results.append(StageResult(stage.name, stage.kind, done["finished"], True, False,
                                           done["steps"], done["sim_time_s"], 0.0,
                                           done.get("summary")))
                manifest["stages"].append(earlier.get(stage.name) or dict(
                    name=stage.name, kind=stage.kind, finished=done["finished"],
                    steps=done["steps"], sim_time_s=done["sim_time_s"],
                    wall_time_s=done.get("wall_time_s"), resumed=False))
                _log(log, f"{stage.name}: done earlier ({done['finished']}), skipped")
                continue
        res = _run_stage(case, scene, stage, sdir, h, previous_final, force, progress, log)
        results.append(res)
        previous_final = (sdir / "final.h5", h, stage.name)
        manifest["stages"].append(dict(name=stage.name, kind=stage.kind, finished=res.finished,
                                       steps=res.steps, sim_time_s=res.sim_time,
                                       wall_time_s=res.wall_time, resumed=res.resumed,
                                       **res.solver))
        # Everything downstream must rerun once this stage has run again.
        force = True
    manifest["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    write_atomic(manifest_path, json.dumps(manifest, indent=2))
    return results


def _read_done(path: Path) -> dict:
    """done.json, or {} when it cannot be read (the stage then runs again)."""
    try:
        done = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    keys = ("stage_hash", "finished", "steps", "sim_time_s")
    return done if isinstance(done, dict) and all(k in done for k in keys) else {}


def _resume_point(sdir: Path, scene, h: str, stage: str, log):
    """Restore ``scene`` from the stage's newest usable checkpoint: (rng, counters, path), or
    None when the stage has no checkpoint. The previous checkpoint is used, with a warning, when
    the current one is refused; RunError (one line) when checkpoints exist but none can be used.
    """
    current = sdir / CHECKPOINT_NAME
    previous = sdir / (CHECKPOINT_NAME + PREV_SUFFIX)
    problems: list[str] = []
    for candidate in (current, previous):
        if not candidate.exists():
            continue
        try:
            rng, raw = load_checkpoint(candidate, scene, config_hash=h, stage=stage)
            if not isinstance(raw, dict) or set(raw) - set(Counters().__dict__):
                raise ValueError(f"checkpoint {candidate} has unknown stage counters")
            counters = Counters.from_dict(raw)
        except ValueError as exc:
            problems.append(str(exc))
            continue
        if problems:
            _log(log, f"warning: {problems[0]}; resuming from the previous checkpoint "
                      f"{candidate.name}")
        return rng, counters, candidate
    if problems:
        raise RunError(f"{problems[0]}; refusing to resume {sdir.name} from it: delete "
                       f"{current.name}{' and ' + previous.name if previous.exists() else ''} "
                       "to run the stage again, or rerun with --force")
    return None


def _run_stage(case, scene, stage, sdir: Path, h: str, previous_final, force, progress, log):
    t0 = time.perf_counter()
    rng = np.random.default_rng(case.seed)
    counters = None
    resumed = False
    point = None if force else _resume_point(sdir, scene, h, stage.name, log)
    if point is not None:
        rng, counters, ckpt = point
        resumed = True
        _log(log, f"{stage.name}: resuming from {ckpt.name} at t = {scene.time:.6g} s")
    if counters is None:
        scene_reset = scene_from_case(case)
        scene.__dict__.update(scene_reset.__dict__)
        if previous_final is not None:
            path, h_prev, name_prev = previous_final
            load_checkpoint(path, scene, config_hash=h_prev, stage=name_prev)
        counters = Counters(start_step=scene.step)
        for stale in ("series.csv", "discharge.csv", "trajectory.h5", "summary.json",
                      "done.json", CHECKPOINT_NAME, CHECKPOINT_NAME + PREV_SUFFIX,
                      GUARD_CHECKPOINT, "guard.json"):
            (sdir / stale).unlink(missing_ok=True)
    n = scene.particles.n
    if resumed:
        series = frames = None
        try:
            for name in ("series.csv", "trajectory.h5") + (
                    ("discharge.csv",) if isinstance(stage, DischargeStage) else ()):
                if not (sdir / name).is_file():
                    raise ValueError(f"{sdir / name} is missing")
            series = SeriesWriter.resume(sdir / "series.csv", SERIES_COLUMNS, scene.time)
            frames = TrajectoryWriter.resume(sdir / "trajectory.h5", n, scene.time)
        except ValueError as exc:
            if series is not None:
                series.close()
            raise RunError(f"{exc}; cannot resume {sdir.name} from its checkpoint: rerun with "
                           "--force to run it again") from None
    else:
        series = SeriesWriter(sdir / "series.csv", SERIES_COLUMNS)
        frames = TrajectoryWriter(sdir / "trajectory.h5", _static(scene), n)
    writers = StageWriters(series=series, frames=frames)

    def checkpoint(sc, c):
        save_checkpoint(sdir / "checkpoint.h5", sc, config_hash=h, stage=stage.name, rng=rng,
                        counters=c.as_dict())
        series.flush()
        frames.flush()
        if writers.discharge is not None:
            writers.discharge.flush()

    writers.checkpoint = checkpoint
    writers.progress = progress
    z_cut = orifice_z(case.geometry) - stage.cut_below_orifice \
        if isinstance(stage, DischargeStage) else None
    writers.guard = StateGuard.for_stage(
        case.guard, scene, stage.name, case_rayleigh_time_step(case), floor=z_cut,
        fall_time=stage.record_interval if z_cut is not None else 0.0)
    summary = None
    try:
        if isinstance(stage, PackingStage):
            run_packing(scene, stage, _insertion_box(case, stage), rng, counters, writers,
                        case.output)
            _check_bed_complete(case, stage, scene)
        else:
            t_since = (scene.step - counters.start_step) * scene.dt
            if resumed:
                try:
                    writers.discharge = SeriesWriter.resume(sdir / "discharge.csv",
                                                            DISCHARGE_COLUMNS, t_since)
                except ValueError as exc:
                    raise RunError(f"{exc}; cannot resume {sdir.name} from its checkpoint: "
                                   "rerun with --force to run it again") from None
                writers.records = _read_records(sdir / "discharge.csv")
            else:
                writers.discharge = SeriesWriter(sdir / "discharge.csv", DISCHARGE_COLUMNS)
            run_discharge(scene, stage, z_cut, counters, writers, case.output)
            summary = _summary(stage, counters, writers.records, scene,
                               time.perf_counter() - t0)
    except GuardStop as stop:
        # The state as the guard found it, for inspection (never resumed from: the regular
        # checkpoint keeps the last good state).
        (sdir / GUARD_CHECKPOINT).unlink(missing_ok=True)  # no .prev of an earlier stop
        save_checkpoint(sdir / GUARD_CHECKPOINT, scene, config_hash=h, stage=stage.name,
                        rng=rng, counters=counters.as_dict())
        write_atomic(sdir / "guard.json", json.dumps(stop.details, indent=2))
        _log(log, f"guard: {stop}")
        raise
    finally:
        series.close()
        frames.close()
        if writers.discharge is not None:
            writers.discharge.close()
    save_checkpoint(sdir / "final.h5", scene, config_hash=h, stage=stage.name, rng=rng,
                    counters=counters.as_dict())
    wall = time.perf_counter() - t0
    if summary is not None:
        write_atomic(sdir / "summary.json", json.dumps(summary, indent=2))
    done = dict(stage_hash=h, finished=counters.finished, steps=scene.step - counters.start_step,
                sim_time_s=(scene.step - counters.start_step) * scene.dt, wall_time_s=wall,
                newton_failures=counters.newton_failures,
                newton_iterations=counters.newton_iterations, summary=summary)
    write_atomic(sdir / "done.json", json.dumps(done, indent=2))
    for spent in (CHECKPOINT_NAME, CHECKPOINT_NAME + PREV_SUFFIX, "final.h5" + PREV_SUFFIX,
                  GUARD_CHECKPOINT, "guard.json"):
        (sdir / spent).unlink(missing_ok=True)
    _log(log, f"{stage.name}: {counters.finished} after {done['sim_time_s']:.4g} s simulated, "
              f"{wall:.1f} s wall")
    solver = dict(newton_failures=counters.newton_failures,
                  newton_iterations=counters.newton_iterations,
                  neighbour_rebuilds=scene.contacts.rebuilds, dt_s=scene.dt)
    return StageResult(stage.name, stage.kind, counters.finished, False, resumed, done["steps"],
                       done["sim_time_s"], wall, summary, solver)


def _check_bed_complete(case: Case, stage: PackingStage, scene) -> None:
    """RunError when the packing ended with particles that never found room to be inserted:
    the bed is not the case's bed, and a discharge of it would mean nothing. The stage's files
    and checkpoints stay (a rerun resumes at the end and says the same)."""
    waiting = int((scene.particles.status == WAITING).sum())
    if waiting:
        k = case.stages.index(stage)
        raise RunError(f"stages[{k}] ({stage.name}): {waiting} of {scene.particles.n} particles "
                       f"found no room in the insertion region by stop.max_time = "
                       f"{stage.stop.max_time:g} s; lower the species count or "
                       "insertion.region_bottom, enlarge geometry.container, or raise "
                       f"stages[{k}].stop.max_time")


def _read_records(path: Path) -> list[dict]:
    import pandas as pd

    if not path.exists():
        return []
    return pd.read_csv(path).to_dict("records")


def _summary(stage: DischargeStage, counters: Counters, records, scene, wall) -> dict:
    fr = flow_rate(records, tuple(stage.flow_rate_window))
    nan = lambda x: None if x is None or (isinstance(x, float) and math.isnan(x)) else x  # noqa
    return dict(q_star_kg_s=nan(fr.q_star), flow_rate_window=list(fr.window),
                window_time_s=[nan(fr.t_window[0]), nan(fr.t_window[1])], r2=nan(fr.r2),
                fit_points=fr.points, bed_mass_kg=counters.bed_mass,
                discharged_mass_kg=counters.discharged_mass,
                discharged_fraction=counters.discharged_mass / counters.bed_mass
                if counters.bed_mass else 0.0,
                jammed=counters.finished == "jammed", finished=counters.finished,
                wall_time_s=wall, steps=scene.step - counters.start_step)
