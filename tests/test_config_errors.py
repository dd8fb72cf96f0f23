"""Bad case files: every problem must come back as one line ``FILE:LINE: yaml.path = value: ...``.

The parametrized cases are built by mutating the parsed ``configs/quickstart.yaml`` (deep copy,
mutate, ``yaml.safe_dump``) or given as raw text. Expected line numbers are computed from the
dumped text itself (by locating the offending key), never hard-coded.

The CLI tests run ``python -m polysq_cli`` in a subprocess and check exit codes, the one-line-per-
problem contract on stderr, that no traceback leaks, and that validating writes no files.
"""

from __future__ import annotations

import copy
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from polysq_cli.config import CaseError, load_case, parse_case

REPO = Path(__file__).resolve().parents[1]
QUICKSTART = REPO / "configs" / "quickstart.yaml"
QUICKSTART_TEXT = QUICKSTART.read_text(encoding="utf-8")
BASE = yaml.safe_load(QUICKSTART_TEXT)

# ``case.yaml[:LINE[:COL]]: REST``
LINE_RE = re.compile(r"^case\.yaml(?::(\d+))?(?::(\d+))?: (.*)$")


# -- helpers to build cases ---------------------------------------------------------------------
def mutated(*edits) -> str:
    """Deep-copy the quickstart data, apply ``edits`` (callables on the dict), dump as YAML."""
    data = copy.deepcopy(BASE)
    for edit in edits:
        edit(data)
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False)


def put(path: tuple, value):
    def edit(data):
        node = data
        for part in path[:-1]:
            node = node[part]
        node[path[-1]] = copy.deepcopy(value)
    return edit


def drop(path: tuple):
    def edit(data):
        node = data
        for part in path[:-1]:
            node = node[part]
        del node[path[-1]]
    return edit


def text_replace(old: str, new: str) -> str:
    assert QUICKSTART_TEXT.count(old) == 1, old
    return QUICKSTART_TEXT.replace(old, new)


def line_of(text: str, needles: tuple[str, ...]) -> int:
    """1-based line of the last needle, each searched after the previous one's line.

    A needle matches a line whose content, after indentation and any ``- `` list markers, starts
    with it; so ``("stages:", "kind: discharge")`` is the ``kind: discharge`` line under stages.
    """
    lines = text.splitlines()
    start = 0
    hit = None
    for needle in needles:
        for i in range(start, len(lines)):
            content = re.sub(r"^\s*(?:-\s+)*", "", lines[i])
            if content.startswith(needle):
                hit = i
                break
        else:
            raise AssertionError(f"needle {needle!r} not found after line {start + 1}:\n{text}")
        start = hit + 1
    return hit + 1


def case(id, text, path=None, value=None, needles=None, contains=()):
    """One malformed case.

    path: YAML path that must start the message of some line (``path = value`` or ``path:``).
    value: how the offending value must be shown after the path (``path = value``).
    needles: locate the offending key in ``text``; that line must prefix the message.
    contains: substrings the matching line (or, without a path, some line) must contain.
    """
    return pytest.param(text, path, value, needles, tuple(contains), id=id)


def _swap_stages(data):
    data["stages"].reverse()


def _dup_species(data):
    data["species"].append(copy.deepcopy(data["species"][0]))


def _several_materials(data):
    data["materials"]["steel"] = {"density": 7800.0, "youngs_modulus": 2.0e11,
                                  "poisson_ratio": 0.3}


SHAPE = ("species", 0, "shape")
GLASS = ("materials", "glass")
HOPPER = ("geometry", "hopper")
RX = {"rx": [0.5, 0.5], "ry": [0.5, 0.5], "rz": [0.5, 0.5]}

