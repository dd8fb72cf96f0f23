"""The polysq command line on valid input (bad input: tests/test_config_errors.py)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from polysq_cli.cli import app

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


def test_validate_prints_every_shipped_case():
    paths = [str(p) for p in sorted((ROOT / "configs").rglob("*.yaml"))]
    result = runner.invoke(app, ["validate", *paths])
    assert result.exit_code == 0, result.output
    for name in ("quickstart", "paper-sphere-theta30", "paper-pebble-theta60",
                 "paper-cube-theta30", "sweep 'paper-hopper-angle', 15 cases"):
        assert name in result.output
    assert "Rayleigh" in result.output and "mass [kg]" in result.output


def test_shape_json_matches_api():
    from polysq_cli.api import Shape, mass_properties

    result = runner.invoke(app, ["shape", "--preset", "pebble", "--d-eq", "0.005", "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.output)
    ref = mass_properties(Shape.preset("pebble", d_eq=0.005), 2500.0)
    assert out["mass_kg"] == pytest.approx(ref.mass, rel=1e-15)
    assert out["centroid_m"] == pytest.approx(ref.centroid.tolist(), rel=1e-15)
    assert out["principal_moments_kg_m2"] == pytest.approx(ref.principal_moments.tolist())
    assert out["d_eq_m"] == pytest.approx(0.005, rel=1e-14)
    assert out["class"] == "polysq"


def test_shape_flags_yaml_and_table_agree():
    flags = runner.invoke(app, ["shape", "--rx", "0.006,0.00001", "--ry", "0.006,0.006",
                                "--rz", "0.006,0.006", "--json"])
    snippet = runner.invoke(app, ["shape", "--yaml",
                                  "{rx: [0.006, 0.00001], ry: [0.006, 0.006], rz: [0.006, 0.006]}",
                                  "--json"])
    assert flags.exit_code == snippet.exit_code == 0
    a, b = json.loads(flags.output), json.loads(snippet.output)
    assert a == b
    assert a["mass_kg"] == pytest.approx(1.132858e-3, rel=1e-6)
    table = runner.invoke(app, ["shape", "--preset", "cube", "--d-eq", "0.005"])
    assert table.exit_code == 0 and "principal moments [kg m^2]" in table.output


@pytest.mark.parametrize("command", ["run", "sweep", "report", "validate", "shape"])
def test_every_command_has_meaningful_help(command):
    result = runner.invoke(app, [command, "--help"])
    assert result.exit_code == 0
    assert len(result.output.split()) > 15


def test_console_script_entry_point_runs():
    """`python -m polysq_cli` and the installed `polysq` script are the same app."""
    proc = subprocess.run([sys.executable, "-m", "polysq_cli", "--version"],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0 and proc.stdout.startswith("polysq ")
