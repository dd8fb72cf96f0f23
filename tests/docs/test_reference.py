"""The case-file reference and the JSON Schema: generated from config.schema, up to date, complete.

docs/reference/config.md and polysq.schema.json are committed; these tests regenerate both and
compare. The reference is also checked against the pydantic models directly (every field, its
unit, default, range and meaning), and the JSON Schema against the loader: every shipped case
and sweep file passes, and field-level mistakes that the loader refuses are refused by it too.
"""

from __future__ import annotations

import copy
import json
import re
import types
import typing
from pathlib import Path

import jsonschema
import pytest
from annotated_types import Ge, Gt, Le, Lt
from pydantic import BaseModel, ValidationError
from typer.testing import CliRunner

from polysq_cli.cli import app
from polysq_cli.config import CaseError, parse_case, reference
from polysq_cli.config.load import load_yaml, validate_data
from polysq_cli.config.schema import Case, Sweep

ROOT = Path(__file__).resolve().parents[2]
MARKDOWN = ROOT / "docs" / "reference" / "config.md"
JSON_SCHEMA = ROOT / "polysq.schema.json"
SI_UNITS = {"m", "s", "kg", "Pa", "kg/m^3", "m/s", "m/s^2", "J", "deg", reference.DIMENSIONLESS}
runner = CliRunner()


# -- up to date -----------------------------------------------------------------------------------
def test_reference_markdown_is_up_to_date():
    if MARKDOWN.read_text(encoding="utf-8") != reference.markdown():
        pytest.fail(f"docs/reference/config.md is out of date with polysq_cli/config/schema.py; "
                    f"regenerate it with `{reference.MARKDOWN_COMMAND}`", pytrace=False)


def test_json_schema_file_is_up_to_date():
    if JSON_SCHEMA.read_text(encoding="utf-8") != reference.json_text():
        pytest.fail(f"polysq.schema.json is out of date with polysq_cli/config/schema.py; "
                    f"regenerate it with `{reference.JSON_COMMAND}`", pytrace=False)


# -- the models, read directly --------------------------------------------------------------------
def _models_in(annotation) -> list[type[BaseModel]]:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models_in(arg)]


def all_models() -> dict[str, type[BaseModel]]:
    found: dict[str, type[BaseModel]] = {}
    todo = [Case, Sweep]
    while todo:
        model = todo.pop()
        if model.__name__ in found:
            continue
        found[model.__name__] = model
        for info in model.model_fields.values():
            todo += _models_in(info.annotation)
    return found


def _is_numeric(annotation) -> bool:
    """A number or a tuple/Optional of numbers (bool excluded)."""
    if annotation in (int, float):
        return True
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _is_numeric(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType, tuple):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        return bool(args) and all(_is_numeric(a) for a in args)
    return False


def test_models_are_found():
    assert {"Case", "Sweep", "Material", "ShapeSpec", "Hopper", "PackingStage", "DischargeStage",
            "DischargeStop", "SweepCase"} <= set(all_models())


@pytest.mark.parametrize("name", sorted(all_models()))
def test_every_field_has_a_meaning_and_an_si_unit_where_numeric(name):
    model = all_models()[name]
    for key, info in model.model_fields.items():
        meaning, unit = reference.split_description(info.description)
        assert len(meaning.split()) >= 2, f"{name}.{key}: give a description (one sentence)"
        if _is_numeric(info.annotation):
            assert unit in SI_UNITS, (f"{name}.{key}: a number needs its unit at the end of its "
                                      f"description, one of {sorted(SI_UNITS)}; got {unit!r}")
        else:
            assert unit is None, f"{name}.{key}: not a number, so no unit, got [{unit}]"


def _sections() -> dict[str, dict[str, list[str]]]:
    """model -> key -> cells (key, type, unit, default, allowed, meaning) of the committed page."""
    out: dict[str, dict[str, list[str]]] = {}
    model = None
    for line in MARKDOWN.read_text(encoding="utf-8").splitlines():
        m = re.fullmatch(r"<!-- model: (\w+) -->", line)
        if m:
            model = m.group(1)
            assert model not in out, f"{model} documented twice"
            out[model] = {}
        elif model and line.startswith("| `"):
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
            out[model][cells[0].strip("`")] = cells
    return out