CASES = [
    # --- YAML level -----------------------------------------------------------------------------
    case("yaml-syntax-mapping-in-value",
         text_replace("    count: 300\n", "    count: 300: 5\n"),
         needles=("count: 300: 5",), contains=["YAML syntax error"]),
    case("yaml-syntax-tab-indent",
         text_replace("seed: 1\n", "seed: 1\n\tgravity: [0, 0, -9.81]\n"),
         needles=("gravity",), contains=["YAML syntax error"]),
    case("yaml-syntax-unclosed-flow",
         "name: x\nspecies: [a, b\n", contains=["YAML syntax error"]),
    case("yaml-duplicate-top-key",
         text_replace("seed: 1\n", "seed: 1\nseed: 2\n"),
         needles=("seed: 1", "seed: 2"), contains=["duplicate key 'seed'", "first given on line"]),
    case("yaml-duplicate-nested-key",
         text_replace("    sliding_friction: 0.3\n",
                      "    sliding_friction: 0.3\n    sliding_friction: 0.4\n"),
         needles=("sliding_friction: 0.3", "sliding_friction: 0.4"),
         contains=["duplicate key 'sliding_friction'"]),
    case("yaml-empty-file", "", contains=["empty", "mapping"]),
    case("yaml-comments-only", "# nothing here\n\n", contains=["empty", "mapping"]),
    case("yaml-top-level-list", "- name: quickstart\n- seed: 1\n", contains=["list", "mapping"]),
    case("yaml-top-level-scalar", "just a string\n", contains=["str", "mapping"]),

    # --- unknown keys at several depths -------------------------------------------------------
    case("unknown-top-level", mutated(put(("colour",), "red")), "colour",
         needles=("colour:",), contains=["unknown key", "allowed keys"]),
    case("unknown-material-key", mutated(put(GLASS + ("densty",), 2500.0)),
         "materials.glass.densty", needles=("materials:", "glass:", "densty:"),
         contains=["unknown key", "did you mean 'density'"]),
    case("unknown-shape-key", mutated(put(SHAPE + ("colour",), "red")),
         "species[0].shape.colour", needles=("species:", "shape:", "colour:"),
         contains=["unknown key", "preset"]),
    case("unknown-hopper-key", mutated(put(HOPPER + ("angle",), 30.0)),
         "geometry.hopper.angle", needles=("hopper:", "angle:"), contains=["unknown key"]),
    case("unknown-discharge-stop-key", mutated(put(("stages", 1, "stop", "max_tme"), 1.0)),
         "stages[1].stop.max_tme", needles=("stages:", "kind: discharge", "stop:", "max_tme:"),
         contains=["unknown key", "did you mean 'max_time'"]),

    # --- wrong types --------------------------------------------------------------------------
    case("type-d_eq-with-unit", mutated(put(("species", 0, "d_eq"), "5 mm")),
         "species[0].d_eq", "'5 mm'", ("d_eq:",), ["number"]),
    case("type-count-string", mutated(put(("species", 0, "count"), "many")),
         "species[0].count", "'many'", ("count:",), ["integer"]),
    case("type-seed-list", mutated(put(("seed",), [1, 2])),
         "seed", "[1, 2]", ("seed:",), ["integer"]),
    case("type-count-fractional", mutated(put(("species", 0, "count"), 400.5)),
         "species[0].count", "400.5", ("count:",), ["integer"]),

    # --- zero / negative sizes ----------------------------------------------------------------
    case("size-d_eq-zero", mutated(put(("species", 0, "d_eq"), 0.0)),
         "species[0].d_eq", "0.0", ("d_eq:",), ["greater than 0"]),
    case("size-d_eq-negative", mutated(put(("species", 0, "d_eq"), -0.005)),
         "species[0].d_eq", "-0.005", ("d_eq:",), ["greater than 0"]),
    case("size-container-length-zero", mutated(put(("geometry", "container", "length"), 0.0)),
         "geometry.container.length", "0.0", ("container:", "length:"), ["greater than 0"]),
    case("size-container-width-negative",
         mutated(put(("geometry", "container", "width"), -0.075)),
         "geometry.container.width", "-0.075", ("container:", "width:"), ["greater than 0"]),
    case("size-orifice-width-zero", mutated(put(HOPPER + ("orifice_width",), 0.0)),
         "geometry.hopper.orifice_width", "0.0", ("hopper:", "orifice_width:"),
         ["greater than 0"]),
    case("size-count-zero", mutated(put(("species", 0, "count"), 0)),
         "species[0].count", "0", ("count:",), ["greater than 0"]),

    # --- blockiness ---------------------------------------------------------------------------
    case("blockiness-n1-below-2", mutated(put(SHAPE, {"preset": "sphere", "n1": 1.5})),
         "species[0].shape.n1", "1.5", ("shape:", "n1:"), ["greater than or equal to 2"]),
    case("blockiness-n2-below-2", mutated(put(SHAPE, {"preset": "cube", "n2": 1.0})),
         "species[0].shape.n2", "1.0", ("shape:", "n2:"), ["greater than or equal to 2"]),
    case("blockiness-via-blockiness", mutated(put(SHAPE, {"preset": "cube", "blockiness": 1})),
         "species[0].shape.blockiness", "1", ("shape:", "blockiness:"),
         ["greater than or equal to 2"]),
    case("blockiness-semi-axes-n1", mutated(put(SHAPE, {"semi_axes": [0.5, 0.5, 0.5],
                                                        "n1": 0.5})),
         "species[0].shape.n1", "0.5", ("shape:", "n1:"), ["greater than or equal to 2"]),

    # --- poly-superquadric radii and shape forms ----------------------------------------------
    case("radius-rx-minus-negative", mutated(put(SHAPE, {**RX, "rx": [0.5, -0.5]})),
         "species[0].shape.rx[1]", "-0.5", ("shape:", "rx:", "0.5", "-0.5"),
         ["greater than 0"]),
    case("radius-rz-plus-zero", mutated(put(SHAPE, {**RX, "rz": [0.0, 0.5]})),
         "species[0].shape.rz[0]", "0.0", ("shape:", "rz:", "0.0"), ["greater than 0"]),
    case("radius-semi-axes-zero", mutated(put(SHAPE, {"semi_axes": [0.5, 0.0, 0.5]})),
         "species[0].shape.semi_axes[1]", "0.0", ("shape:", "semi_axes:", "0.5", "0.0"),
         ["greater than 0"]),
    case("radius-rx-single-number", mutated(put(SHAPE, {**RX, "rx": 0.5})),
         "species[0].shape.rx", "0.5", ("shape:", "rx:"), ["list"]),
    case("shape-preset-and-semi-axes",
         mutated(put(SHAPE, {"preset": "sphere", "semi_axes": [0.5, 0.5, 0.5]})),
         "species[0].shape", None, ("species:", "shape:"), ["exactly one of"]),
    case("shape-rx-without-ry-rz", mutated(put(SHAPE, {"rx": [0.5, 0.5]})),
         "species[0].shape", None, ("species:", "shape:"), ["rx, ry, rz"]),
    case("shape-unknown-preset", mutated(put(SHAPE, {"preset": "dodecahedron"})),
         "species[0].shape.preset", "'dodecahedron'", ("shape:", "preset:"), ["'pebble'"]),
    case("shape-blockiness-and-n1", mutated(put(SHAPE, {"preset": "cube", "blockiness": 4,
                                                        "n1": 4})),
         "species[0].shape", None, ("species:", "shape:"), ["not both"]),

    # --- materials ----------------------------------------------------------------------------
    case("material-restitution-and-damping", mutated(put(GLASS + ("normal_damping",), 0.3)),
         "materials.glass", None, ("materials:", "glass:"), ["restitution", "normal_damping"]),
    case("material-restitution-above-1", mutated(put(GLASS + ("restitution",), 1.5)),
         "materials.glass.restitution", "1.5", ("glass:", "restitution:"),
         ["less than or equal to 1"]),
    case("material-poisson-0.5", mutated(put(GLASS + ("poisson_ratio",), 0.5)),
         "materials.glass.poisson_ratio", "0.5", ("glass:", "poisson_ratio:"),
         ["less than 0.5"]),
    case("material-unknown-reference", mutated(put(("species", 0, "material"), "steel")),
         "species[0].material", "'steel'", ("species:", "material:"), ["glass"]),
    case("material-several-none-given", mutated(_several_materials),
         "species[0].material", None, ("species:", "name: pebble"),
         ["required", "glass", "steel"]),

    # --- geometry -----------------------------------------------------------------------------
    case("orifice-longer-than-container", mutated(put(HOPPER + ("orifice_length",), 0.08)),
         "geometry.hopper.orifice_length", "0.08", ("hopper:", "orifice_length:"),
         ["length", "0.04"]),
    case("orifice-as-wide-as-container", mutated(put(HOPPER + ("orifice_width",), 0.04)),
         "geometry.hopper.orifice_width", "0.04", ("hopper:", "orifice_width:"),
         ["width", "0.04"]),
    case("base-angle-90", mutated(put(HOPPER + ("base_angle_deg",), 90.0)),
         "geometry.hopper.base_angle_deg", "90.0", ("hopper:", "base_angle_deg:"), ["85"]),
    case("base-angle-negative", mutated(put(HOPPER + ("base_angle_deg",), -5.0)),
         "geometry.hopper.base_angle_deg", "-5.0", ("hopper:", "base_angle_deg:"),
         ["greater than or equal to 0"]),

    # --- stages -------------------------------------------------------------------------------
    case("stage-unknown-kind", mutated(put(("stages", 1, "kind"), "drain")),
         "stages[1].kind", "'drain'", ("stages:", "kind: drain"), ["packing", "discharge"]),
    case("stage-discharge-only", mutated(drop(("stages", 0))),
         "stages[0].kind", "'discharge'", ("stages:", "kind: discharge"), ["packing stage"]),
    case("stage-discharge-before-packing", mutated(_swap_stages),
         "stages[0].kind", "'discharge'", ("stages:", "kind: discharge"), ["packing stage"]),
    case("stage-flow-rate-window-reversed",
         mutated(put(("stages", 1, "flow_rate_window"), [0.8, 0.2])),
         "stages[1].flow_rate_window", "[0.8, 0.2]", ("stages:", "flow_rate_window:"),
         ["smaller"]),
    case("stage-packing-batch-size-zero",
         mutated(put(("stages", 0, "insertion", "batch_size"), 0)),
         "stages[0].insertion.batch_size", "0", ("stages:", "insertion:", "batch_size:"),
         ["greater than 0"]),

    # --- species and fitting ------------------------------------------------------------------
    case("species-duplicate-name", mutated(_dup_species),
         "species[1].name", "'pebble'", ("species:", "name: pebble", "name: pebble"),
         ["duplicate", "species[0]"]),
    case("species-too-many-particles", mutated(put(("species", 0, "count"), 1_000_000)),
         "species[0].count", "1000000", ("count:",), ["cannot fit"]),
    case("species-d_eq-in-mm", mutated(put(("species", 0, "d_eq"), 5)),
         "species[0].d_eq", "5", ("d_eq:",), ["mm"]),
    case("species-d_eq-does-not-fit", mutated(put(("species", 0, "d_eq"), 0.5)),
         "species[0].d_eq", "0.5", ("d_eq:",), ["does not fit", "metres"]),

    # --- time step ----------------------------------------------------------------------------
    case("time-step-both", mutated(put(("time_step",), {"dt": 1e-6, "rayleigh_fraction": 0.2})),
         "time_step", None, ("time_step:",), ["dt", "rayleigh_fraction"]),
    case("time-step-neither", mutated(put(("time_step",), {})),
         "time_step", None, ("time_step:",), ["dt", "rayleigh_fraction"]),

    # --- beyond the checklist: inputs that currently slip through or crash ---------------------
    # A YAML boolean (``count: yes``) is not a particle count; pydantic's lax mode turns it into 1.
    case("type-count-boolean", mutated(put(("species", 0, "count"), True)),
         "species[0].count", "true", ("count:",), ["integer"]),
    # A non-string mapping key (valid YAML) must be a CaseError, not a TypeError traceback.
    case("yaml-unhashable-key", text_replace("seed: 1\n", "seed: 1\n? [a, b]\n: 1\n"),
         needles=("seed: 1", "? [a, b]"), contains=["YAML"]),
    # An explicit tag whose value does not convert must be a CaseError, not a ValueError.
    case("yaml-bad-float-tag", text_replace("d_eq: 0.005", "d_eq: !!float five"),
         needles=("d_eq:",), contains=["YAML"]),
    # A material named by a number: the path must be materials.1 on the line of that key,
    # not pydantic's internal "materials[1].[key]".
    case("material-name-not-string",
         mutated(put(("materials",), {1: BASE["materials"]["glass"]})),
         "materials.1", None, ("materials:", "1:"), ["text"]),
]


