"""Sweep files: expansion by dotted path, validation of every child case, one-line errors."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from polysq_cli.cli import app
from polysq_cli.config.load import CaseError, load_case
from polysq_cli.sweep.expand import load_sweep, set_path, split_path

ROOT = Path(__file__).resolve().parents[2]
SWEEPS = sorted((ROOT / "configs" / "sweeps").glob("*.yaml"))
runner = CliRunner()


def _sweep(tmp_path: Path, text: str) -> Path:
    shutil.copy(ROOT / "tests" / "data" / "tiny_spheres.yaml", tmp_path / "tiny_spheres.yaml")
    path = tmp_path / "s.yaml"
    path.write_text(text)
    return path


def test_split_and_set_path():
    assert split_path("species.0.shape") == ("species", 0, "shape")
    assert split_path("species[0].shape.n1") == ("species", 0, "shape", "n1")
    data = {"species": [{"shape": {"preset": "sphere"}}]}
    assert set_path(data, ("species", 0, "shape", "blockiness"), 4) is None
    assert data["species"][0]["shape"] == {"preset": "sphere", "blockiness": 4}
    assert set_path(data, ("geometry", "hopper", "base_angle_deg"), 45) is None
    assert data["geometry"] == {"hopper": {"base_angle_deg": 45}}
    assert "out of range" in set_path(data, ("species", 2, "count"), 1)
    assert "not a mapping" in set_path(data, ("species", 0, "shape", "preset", "x"), 1)


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.stem)
def test_shipped_sweeps_expand_to_valid_cases(path):
    plan = load_sweep(path)
    assert plan.warnings == []
    expected = {"paper_hopper_angle": 15, "paper_blockiness": 20, "paper_shapes": 24}
    assert len(plan.cases) == expected[path.stem]
    for sc in plan.cases:
        assert sc.case.species[0].count == 6000 and sc.case.species[0].d_eq == 0.005
        assert Path(sc.case.output.directory) == plan.folder and plan.folder.is_absolute()


def test_grid_is_a_cartesian_product_applied_in_key_order():
    plan = load_sweep(ROOT / "configs" / "sweeps" / "paper_blockiness.yaml")
    combos = [(sc.case.geometry.hopper.base_angle_deg, sc.case.species[0].shape.preset,
               sc.case.species[0].shape.blockiness) for sc in plan.cases]
    assert combos[0] == (30.0, None, 2.0) and combos[5] == (30.0, "pebble", 2.0)
    assert combos[-1] == (60.0, "pebble", 10.0)
    assert len(set(combos)) == 20
    # The superquadric rows keep the shape they were given, with the swept blockiness on top.
    assert plan.cases[1].case.species[0].shape.semi_axes == (1.0, 1.0, 1.0)
    assert [sc.name for sc in plan.cases[:2]] == ["paper-blockiness-001", "paper-blockiness-002"]
    base, _ = load_case(ROOT / "configs" / "paper" / "sphere_theta30.yaml")
    assert plan.cases[0].case.materials == base.materials


def test_set_and_extra_cases(tmp_path):
    path = _sweep(tmp_path, """
name: s
base: tiny_spheres.yaml
set: {species.0.count: 20}
grid: {geometry.hopper.base_angle_deg: [45]}
cases:
  - {name: silo, set: {geometry.hopper.base_angle_deg: 0}}
  - set:
      species[0].shape: {preset: cube}
      seed: 7