def _bounds(info) -> str | None:
    lo = hi = None
    for c in info.metadata:
        if isinstance(c, Ge):
            lo = f"[{reference._num(c.ge)}"
        elif isinstance(c, Gt):
            lo = f"({reference._num(c.gt)}"
        elif isinstance(c, Le):
            hi = f"{reference._num(c.le)}]"
        elif isinstance(c, Lt):
            hi = f"{reference._num(c.lt)})"
    if lo and hi:
        return f"{lo}, {hi}"
    return None


def test_reference_documents_every_field_with_unit_default_range_and_meaning():
    sections = _sections()
    models = all_models()
    assert set(sections) == set(models)
    for name, model in models.items():
        rows = sections[name]
        assert list(rows) == list(model.model_fields), f"{name}: keys differ from the model"
        for key, info in model.model_fields.items():
            _, kind, unit, default, allowed, meaning = rows[key]
            want_meaning, want_unit = reference.split_description(info.description)
            assert meaning == reference._text(want_meaning), (name, key)
            shown = "" if want_unit is None else (
                "–" if want_unit == reference.DIMENSIONLESS else want_unit)
            assert unit == shown, (name, key)
            if info.is_required():
                assert default == "required", (name, key)
            elif not isinstance(info.default, BaseModel):
                value = json.loads(json.dumps(info.default))   # tuples as lists
                assert default == f"`{reference._flow(value)}`", (name, key, default)
            bounds = _bounds(info)
            if bounds is not None:
                assert bounds in allowed, (name, key, bounds, allowed)
            assert kind, (name, key)


def test_reference_shows_choices_and_ranges_of_the_constraints():
    rows = _sections()
    assert "[0, 85]" in rows["Hopper"]["base_angle_deg"][4]
    assert rows["Hopper"]["base_angle_deg"][2] == "deg"
    for preset in ("sphere", "pebble", "eighth_ellipsoid"):
        assert f"`{preset}`" in rows["ShapeSpec"]["preset"][4]
    assert "each (0, 1e6]" == rows["ShapeSpec"]["rx"][4]
    assert "`packing`" in rows["Case"]["stages"][1] and "`discharge`" in rows["Case"]["stages"][1]
    assert rows["PackingStage"]["kind"][4] == "`packing`"
    assert rows["Case"]["time_step"][3] == "`{rayleigh_fraction: 0.15}`"


# -- the command ----------------------------------------------------------------------------------
def test_schema_command_prints_and_writes(tmp_path):
    md = runner.invoke(app, ["schema", "--markdown"])
    assert md.exit_code == 0 and md.stdout == reference.markdown()
    js = runner.invoke(app, ["schema", "--json"])
    assert js.exit_code == 0 and json.loads(js.stdout) == reference.json_schema()
    target = tmp_path / "schema.json"
    written = runner.invoke(app, ["schema", "--json", "--output", str(target)])
    assert written.exit_code == 0 and written.stdout == ""
    assert target.read_text(encoding="utf-8") == reference.json_text()


@pytest.mark.parametrize("args, needle", [
    ([], "exactly one of --markdown or --json"),
    (["--markdown", "--json"], "exactly one of --markdown or --json"),
    (["--json", "--output", "no/such/folder/schema.json"], "does not exist"),
    (["--json", "--output", "."], "is a folder"),
])
def test_schema_command_bad_flags(args, needle):
    result = runner.invoke(app, ["schema", *args])
    assert result.exit_code == 2
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], result.stderr


# -- the JSON Schema against the files and the loader ----------------------------------------------
@pytest.fixture(scope="module")
def validator():
    schema = json.loads(JSON_SCHEMA.read_text(encoding="utf-8"))
    jsonschema.Draft7Validator.check_schema(schema)
    return jsonschema.Draft7Validator(schema)


SHIPPED = sorted([*ROOT.glob("configs/**/*.yaml"), *ROOT.glob("tests/data/*.yaml"),
                  *ROOT.glob("docs/examples/*.yaml")])


def test_shipped_files_are_found():
    names = {p.name for p in SHIPPED}
    assert {"quickstart.yaml", "paper_shapes.yaml", "tiny_case.yaml", "tiny_sweep.yaml"} <= names


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(ROOT)))
def test_shipped_files_validate_against_the_json_schema(validator, path):
    data = load_yaml(path.read_text(encoding="utf-8"))
    errors = [f"{'.'.join(map(str, e.absolute_path))}: {e.message}"
              for e in validator.iter_errors(data)]
    assert not errors, errors