@pytest.mark.parametrize("text, path, value, needles, contains", CASES)
def test_malformed_case(text, path, value, needles, contains):
    with pytest.raises(CaseError) as info:
        parse_case(text, "case.yaml")
    lines = info.value.lines
    shown = "\n".join(lines)
    assert lines, "CaseError without any line"
    assert str(info.value) == shown
    for ln in lines:
        assert isinstance(ln, str)
        assert ln.startswith("case.yaml"), ln
        assert "\n" not in ln and "\r" not in ln, repr(ln)
        assert LINE_RE.match(ln), f"not 'case.yaml[:LINE[:COL]]: message': {ln!r}"
        assert "Traceback" not in ln

    if path is not None:
        # The line about ``path``: its message starts with the path, then " = value" or ":".
        hits = [ln for ln in lines
                if re.match(re.escape(path) + r"(?: = |: )", LINE_RE.match(ln).group(3))]
        assert hits, f"no line about {path!r}:\n{shown}"
        target = hits[0]
        if value is not None:
            assert LINE_RE.match(target).group(3).startswith(f"{path} = {value}"), \
                f"value {value!r} not shown after {path!r}: {target!r}"
    else:
        target = None

    for part in contains:
        where = [target] if target is not None else lines
        assert any(part in ln for ln in where), f"{part!r} missing in:\n" + "\n".join(where)

    if needles is not None:
        expected = line_of(text, needles)
        where = [target] if target is not None else lines
        assert any(LINE_RE.match(ln).group(1) == str(expected) for ln in where), (
            f"expected prefix case.yaml:{expected}: (the line of {needles[-1]!r}) in:\n"
            + "\n".join(where) + "\n--- text ---\n"
            + "\n".join(f"{i + 1:3}| {t}" for i, t in enumerate(text.splitlines())))


