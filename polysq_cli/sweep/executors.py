"""Running a sweep's cases: a local pool, or a dask.distributed cluster; the same task either way.

Each case runs as its own ``polysq run CASE --quiet`` process (``run_case_process``), with
``NUMBA_NUM_THREADS`` set so that the cases running at once do not oversubscribe the cores. A
process per case isolates failures (a crash or a kill costs only that case) and gives every case
the same start as a single ``polysq run``, so a sweep's summaries equal those of running its
cases one by one. The task only needs the case file and the run folder, both on a file system the
runners share; cases are idempotent (finished stages are skipped, interrupted ones resume), so a
lost dask worker only costs the time its case had run.

``sweep.json`` in the sweep folder is rewritten atomically by the coordinating process whenever
a case changes state: pending -> running -> done | failed.

Interrupts: while ``run_local`` or ``run_dask`` runs in the main thread, SIGTERM is handled like
Ctrl-C (SIGINT): both raise ``KeyboardInterrupt`` (SIGTERM as its subclass ``Terminated``), the
running case processes are stopped and waited for (no orphans), the running cases are marked
pending in sweep.json, and the exception goes on to the caller; ``polysq sweep`` then says how
to resume and exits with code 130 for either signal. A rerun resumes the stopped cases from
their checkpoints.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from polysq_cli.config.load import resolved_yaml
from polysq_cli.io.durable import write_atomic
from polysq_cli.pipeline.runner import stage_hashes
from polysq_cli.sweep.expand import SweepCase, SweepPlan

PENDING, RUNNING, DONE, FAILED = "pending", "running", "done", "failed"


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def threads_per_case(jobs: int, cores: int | None = None) -> int:
    """Threads for each of ``jobs`` cases running at once on ``cores`` cores (at least one)."""
    return max(1, (cores or available_cores()) // max(1, jobs))


def finished_summary(folder: Path, case) -> dict | None:
    """The summary of a case whose every stage is done with its current settings, else None.

    A case without a discharge stage has no summary; it counts as finished with ``{}``."""
    hashes = stage_hashes(case)
    summary: dict = {}
    for k, stage in enumerate(case.stages):
        done_path = folder / f"{k + 1:02d}_{stage.name}" / "done.json"
        try:
            done = json.loads(done_path.read_text())
        except (OSError, ValueError):
            return None
        if done.get("stage_hash") != hashes[k]:
            return None
        if done.get("summary"):
            summary = done["summary"]
    return summary


#: Case processes started by this process and still running (stopped on an interrupt).
_LIVE: set[subprocess.Popen] = set()
#: Guards _LIVE and _STOPPING, so that no case process starts after an interrupt stopped the rest.
_LIVE_LOCK = threading.Lock()
_STOPPING = threading.Event()

#: Seconds a stopped case process gets to exit before it is killed.
STOP_GRACE_S = 10.0


class Terminated(KeyboardInterrupt):
    """SIGTERM received while a sweep runs; handled like Ctrl-C (see the module docstring)."""


def stop_case_processes(grace: float = STOP_GRACE_S) -> None:
    """Terminate the running case processes and wait for them (killing any still alive after
    ``grace`` s); no case process starts afterwards. Their checkpoints let a rerun resume them.
    """
    with _LIVE_LOCK:
        _STOPPING.set()
        procs = list(_LIVE)
    for proc in procs:
        with contextlib.suppress(OSError):
            proc.terminate()
    deadline = time.monotonic() + grace
    for proc in procs:
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@contextlib.contextmanager
def _interruptible():
    """SIGTERM raises ``Terminated`` (a KeyboardInterrupt) in the main thread while the block
    runs; elsewhere (a worker thread) nothing changes. Case processes may start again."""
    _STOPPING.clear()
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_term(signum, frame):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second SIGTERM must not cut the clean-up
        raise Terminated(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, on_term)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def _uninterrupted():
    """SIGINT and SIGTERM ignored (in the main thread) while an interrupt is cleaned up."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


def run_case_process(case_file: str, run_folder: str, log_file: str, threads: int) -> dict:
    """Run one case file in a fresh ``polysq run`` process; return its outcome, never raise.

    ``{"status": "done", "summary": {...}}`` or ``{"status": "failed", "error": one line}``;
    the child's stderr goes to ``log_file``.
    """
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads), OMP_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    started = time.perf_counter()
    log = Path(log_file)
    try:
        log.parent.mkdir(parents=True, exist_ok=True)
        with open(log, "w") as err:
            with _LIVE_LOCK:
                if _STOPPING.is_set():  # interrupted before this case could start
                    return dict(status=PENDING, error="interrupted; rerun the sweep to run it",
                                wall_time_s=0.0)
                proc = subprocess.Popen([sys.executable, "-m", "polysq_cli", "run", case_file,
                                         "--quiet"], stdout=subprocess.DEVNULL, stderr=err,
                                        env=env)
                _LIVE.add(proc)
            try:
                proc.wait()
            finally:
                with _LIVE_LOCK:
                    _LIVE.discard(proc)
        wall = time.perf_counter() - started
        if proc.returncode == 0:
            summary = {}
            for done in sorted(Path(run_folder).glob("[0-9][0-9]_*/done.json")):
                summary = json.loads(done.read_text()).get("summary") or summary
            return dict(status=DONE, summary=summary, wall_time_s=wall)
        lines = [ln.strip() for ln in log.read_text(errors="replace").splitlines()
                 if ln.strip() and not ln.startswith("warning:")]
        reason = lines[-1] if lines else f"polysq run exited with code {proc.returncode}"
        if proc.returncode < 0:
            reason = f"killed by signal {-proc.returncode}"
        return dict(status=FAILED, error=reason, wall_time_s=wall)
    except (OSError, ValueError) as exc:
        return dict(status=FAILED, error=f"{type(exc).__name__}: {exc}",
                    wall_time_s=time.perf_counter() - started)


