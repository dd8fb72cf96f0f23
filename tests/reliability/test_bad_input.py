"""Bad input to the real CLI (issue 8, part 3): `polysq run CASE` and `polysq sweep SWEEP` in a
subprocess on malformed case and sweep files, missing and unreadable files, and unwritable
output folders.

Every case must give exit code 2, nothing on stdout, exactly one line on stderr per problem
(``FILE[:LINE[:COL]]: path = value: what is allowed``, naming the field or the file), no
traceback, and leave the folder it runs in byte for byte as it was, an existing run folder
included (every input here shares one folder with a finished run of the mini case whose output
directory the bad files point to). Line numbers are located in the bad text itself, never
hard-coded.
"""

from __future__ import annotations

import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from tests.reliability._common import MINI, polysq, run_folder, snapshot, stderr_lines

TEXT = MINI.read_text()


def mutate(old: str, new: str, text: str = TEXT) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


def line_of(text: str, marker: str) -> int:
    """1-based line of the only line containing ``marker``."""
    hits = [k + 1 for k, ln in enumerate(text.splitlines()) if marker in ln]
    assert len(hits) == 1, (marker, hits)
    return hits[0]


@dataclass
class Bad:
    """One bad input: ``content`` of the file given to ``command`` (None: the file does not
    exist; DIRECTORY: it is a folder); ``expect``: fragments of the one line (field or file and
    what is allowed); ``at``: a marker in ``content`` whose line must follow the file name."""

    command: str
    content: str | bytes | None
    expect: tuple[str, ...]
    at: str | None = None
    lines: int = 1
    files: dict[str, str] = field(default_factory=dict)  # other files beside it


DIRECTORY = object()
SWEEP = "name: sw\nbase: base.yaml\n{body}"


def sweep(body: str, **kw) -> Bad:
    return Bad("sweep", SWEEP.format(body=body), files={"base.yaml": TEXT}, **kw)


def case(old: str, new: str, expect, at: str | None = "", lines: int = 1) -> Bad:
    text = mutate(old, new)
    return Bad("run", text, tuple(expect), new.strip().splitlines()[0] if at == "" else at, lines)


RANDOM = np.random.default_rng(8).integers(0, 256, 512, np.uint8).tobytes()