def test_quickstart_is_valid():
    """The base of every mutation is itself valid, so each error above comes from its mutation."""
    parse_case(QUICKSTART_TEXT, "case.yaml")
    parse_case(mutated(), "case.yaml")


def test_several_problems_are_all_reported():
    text = mutated(put(("species", 0, "d_eq"), "5 mm"), put(("species", 0, "count"), "many"),
                   put(("colour",), "red"))
    with pytest.raises(CaseError) as info:
        parse_case(text, "case.yaml")
    starts = sorted(LINE_RE.match(ln).group(3).split(" ")[0].rstrip(":")
                    for ln in info.value.lines)
    assert starts == ["colour", "species[0].count", "species[0].d_eq"], info.value.lines


# -- CLI ----------------------------------------------------------------------------------------
def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def polysq(*args, cwd: Path = REPO) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "polysq_cli", *map(str, args)], cwd=cwd,
                          env=_env(), capture_output=True, text=True, timeout=60)
    assert "Traceback" not in proc.stdout, proc.stdout
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc


def err_lines(proc) -> list[str]:
    return [ln for ln in proc.stderr.splitlines() if ln.strip()]


BAD_FIELDS = mutated(put(("species", 0, "d_eq"), "5 mm"), put(("species", 0, "count"), "many"),
                     put(("colour",), "red"))