@dataclass
class CaseState:
    case: SweepCase
    status: str = PENDING
    error: str | None = None
    summary: dict | None = None
    wall_time_s: float | None = None
    skipped: bool = False

    def record(self) -> dict:
        return dict(name=self.case.name, folder=self.case.folder_name, params=self.case.params,
                    status=self.status, skipped=self.skipped, error=self.error,
                    wall_time_s=self.wall_time_s,
                    q_star_kg_s=(self.summary or {}).get("q_star_kg_s"))


@dataclass
class SweepState:
    plan: SweepPlan
    cases: list[CaseState] = field(default_factory=list)

    def counts(self) -> dict[str, int]:
        out = {PENDING: 0, RUNNING: 0, DONE: 0, FAILED: 0}
        for c in self.cases:
            out[c.status] += 1
        return out

    def write(self) -> None:
        plan = self.plan
        blob = dict(name=plan.sweep.name, description=plan.sweep.description,
                    source=str(plan.source), parameters=plan.parameters,
                    counts=self.counts(), cases=[c.record() for c in self.cases])
        write_atomic(plan.folder / "sweep.json", json.dumps(blob, indent=2, default=str))


def prepare(plan: SweepPlan) -> SweepState:
    """Create the sweep folder and the case files; mark the cases finished earlier as done."""
    plan.folder.mkdir(parents=True, exist_ok=True)
    (plan.folder / "cases").mkdir(exist_ok=True)
    (plan.folder / "logs").mkdir(exist_ok=True)
    write_atomic(plan.folder / "sweep.yaml", plan.source.read_text())
    state = SweepState(plan)
    for sc in plan.cases:
        path = plan.folder / "cases" / f"{sc.name}.yaml"
        text = resolved_yaml(sc.case)
        if not path.exists() or path.read_text() != text:
            write_atomic(path, text)
        cs = CaseState(sc)
        summary = finished_summary(plan.folder / sc.folder_name, sc.case)
        if summary is not None:
            cs.status, cs.summary, cs.skipped = DONE, summary, True
        state.cases.append(cs)
    state.write()
    return state


def log_path(plan: SweepPlan, sc: SweepCase) -> Path:
    """Where the stderr of a case's ``polysq run`` goes."""
    return plan.folder / "logs" / f"{sc.name}.log"


def _task_args(state: SweepState, cs: CaseState, threads: int) -> tuple[str, str, str, int]:
    folder = state.plan.folder
    return (str(folder / "cases" / f"{cs.case.name}.yaml"), str(folder / cs.case.folder_name),
            str(log_path(state.plan, cs.case)), threads)


def _finish(cs: CaseState, outcome: dict) -> None:
    cs.status = outcome["status"]
    cs.error = outcome.get("error")
    cs.summary = outcome.get("summary")
    cs.wall_time_s = outcome.get("wall_time_s")


def run_local(state: SweepState, jobs: int, threads: int,
              on_change: Callable[[SweepState], None] = lambda s: None) -> SweepState:
    """Run the pending cases, ``jobs`` at a time, each with ``threads`` numba threads."""
    todo = [c for c in state.cases if c.status != DONE]
    with _interruptible(), ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        running: dict = {}
        try:
            while todo or running:
                while todo and len(running) < jobs:
                    cs = todo.pop(0)
                    cs.status = RUNNING
                    running[pool.submit(run_case_process, *_task_args(state, cs, threads))] = cs
                    state.write()
                    on_change(state)
                finished, _ = wait(list(running), timeout=0.5, return_when=FIRST_COMPLETED)
                for fut in finished:
                    _finish(running.pop(fut), fut.result())
                if finished:
                    state.write()
                on_change(state)
        except BaseException:
            with _uninterrupted():
                stop_case_processes()
                for cs in running.values():
                    cs.status, cs.error = PENDING, "interrupted; rerun the sweep to resume it"
                for cs in todo:
                    cs.status = PENDING
                state.write()
            raise
    return state


def run_dask(state: SweepState, address: str, threads: int,
             on_change: Callable[[SweepState], None] = lambda s: None) -> SweepState:
    """Run the pending cases on the dask.distributed scheduler at ``address``."""
    from distributed import Client, as_completed

    todo = [c for c in state.cases if c.status != DONE]
    with _interruptible(), Client(address, timeout="10s") as client:
        futures = {}
        for cs in todo:
            fut = client.submit(run_case_process, *_task_args(state, cs, threads), pure=False,
                                key=f"polysq-{state.plan.sweep.name}-{cs.case.folder_name}")
            futures[fut] = cs
            cs.status = RUNNING
        state.write()
        on_change(state)
        try:
            for fut in as_completed(futures):
                cs = futures[fut]
                try:
                    outcome = fut.result()
                except Exception as exc:  # the worker died or the task could not run there
                    outcome = dict(status=FAILED, error=f"dask: {type(exc).__name__}: {exc}")
                _finish(cs, outcome)
                state.write()
                on_change(state)
        except BaseException:
            with _uninterrupted():
                for cs in futures.values():
                    if cs.status == RUNNING:
                        cs.status, cs.error = PENDING, "interrupted; rerun the sweep to resume it"
                state.write()
                client.cancel(list(futures))
            raise
    return state