BAD = {
    # --- syntax -------------------------------------------------------------------------------
    "syntax-unclosed-flow": case("count: 30}]", "count: 30}", ["YAML syntax error"], None),
    "syntax-tab-indent": case("  container:", "\tcontainer:", ["YAML syntax error"],
                              "\tcontainer:"),
    "syntax-duplicate-key": case("seed: 5\n", "seed: 5\nseed: 6\n", ["duplicate key 'seed'",
                                                                    "first given on line"],
                                 "seed: 6"),
    "syntax-colon-in-value": case("    record_interval: 0.002",
                                  "    record_interval: 0.002: 3",
                                  ["YAML syntax error"], "record_interval"),
    # --- unknown keys -------------------------------------------------------------------------
    "unknown-top-level-key": case("seed: 5\n", "seed: 5\ncolour: red\n",
                                  ["colour: unknown key", "allowed keys: name"], "colour"),
    "unknown-material-key": case("youngs_modulus: 5.0e6", "youngs_modulos: 5.0e6",
                                 ["materials.glass.youngs_modulos: unknown key",
                                  "did you mean 'youngs_modulus'"], "youngs_modulos"),
    "unknown-stop-key": case("max_time: 0.3, discharged", "max_tme: 0.3, discharged",
                             ["stages[1].stop.max_tme: unknown key", "did you mean 'max_time'"],
                             "max_tme"),
    # --- wrong types --------------------------------------------------------------------------
    "type-d_eq-with-unit": case("d_eq: 0.004", "d_eq: 4 mm",
                                ["species[0].d_eq = '4 mm'", "number"], "species:"),
    "type-count-fractional": case("count: 30", "count: 30.5",
                                  ["species[0].count = 30.5", "integer"], "species:"),
    "type-count-boolean": case("count: 30", "count: yes",
                               ["species[0].count = true", "integer"], "species:"),
    "type-gravity-scalar": case("seed: 5\n", "seed: 5\ngravity: 9.81\n",
                                ["gravity = 9.81", "list"], "gravity"),
    "choice-rolling-model": case("seed: 5\n", "seed: 5\ncontact: {rolling_model: spring}\n",
                                 ["contact.rolling_model = 'spring'",
                                  "must be 'constant_torque' or 'elastic_plastic'"], "contact:"),
    "type-stages-mapping": Bad("run", TEXT.split("stages:")[0] + "stages: {kind: packing}\n"
                               + "output:" + TEXT.split("output:")[1],
                               ("stages: must be a list",), "stages:"),
    # --- zero or negative sizes ---------------------------------------------------------------
    "size-d_eq-zero": case("d_eq: 0.004", "d_eq: 0", ["species[0].d_eq = 0", "greater than 0"],
                           "species:"),
    "size-container-negative": case("length: 0.024", "length: -0.024",
                                    ["geometry.container.length = -0.024", "greater than 0"],
                                    "container:"),
    "size-orifice-zero": case("orifice_width: 0.014", "orifice_width: 0",
                              ["geometry.hopper.orifice_width = 0", "greater than 0"],
                              "hopper:"),
    "size-count-zero": case("count: 30", "count: 0", ["species[0].count = 0", "greater than 0"],
                            "species:"),
    "size-youngs-modulus-zero": case("youngs_modulus: 5.0e6", "youngs_modulus: 0",
                                     ["materials.glass.youngs_modulus = 0",
                                      "greater than or equal to 1000"], "materials:"),
    "size-dt-negative": case("{rayleigh_fraction: 0.1}", "{dt: -1.0e-5}",
                             ["time_step.dt = -1e-05", "greater than 0"], "time_step:"),
    "size-semi-axis-zero": case("{preset: sphere}", "{rx: [0.5, 0], ry: [0.5, 0.5], "
                                "rz: [0.5, 0.5]}",
                                ["species[0].shape.rx[1] = 0", "greater than 0"], "species:"),
    # --- blockiness n < 2 ---------------------------------------------------------------------
    "blockiness-n1-below-2": case("{preset: sphere}", "{preset: sphere, n1: 1.5}",
                                  ["species[0].shape.n1 = 1.5", "greater than or equal to 2"],
                                  "species:"),
    "blockiness-below-2": case("{preset: sphere}", "{semi_axes: [1, 1, 1], blockiness: 1}",
                               ["species[0].shape.blockiness = 1",
                                "greater than or equal to 2"], "species:"),
    # --- geometry that cannot work ------------------------------------------------------------
    "orifice-longer-than-box": case("orifice_length: 0.014", "orifice_length: 0.03",
                                    ["geometry.hopper.orifice_length = 0.03",
                                     "smaller than the container's length 0.024 m"], "hopper:"),
    "orifice-as-wide-as-box": case("orifice_width: 0.014", "orifice_width: 0.024",
                                   ["geometry.hopper.orifice_width = 0.024",
                                    "smaller than the container's width 0.024 m"], "hopper:"),
    # Two problems, one line each: the body does not fit, nor do 30 of them.
    "particle-larger-than-box": case("d_eq: 0.004", "d_eq: 0.03",
                                     ["species[0].d_eq = 0.03", "does not fit"], "species:",
                                     lines=2),
    # --- more particles than fit --------------------------------------------------------------
    "too-many-particles": Bad("run", mutate("count: 30", "count: 2000",
                                            mutate("batch_size: 15", "batch_size: 2000")),
                              ("species[0].count = 2000", "cannot fit the container"),
                              "species:"),
    "insertion-schedule-too-short": case("batch_size: 15", "batch_size: 1",
                                         ["stages[0].insertion.batch_size = 1", "12 of the 30",
                                          "raise batch_size or stop.max_time"], "insertion:"),
    "insertion-region-too-low": case("region_bottom: 0.3", "region_bottom: 0.99",
                                     ["stages[0].insertion.region_bottom = 0.99",
                                      "lower than one particle"], "insertion:"),
    # --- missing, empty, unreadable files -----------------------------------------------------
    "case-file-missing": Bad("run", None, ("file not found",)),
    "case-file-empty": Bad("run", "", ("the case file is empty", "mapping with keys name")),
    "case-file-comments-only": Bad("run", "# nothing\n\n", ("the case file is empty",)),
    "case-file-is-a-directory": Bad("run", DIRECTORY, ("is a directory", "case file")),
    "case-file-binary-garbage": Bad("run", RANDOM, ("not UTF-8 text", "save the case as UTF-8")),
    "case-file-control-bytes": Bad("run", b"\x00\x01name: x\n",
                                   ("YAML error", "special characters are not allowed")),
    "case-file-a-list": Bad("run", "- name: a\n- seed: 1\n", ("the case file is a list",
                                                            "mapping with keys")),
    # --- output folders that cannot be written -------------------------------------------------
    "output-under-a-file": case("directory: runs", "directory: a_file/runs",
                                ["output.directory: cannot create a_file/runs/", "Not a directory"],
                                None),
    # --- sweep files --------------------------------------------------------------------------
    "sweep-file-missing": Bad("sweep", None, ("file not found",)),
    "sweep-file-empty": Bad("sweep", "", ("the sweep file is empty", "mapping with keys name")),
    "sweep-file-is-a-directory": Bad("sweep", DIRECTORY, ("is a directory", "sweep file")),
    "sweep-file-binary-garbage": Bad("sweep", RANDOM, ("not UTF-8 text",)),
    "sweep-base-missing": Bad("sweep", "name: sw\nbase: nowhere.yaml\ngrid: {seed: [1]}\n",
                              ("base = 'nowhere.yaml'", "nowhere.yaml: file not found"),
                              "base:"),
    "sweep-base-is-a-directory": Bad("sweep", "name: sw\nbase: .\ngrid: {seed: [1]}\n",
                                     ("base = '.'", "is a directory"), "base:"),
    "sweep-syntax-error": sweep("grid: {seed: [1, 2}\n", expect=("YAML syntax error",)),
    "sweep-unknown-key": sweep("grids: {seed: [1]}\n", expect=(
        "grids: unknown key (did you mean 'grid'?)",), at="grids:"),
    "sweep-bad-grid-value": sweep("grid: {species.0.count: [10, -1]}\n", expect=(
        "case sw-002: species[0].count = -1", "greater than 0"), at="grid:"),
    "sweep-grid-not-a-list": sweep("grid: {seed: 3}\n", expect=("grid.seed = 3", "list"),
                                   at="grid:"),
    "sweep-orifice-larger-than-box": sweep(
        "grid: {geometry.hopper.orifice_length: [0.01, 0.05]}\n",
        expect=("case sw-002: geometry.hopper.orifice_length = 0.05", "smaller than"),
        at="grid:"),
    "sweep-output-under-a-file": sweep("grid: {seed: [1]}\noutput: {directory: a_file/x}\n",
                                       expect=("output.directory: cannot write",
                                               "Not a directory")),
}


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    """A folder with a finished run of the mini case in runs/ (the output directory of every
    bad case file here) and a regular file ``a_file``."""
    root = tmp_path_factory.mktemp("bad_input")
    (root / "case.yaml").write_text(TEXT)
    out = polysq("run", "case.yaml", "--quiet", cwd=root)
    assert out.returncode == 0, out.stderr
    assert len(list(run_folder(root).rglob("*"))) > 10
    (root / "a_file").write_text("not a folder\n")
    return root