BAD_SYNTAX = text_replace("    count: 300\n", "    count: 300: 5\n")
BAD_CROSS = mutated(put(HOPPER + ("orifice_length",), 0.08),
                    put(HOPPER + ("orifice_width",), 0.08))
BAD_FILES = {"fields.yaml": (BAD_FIELDS, 3), "syntax.yaml": (BAD_SYNTAX, 1),
             "cross.yaml": (BAD_CROSS, 2)}


@pytest.mark.parametrize("name", list(BAD_FILES))
def test_cli_validate_bad_file(tmp_path, name):
    text, n_problems = BAD_FILES[name]
    bad = tmp_path / name
    bad.write_text(text, encoding="utf-8")
    proc = polysq("validate", bad)
    assert proc.returncode == 2, proc
    assert proc.stdout == ""
    lines = err_lines(proc)
    assert len(lines) == n_problems, proc.stderr
    with pytest.raises(CaseError) as info:
        load_case(bad)
    assert lines == info.value.lines
    assert all(ln.startswith(f"{bad}:") for ln in lines), lines


@pytest.mark.parametrize("kind", ["missing", "directory", "not-utf8"])
def test_cli_validate_unreadable(tmp_path, kind):
    target = tmp_path / "case.yaml"
    if kind == "directory":
        target.mkdir()
    elif kind == "not-utf8":
        target.write_bytes(b"name: caf\xe9\nseed: 1\n")
    proc = polysq("validate", target)
    assert proc.returncode == 2, proc
    lines = err_lines(proc)
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(str(target)), lines
    assert {"missing": "not found", "directory": "directory",
            "not-utf8": "UTF-8"}[kind] in lines[0]


