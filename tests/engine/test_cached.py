"""engine.cached.CacheLoaded: a kernel runs as loaded from numba's cache in every process, the
process that first needs it included (compiled by a child), and falls back to compiling in the
process when the child fails. Each check runs in a fresh interpreter with its own cache folder."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

TOY = """
import numba

@numba.njit(cache=True)
def add_one(x):
    return x + 1
"""

PROBE = """
import json, subprocess, sys, warnings
import numpy as np
import toy
from polysq_cli.engine.cached import CacheLoaded
if sys.argv[1] == "child-fails":
    real = subprocess.run
    subprocess.run = lambda *a, **k: real([sys.executable, "-c", "raise SystemExit(3)"], **k)
kernel = CacheLoaded(toy.add_one)
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    out = [kernel(1.5), kernel(np.arange(2.0)).tolist(), kernel(2)]
d = toy.add_one
print(json.dumps({"out": out, "hits": sum(d.stats.cache_hits.values()),
                  "misses": sum(d.stats.cache_misses.values()),
                  "warnings": [str(w.message) for w in caught]}))
"""


def _probe(tmp_path: Path, mode: str) -> dict:
    (tmp_path / "toy.py").write_text(TOY)
    (tmp_path / "probe.py").write_text(PROBE)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"),
               PYTHONPATH=os.pathsep.join([str(tmp_path), str(REPO)]))
    done = subprocess.run([sys.executable, str(tmp_path / "probe.py"), mode], env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_the_first_process_runs_cache_loaded_code_for_every_signature(tmp_path):
    first = _probe(tmp_path, "normal")
    assert first["out"] == [2.5, [1.0, 2.0], 3.0]
    # Two signatures (float, array), both loaded from the cache the children wrote: none was
    # compiled in this process. The int converts to the float signature (compiling is off).
    assert (first["hits"], first["misses"], first["warnings"]) == (2, 0, [])
    again = _probe(tmp_path, "normal")
    assert (again["hits"], again["misses"]) == (2, 0)


def test_a_failing_child_warns_and_compiles_in_the_process(tmp_path):
    res = _probe(tmp_path, "child-fails")
    assert res["out"] == [2.5, [1.0, 2.0], 3.0]
    assert res["misses"] == 2 and res["hits"] == 0
    assert len(res["warnings"]) == 2
    assert all(w.startswith("compiling add_one in a child process failed") for w in
               res["warnings"])


def test_a_type_error_inside_a_loaded_signature_is_not_swallowed(tmp_path):
    # Calling with the wrong number of arguments after a signature is loaded must raise, not
    # loop or compile.
    (tmp_path / "toy.py").write_text(TOY)
    code = textwrap.dedent("""
        import toy
        from polysq_cli.engine.cached import CacheLoaded
        k = CacheLoaded(toy.add_one)
        k(1.0)
        try:
            k(1.0, 2.0)
        except TypeError as e:
            print("TypeError")
    """)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"),
               PYTHONPATH=os.pathsep.join([str(tmp_path), str(REPO)]))
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "TypeError"


CALLER = """
import numba
from toypkg.callee import value

@numba.njit(cache=True)
def caller():
    return value() + 0.5
"""

CALLEE = """
import numba

@numba.njit(cache=True)
def value():
    return {v}
"""

REFRESH = """
import json, sys
from polysq_cli.engine.cached import refresh_kernel_cache
dropped = refresh_kernel_cache("toypkg") if sys.argv[1] == "refresh" else None
from toypkg.caller import caller
print(json.dumps({"dropped": dropped, "value": caller()}))
"""


def test_an_edited_callee_in_another_file_drops_the_stale_cached_caller(tmp_path):
    """numba checks a cached kernel only against its own file; refresh_kernel_cache checks the
    whole package, so the caller recompiles against the edited callee."""
    pkg = tmp_path / "toypkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "caller.py").write_text(CALLER)
    (pkg / "callee.py").write_text(CALLEE.format(v=1.0))
    (tmp_path / "refresh.py").write_text(REFRESH)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"),
               PYTHONPATH=os.pathsep.join([str(tmp_path), str(REPO)]))

    def run(mode):
        done = subprocess.run([sys.executable, str(tmp_path / "refresh.py"), mode], env=env,
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        return json.loads(done.stdout.strip().splitlines()[-1])

    assert run("refresh") == {"dropped": True, "value": 1.5}   # no digest stored yet
    assert run("refresh") == {"dropped": False, "value": 1.5}  # unchanged sources
    (pkg / "callee.py").write_text(CALLEE.format(v=2.0))
    assert run("refresh") == {"dropped": True, "value": 2.5}
    assert run("refresh") == {"dropped": False, "value": 2.5}


TOGETHER = """
import json, sys, time
import toy
import polysq_cli.engine.cached as cached
real = cached._compile_in_child

def logged(dispatcher, sig):  # each compile a child does, logged, and slow enough to overlap
    with open(sys.argv[1], "a") as log:
        log.write("compile\\n")
    time.sleep(1.0)
    real(dispatcher, sig)

cached._compile_in_child = logged
with open(sys.argv[2], "a") as ready:
    ready.write("ready\\n")
while open(sys.argv[2]).read().count("ready") < 2:  # both processes up: start together
    time.sleep(0.01)
kernel = cached.CacheLoaded(toy.add_one)
print(json.dumps({"out": kernel(1.5), "hits": sum(toy.add_one.stats.cache_hits.values()),
                  "misses": sum(toy.add_one.stats.cache_misses.values())}))
"""


def test_processes_started_together_compile_a_missing_kernel_once(tmp_path):
    """The second process waits for the first one's compile (a lock in the cache folder) and
    loads what it wrote instead of compiling the kernel again; both run cache-loaded code."""
    (tmp_path / "toy.py").write_text(TOY)
    (tmp_path / "together.py").write_text(TOGETHER)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"),
               PYTHONPATH=os.pathsep.join([str(tmp_path), str(REPO)]))
    log, ready = tmp_path / "compiles.log", tmp_path / "ready.log"
    procs = [subprocess.Popen([sys.executable, str(tmp_path / "together.py"), str(log),
                               str(ready)], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = []
    for proc in procs:
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        results.append(json.loads(out.strip().splitlines()[-1]))
    assert log.read_text().count("compile") == 1
    assert all(r == {"out": 2.5, "hits": 1, "misses": 0} for r in results), results


def test_warm_loads_the_serial_stepper_and_stop_ends_a_warm_up():
    """engine.warm: a warm-up process runs a step on one thread (the serial stepper, loaded from
    or compiled into the cache) and exits cleanly; ``stop`` ends one still running."""
    from polysq_cli.engine import warm

    procs = warm.warm_in_background((1,))
    assert len(procs) == 1 and procs[0].wait(timeout=900) == 0
    assert warm.warm_in_background((10 ** 6,)) == []  # a thread count numba does not allow
    procs = warm.warm_in_background((1, 1))
    warm.stop(procs)
    assert procs[0].returncode is not None