def test_there_are_enough_bad_inputs():
    assert len(BAD) >= 30
    assert {b.command for b in BAD.values()} == {"run", "sweep"}


@pytest.mark.parametrize("name", list(BAD))
def test_bad_input_exits_2_with_one_line_and_writes_nothing(workdir, name):
    bad = BAD[name]
    folder = workdir / "inputs" / name
    folder.mkdir(parents=True)
    target = folder / "bad.yaml"
    if bad.content is DIRECTORY:
        target.mkdir()
    elif isinstance(bad.content, bytes):
        target.write_bytes(bad.content)
    elif bad.content is not None:
        target.write_text(bad.content)
    for other, text in bad.files.items():
        (folder / other).write_text(text.replace("directory: runs",
                                                 f"directory: {workdir / 'runs'}"))
    rel = os.path.relpath(target, workdir)
    before = snapshot(workdir)
    proc = polysq(bad.command, rel, "--quiet", cwd=workdir, timeout=60)
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout, proc.stderr
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert proc.stdout == ""
    lines = stderr_lines(proc)
    assert len(lines) == bad.lines, proc.stderr
    line = lines[0]
    if not line.startswith("output.directory"):
        assert line.startswith(rel) or line.startswith(str(folder)), line
    for fragment in bad.expect:
        assert fragment in line, f"{fragment!r} not in {line!r}"
    if bad.at is not None:
        want = line_of(bad.content, bad.at)
        assert re.match(re.escape(rel) + rf":{want}(:\d+)?: ", line), \
            f"expected {rel}:{want}: at the start of {line!r}"
    after = snapshot(workdir)
    assert after == before, "bad input changed files: " + ", ".join(
        sorted(k for k in set(before) | set(after) if before.get(k, 0) != after.get(k, 0)))


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write a read-only folder")
def test_a_read_only_output_folder(tmp_path):
    (tmp_path / "ro").mkdir()
    (tmp_path / "case.yaml").write_text(mutate("directory: runs", "directory: ro/runs"))
    os.chmod(tmp_path / "ro", 0o555)
    try:
        proc = polysq("run", "case.yaml", "--quiet", cwd=tmp_path)
    finally:
        os.chmod(tmp_path / "ro", 0o755)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    (line,) = stderr_lines(proc)
    assert line.startswith("output.directory: cannot create ro/runs/"), line
    assert list((tmp_path / "ro").iterdir()) == []