def test_cli_validate_two_bad_files(tmp_path):
    first, second = tmp_path / "first.yaml", tmp_path / "second.yaml"
    first.write_text(BAD_FIELDS, encoding="utf-8")
    second.write_text(BAD_CROSS, encoding="utf-8")
    proc = polysq("validate", first, second)
    assert proc.returncode == 2, proc
    lines = err_lines(proc)
    assert len(lines) == 3 + 2, proc.stderr
    assert sum(ln.startswith(f"{first}:") for ln in lines) == 3, lines
    assert sum(ln.startswith(f"{second}:") for ln in lines) == 2, lines


def test_cli_run_bad_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(BAD_FIELDS, encoding="utf-8")
    proc = polysq("run", bad)
    assert proc.returncode == 2, proc
    assert len(err_lines(proc)) == 3, proc.stderr
    assert "not implemented" not in proc.stderr


def test_cli_validate_quickstart_prints_species_table():
    proc = polysq("validate", "configs/quickstart.yaml")
    assert proc.returncode == 0, proc
    assert proc.stderr == ""
    for column in ("species", "class", "count", "d_eq [mm]", "mass [kg]", "R_bound [mm]"):
        assert column in proc.stdout, column
    row = next(ln for ln in proc.stdout.splitlines() if " pebble " in ln and "300" in ln)
    assert "1.6362e-04" in row  # mass of any 5 mm d_eq glass body: pi/6 * 0.005^3 * 2500 kg
    assert "quickstart" in proc.stdout


def test_cli_shape_bad_yaml_blockiness():
    proc = polysq("shape", "--yaml", "{preset: cube, blockiness: 1}")
    assert proc.returncode == 2, proc
    lines = err_lines(proc)
    assert len(lines) == 1, proc.stderr
    assert "blockiness" in lines[0] and "2" in lines[0]


def test_cli_shape_rx_single_value():
    proc = polysq("shape", "--rx", "0.1")
    assert proc.returncode == 2, proc
    lines = err_lines(proc)
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("--rx")


def test_cli_shape_yaml_file_not_utf8(tmp_path):
    """``--yaml`` also takes a file; a non-UTF-8 one is bad input (exit 2), not a traceback."""
    spec = tmp_path / "shape.yaml"
    spec.write_bytes(b"{preset: cube}  # caf\xe9\n")
    proc = polysq("shape", "--yaml", spec)
    assert proc.returncode == 2, proc
    assert len(err_lines(proc)) == 1, proc.stderr


def test_cli_shape_long_yaml_snippet():
    """A snippet longer than a file name may be must still be read as YAML, not crash."""
    snippet = "{preset: cube,  " + " " * 300 + "blockiness: 4}"
    proc = polysq("shape", "--yaml", snippet, "--json")
    assert proc.returncode == 0, proc
    assert '"n1": 4.0' in proc.stdout


# -- validating writes nothing ------------------------------------------------------------------
def _snapshot(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def test_cli_validate_writes_no_files(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(BAD_FIELDS, encoding="utf-8")
    good = tmp_path / "good.yaml"
    good.write_text(QUICKSTART_TEXT, encoding="utf-8")
    before = _snapshot(tmp_path)
    assert before == {"bad.yaml", "good.yaml"}

    proc = polysq("validate", "bad.yaml", cwd=tmp_path)
    assert proc.returncode == 2, proc
    assert _snapshot(tmp_path) == before

    # A valid case next to a bad one: still no run folder, cache or log.
    proc = polysq("validate", "good.yaml", "bad.yaml", cwd=tmp_path)
    assert proc.returncode == 2, proc
    assert "quickstart" in proc.stdout
    assert _snapshot(tmp_path) == before

    proc = polysq("run", "bad.yaml", cwd=tmp_path)
    assert proc.returncode == 2, proc
    assert _snapshot(tmp_path) == before