QUICKSTART = load_yaml((ROOT / "configs" / "quickstart.yaml").read_text(encoding="utf-8"))
SWEEP = load_yaml((ROOT / "configs" / "sweeps" / "paper_hopper_angle.yaml").read_text("utf-8"))


def _edit(base: dict, path: tuple, value) -> dict:
    data = copy.deepcopy(base)
    node = data
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    return data


CASE_EDITS = {
    # field-level mistakes: the loader and the JSON Schema both refuse them
    "unknown-key": (("colour",), "red", False),
    "angle-90": (("geometry", "hopper", "base_angle_deg"), 90.0, False),
    "unknown-preset": (("species", 0, "shape"), {"preset": "dodecahedron"}, False),
    "stage-kind": (("stages", 1, "kind"), "drain", False),
    "count-text": (("species", 0, "count"), "300", False),
    "count-boolean": (("species", 0, "count"), True, False),
    "d_eq-in-mm": (("species", 0, "d_eq"), 5, False),
    "gravity-2d": (("gravity",), [0.0, -9.81], False),
    "window-3": (("stages", 1, "flow_rate_window"), [0.2, 0.5, 0.8], False),
    "material-name": (("materials",), {"my glass": {}}, False),
    "blockiness-1": (("species", 0, "shape"), {"preset": "cube", "blockiness": 1}, False),
    "unknown-material-key": (("materials", "glass", "stiffness"), 1.0, False),
    # valid variations: both accept them
    "explicit-dt": (("time_step",), {"dt": 1.0e-6}, True),
    "superquadric": (("species", 0, "shape"), {"semi_axes": [1, 2, 3], "n1": 4, "n2": 3}, True),
    "polysq": (("species", 0, "shape"), {"rx": [1, 0.5], "ry": [1, 1], "rz": [0.7, 0.7]}, True),
    "silo": (("geometry", "hopper", "base_angle_deg"), 0, True),
}


def _accepts(load, error) -> bool:
    """Whether ``load()`` accepts its input (False when it raises ``error``)."""
    try:
        load()
    except error:
        return False
    return True


@pytest.mark.parametrize("name", list(CASE_EDITS))
def test_json_schema_agrees_with_the_loader_on_cases(validator, name):
    path, value, valid = CASE_EDITS[name]
    data = _edit(QUICKSTART, path, value)
    schema_ok = validator.is_valid(data)
    loader_ok = _accepts(lambda: parse_case(json.dumps(data), "case.yaml"), CaseError)
    assert schema_ok == loader_ok == valid, (name, schema_ok, loader_ok)


SWEEP_EDITS = {
    "unknown-key": (("grd",), {"seed": [1, 2]}, False),
    "grid-value-not-a-list": (("grid", "geometry.hopper.base_angle_deg"), 45, False),
    "grid-empty-list": (("grid", "seed"), [], False),
    "bad-dotted-path": (("set",), {"geometry..hopper": 1}, False),
    "extra-case": (("cases",), [{"name": "silo", "set": {"geometry.hopper.base_angle_deg": 0}}],
                   True),
    "extra-case-without-set": (("cases",), [{"name": "silo"}], False),
}


@pytest.mark.parametrize("name", list(SWEEP_EDITS))
def test_json_schema_agrees_with_the_loader_on_sweeps(validator, name):
    path, value, valid = SWEEP_EDITS[name]
    data = _edit(SWEEP, path, value)
    schema_ok = validator.is_valid(data)
    loader_ok = _accepts(lambda: validate_data(Sweep, data), ValidationError)
    assert schema_ok == loader_ok == valid, (name, schema_ok, loader_ok)


def test_a_sweep_file_is_checked_as_a_sweep_and_a_case_as_a_case(validator):
    # A case key in a sweep and a sweep key in a case are both refused, by the right branch.
    assert not validator.is_valid({**SWEEP, "species": QUICKSTART["species"]})
    assert not validator.is_valid({**QUICKSTART, "grid": SWEEP["grid"]})
    errors = list(validator.iter_errors(_edit(SWEEP, ("grid",), {"seed": 1})))
    assert errors and all("definitions/Sweep" in "/".join(map(str, e.schema_path)) or
                          "then" in list(e.schema_path) for e in errors)