def test_several_problems_one_line_each(workdir, tmp_path):
    text = mutate("count: 30", "count: many", mutate("d_eq: 0.004", "d_eq: -1",
                                                     mutate("seed: 5\n", "seed: 5\ncolour: x\n")))
    target = tmp_path / "three.yaml"
    target.write_text(text)
    proc = polysq("run", target, "--quiet", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = stderr_lines(proc)
    assert len(lines) == 3, proc.stderr
    named = sorted(ln.split(": ")[1].split(" ")[0].rstrip(":") for ln in lines)
    assert named == ["colour", "species[0].count", "species[0].d_eq"], lines
    assert all(ln.startswith(f"{target}:") for ln in lines)


def test_a_bed_that_does_not_fit_the_insertion_region_stops_the_run(workdir):
    """Passes the static checks (two batches of 30 could be scheduled), but a 4.5 mm thin
    insertion region holds fewer than 30 spheres of 4 mm: the packing ends with particles never
    inserted. That is bad input found at run time: one line, exit 2, no discharge of a partial
    bed, and the existing run folder untouched. (Before, the run went on and discharged the
    partial bed with exit code 0.)"""
    text = mutate("region_bottom: 0.3, batch_size: 15", "region_bottom: 0.91, batch_size: 30",
                  mutate("max_time: 0.3, kinetic", "max_time: 0.02, kinetic"))
    folder = workdir / "inputs" / "insertion-region-full"
    folder.mkdir(parents=True)
    (folder / "bad.yaml").write_text(text)
    existing = run_folder(workdir)
    before = snapshot(existing)
    proc = polysq("run", folder / "bad.yaml", "--quiet", cwd=workdir)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    (line,) = stderr_lines(proc)
    assert re.match(r"stages\[0\] \(packing\): \d+ of 30 particles found no room in the "
                    r"insertion region by stop.max_time = 0.02 s", line), line
    assert "insertion.region_bottom" in line and "stages[0].stop.max_time" in line
    assert snapshot(existing) == before
    (mine,) = [p for p in (workdir / "runs").iterdir() if p != existing]
    assert not (mine / "01_packing" / "done.json").exists()
    assert not (mine / "02_discharge").exists()
    shutil.rmtree(mine)
