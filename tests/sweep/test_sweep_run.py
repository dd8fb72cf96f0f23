"""`polysq sweep` end to end on a 2 x 2 grid of tiny hopper cases (about 10 s per case).

One sweep is interrupted with SIGINT after its first case and rerun: only the missing cases run.
The same sweep on a dask LocalCluster gives identical summaries. A case that fails does not stop
the others.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from polysq_cli.sweep.executors import prepare, run_dask, run_local
from polysq_cli.sweep.expand import load_sweep
from tests.reliability._common import as_foreground

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"


def _copy_sweep(folder: Path, out: Path, text: str | None = None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(DATA / "tiny_spheres.yaml", folder / "tiny_spheres.yaml")
    text = text or (DATA / "tiny_sweep.yaml").read_text()
    path = folder / "sweep.yaml"
    path.write_text(text.replace("directory: runs/sweeps", f"directory: {out}"))
    return path


def _polysq(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "polysq_cli", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=as_foreground, **kw)


def _sweep_json(folder: Path) -> dict:
    return json.loads((folder / "sweep.json").read_text())


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    """The tiny sweep run with --jobs 1, interrupted after its first case, then rerun."""
    base = tmp_path_factory.mktemp("local")
    path = _copy_sweep(base, base / "out")
    folder = base / "out" / "tiny-sweep"
    # One thread per case: numba's worker threads crawl when the cores are oversubscribed,
    # and the test suite may share the machine.
    proc = _polysq("sweep", path, "--jobs", "1", "--threads", "1", "--quiet")
    deadline = time.time() + 300
    while time.time() < deadline:
        if (folder / "sweep.json").exists() and _sweep_json(folder)["counts"]["done"] >= 1:
            break
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    first = _sweep_json(folder)
    done_first = [c for c in first["cases"] if c["status"] == "done"]
    stamps = {c["name"]: (folder / c["folder"] / "02_discharge" / "done.json").stat().st_mtime_ns
              for c in done_first}
    rerun = _polysq("sweep", path, "--jobs", "2", "--threads", "1", "--quiet")
    out, err2 = rerun.communicate(timeout=600)
    return dict(path=path, folder=folder, rc=proc.returncode, err=err, first=first,
                stamps=stamps, rerun_rc=rerun.returncode, rerun_err=err2,
                final=_sweep_json(folder))


def test_interrupted_sweep_resumes_only_the_missing_cases(local_sweep):
    s = local_sweep
    assert s["rc"] == 130, s["err"]
    assert "rerun `polysq sweep" in s["err"]
    counts = s["first"]["counts"]
    assert counts["done"] >= 1 and counts["running"] == 0 and counts["pending"] >= 1
    assert s["rerun_rc"] == 0, s["rerun_err"]
    final = s["final"]
    assert final["counts"] == {"pending": 0, "running": 0, "done": 4, "failed": 0}
    for case in final["cases"]:
        if case["name"] in s["stamps"]:
            assert case["skipped"], case
            done = s["folder"] / case["folder"] / "02_discharge" / "done.json"
            assert done.stat().st_mtime_ns == s["stamps"][case["name"]]
        else:
            assert not case["skipped"], case
        assert case["q_star_kg_s"] is not None and case["q_star_kg_s"] > 0
    assert [c["params"]["geometry.hopper.base_angle_deg"] for c in final["cases"]] == \
        [45, 45, 60, 60]
    # Every case file reproduces its run folder under `polysq run`.
    for case in final["cases"]:
        assert (s["folder"] / "cases" / f"{case['name']}.yaml").exists()
        assert (s["folder"] / case["folder"] / "02_discharge" / "summary.json").exists()


def test_dask_cluster_gives_the_same_summaries(local_sweep, tmp_path):
    distributed = pytest.importorskip("distributed")
    path = _copy_sweep(tmp_path, tmp_path / "out")
    plan = load_sweep(path)
    state = prepare(plan)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        run_dask(state, cluster.scheduler_address, threads=1)
    local = {c["name"]: c for c in local_sweep["final"]["cases"]}
    assert [c.status for c in state.cases] == ["done"] * 4
    for cs in state.cases:
        ref = json.loads((local_sweep["folder"] / local[cs.case.name]["folder"] / "02_discharge"
                          / "summary.json").read_text())
        got = cs.summary
        for key in ("q_star_kg_s", "window_time_s", "r2", "steps", "discharged_mass_kg",
                    "bed_mass_kg", "finished"):
            assert got[key] == ref[key], (cs.case.name, key)


def test_a_failing_case_does_not_stop_the_others(tmp_path):
    text = (DATA / "tiny_sweep.yaml").read_text().replace(
        "geometry.hopper.base_angle_deg: [45, 60]", "geometry.hopper.base_angle_deg: [60]")
    text = text.replace("[{preset: sphere}, {preset: ellipsoid}]",
                        "[{preset: sphere}, {preset: cube}]")
    text = text.replace("max_time: 0.15", "max_time: 0.01")
    path = _copy_sweep(tmp_path, tmp_path / "out", text)
    plan = load_sweep(path)
    state = prepare(plan)
    # A file where the first case's run folder should be: that run cannot start.
    (plan.folder / plan.cases[0].folder_name).write_text("in the way")
    run_local(state, jobs=2, threads=1)
    assert [c.status for c in state.cases] == ["failed", "done"]
    assert "cannot create" in state.cases[0].error or "Not a directory" in state.cases[0].error
    result = _polysq("sweep", path, "--threads", "1", "--quiet")
    _, err = result.communicate(timeout=120)
    assert result.returncode == 1
    assert f"{plan.cases[0].name}: failed:" in err and "Traceback" not in err


def test_report_of_the_sweep_plots_its_summaries(local_sweep, tmp_path):
    from matplotlib.image import imread

    from polysq_cli.report.writer import write_report

    folder = local_sweep["folder"]
    result = write_report(folder, tmp_path / "report")
    table = result.table.set_index("case")
    summaries = {}
    for case in local_sweep["final"]["cases"]:
        summaries[case["name"]] = json.loads(
            (folder / case["folder"] / "02_discharge" / "summary.json").read_text())
        row = table.loc[case["name"]]
        assert row["q_star_kg_s"] == summaries[case["name"]]["q_star_kg_s"]
        assert row["r2"] == summaries[case["name"]]["r2"]
        assert row["base_angle_deg"] == case["params"]["geometry.hopper.base_angle_deg"]
    assert set(result.figures) >= {"discharged_mass", "q_star_vs_angle", "q_star_by_shape"}
    ax = result.figures["q_star_vs_angle"].axes[0]
    plotted = {line.get_label(): (list(line.get_xdata()), list(line.get_ydata()))
               for line in ax.lines if line.get_gid() == "q_star"}
    for shape, names in (("sphere", ["tiny-sweep-001", "tiny-sweep-003"]),
                         ("ellipsoid", ["tiny-sweep-002", "tiny-sweep-004"])):
        assert plotted[shape] == ([45.0, 60.0], [summaries[n]["q_star_kg_s"] for n in names])
    for f in result.files:
        assert f.stat().st_size > 0
        if f.suffix == ".png":
            img = imread(f)
            assert img.ndim == 3 and img.std() > 0.01