output: {directory: out}
""")
    plan = load_sweep(path)
    assert [sc.name for sc in plan.cases] == ["s-001", "silo", "s-003"]
    assert all(sc.case.species[0].count == 20 for sc in plan.cases)
    assert plan.cases[1].case.geometry.hopper.base_angle_deg == 0.0
    assert plan.cases[2].case.species[0].shape.preset == "cube" and plan.cases[2].case.seed == 7
    assert plan.parameters == ["geometry.hopper.base_angle_deg", "species[0].shape", "seed"]
    assert plan.cases[2].params == {"species[0].shape": {"preset": "cube"}, "seed": 7}


BAD = {
    "value out of range, at its grid line": (
        "grid:\n  geometry.hopper.base_angle_deg: [45, 95]\n",
        ["s.yaml:4: case s-002: geometry.hopper.base_angle_deg = 95", "85"]),
    "unknown key in a path": (
        "grid:\n  geometry.hoper.base_angle_deg: [45]\n",
        ["s.yaml:4:", "geometry.hoper", "did you mean 'hopper'"]),
    "index out of range": (
        "grid:\n  species.3.count: [10]\n",
        ["s.yaml:4: grid.species.3.count[0]", "1 item(s)"]),
    "path through a number": (
        "set:\n  seed.x: 1\ngrid: {seed: [1]}\n",
        ["s.yaml:4: set.seed.x", "not a mapping"]),
    "no grid and no cases": ("", ["needs a grid"]),
    "grid values not a list": ("grid: {seed: 3}\n", ["grid.seed = 3", "list"]),
    "empty value list": ("grid: {seed: []}\n", ["grid.seed", "at least 1"]),
    "malformed dotted path": ("grid: {'a..b': [1]}\n", ["grid.a..b", "pattern"]),
    "unknown sweep key": ("grids: {seed: [1]}\n", ["unknown key (did you mean 'grid'?)"]),
    "duplicate case names": (
        "cases:\n  - {name: x, set: {seed: 1}}\n  - {name: x, set: {seed: 2}}\n",
        ["case x: duplicate case name"]),
    "wrong type in an extra case": (
        "cases:\n  - {set: {species.0.count: many}}\n",
        ["s.yaml:4: case s-001: species[0].count = 'many'", "integer"]),
    "orifice larger than the box": (
        "grid: {geometry.hopper.orifice_length: [0.05]}\n",
        ["s.yaml:3: case s-001: geometry.hopper.orifice_length"]),
}


@pytest.mark.parametrize("name", list(BAD))
def test_bad_sweeps_give_one_line_per_problem(tmp_path, name):
    body, fragments = BAD[name]
    path = _sweep(tmp_path, f"name: s\nbase: tiny_spheres.yaml\n{body}"
                            f"output: {{directory: {tmp_path / 'out'}}}\n")
    with pytest.raises(CaseError) as err:
        load_sweep(path)
    text = "\n".join(err.value.lines)
    for fragment in fragments:
        assert fragment in text, text
    result = runner.invoke(app, ["sweep", str(path)])
    assert result.exit_code == 2
    assert "Traceback" not in result.output
    assert all(str(path) in line for line in result.output.strip().splitlines())
    assert not (tmp_path / "out").exists()


def test_bad_base_is_reported_at_the_base_files_line(tmp_path):
    (tmp_path / "base.yaml").write_text(
        (ROOT / "tests" / "data" / "tiny_spheres.yaml").read_text().replace(
            "count: 60", "count: -4"))
    (tmp_path / "s.yaml").write_text("name: s\nbase: base.yaml\ngrid: {seed: [1, 2]}\n")
    with pytest.raises(CaseError) as err:
        load_sweep(tmp_path / "s.yaml")
    (line,) = err.value.lines
    assert line.startswith(f"{tmp_path / 'base.yaml'}:6: species[0].count = -4")
    missing = tmp_path / "m.yaml"
    missing.write_text("name: s\nbase: nowhere.yaml\ngrid: {seed: [1]}\n")
    with pytest.raises(CaseError) as err:
        load_sweep(missing)
    assert err.value.lines == [f"{missing}:2: base = 'nowhere.yaml': "
                               f"{tmp_path / 'nowhere.yaml'}: file not found"]


def test_validate_checks_sweep_files(tmp_path):
    good = ROOT / "configs" / "sweeps" / "paper_shapes.yaml"
    result = runner.invoke(app, ["validate", str(good)])
    assert result.exit_code == 0 and "24 cases" in result.output
    bad = _sweep(tmp_path, "name: s\nbase: tiny_spheres.yaml\ngrid: {seed: [-1]}\n")
    result = runner.invoke(app, ["validate", str(bad)])
    assert result.exit_code == 2 and "case s-001: seed = -1" in result.output
