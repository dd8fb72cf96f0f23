"""Write a new case from the quick start, with another hopper and another shape, and validate it.

    .venv/bin/python docs/examples/new_case.py [--out DIR]

1. Read configs/quickstart.yaml with polysq's own YAML rules (``5.0e8`` is a number).
2. Change the hopper base angle from 60 to 45 degrees, widen the orifice, and replace the pebble
   by a blocky poly-superquadric given by its six semi-axes (proportions) and a blockiness.
3. Write it to DIR/hopper45-blocky.yaml, with the modeline that lets an editor check it against
   polysq.schema.json while you type.
4. Check it with ``polysq validate`` (shapes, exact masses, time step; exit code 0) and load it
   from Python as the solver will get it.
5. Show what a mistake looks like: the same case with base_angle_deg: 90 is refused with exit
   code 2 and one line naming the file, the line, the key and what is allowed.

Nothing is run here: ``polysq run DIR/hopper45-blocky.yaml`` runs it (the quick start it is made
from takes about 3 minutes on 2 cores, benchmarks/RESULTS.md; this run time is not measured).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

from polysq_cli.config import derive, load_case
from polysq_cli.config.load import load_yaml

ROOT = Path(__file__).resolve().parents[2]
QUICKSTART = ROOT / "configs" / "quickstart.yaml"
SCHEMA = ROOT / "polysq.schema.json"


def polysq(*args, expect: int = 0) -> subprocess.CompletedProcess:
    """Run ``polysq ARGS`` (the installed command line), print what it prints, check its exit
    code."""
    print("$ polysq " + " ".join(map(str, args)), flush=True)
    proc = subprocess.run([sys.executable, "-m", "polysq_cli", *map(str, args)],
                          capture_output=True, text=True)
    print(proc.stdout + proc.stderr, end="", flush=True)
    if proc.returncode != expect:
        raise SystemExit(f"polysq {args[0]} exited with {proc.returncode}, expected {expect}")
    return proc


def new_case() -> dict:
    """The quick start with a 45-degree hopper and a blocky poly-superquadric."""
    data = load_yaml(QUICKSTART.read_text(encoding="utf-8"))
    data["name"] = "hopper45-blocky"
    data["description"] = "300 blocky poly-superquadrics, hopper base angle 45 deg, 22 mm orifice"
    hopper = data["geometry"]["hopper"]
    hopper["base_angle_deg"] = 45.0
    hopper["orifice_length"] = hopper["orifice_width"] = 0.022          # m
    data["species"][0] = {
        "name": "blocky",
        # rx+ : rx-, ry+ : ry-, rz+ : rz- are proportions; d_eq below sets the size exactly.
        "shape": {"rx": [1.0, 0.6], "ry": [0.8, 0.8], "rz": [0.7, 0.5], "blockiness": 4},
        "d_eq": 0.005,                                                   # m
        "count": 300,
    }
    return data


def write_case(data: dict, path: Path) -> Path:
    header = (f"# yaml-language-server: $schema={SCHEMA.as_posix()}\n"
              "# Written by docs/examples/new_case.py. SI units (m, kg, s, Pa); angles in "
              "degrees.\n")
    path.write_text(header + yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def main(argv=None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None,
                        help="folder for the new case file (default: a new temporary folder)")
    args = parser.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="polysq-new-case-"))
    out.mkdir(parents=True, exist_ok=True)

    path = write_case(new_case(), out / "hopper45-blocky.yaml")
    polysq("validate", path)

    case, warnings = load_case(path)          # what `polysq run` would get
    species = case.species[0]
    shape = derive.species_shape(species)
    material = case.materials[derive.species_material_name(case, species)]
    props = shape.mass_properties(material.density)
    print(f"case {case.name}: base angle {case.geometry.hopper.base_angle_deg:g} deg, "
          f"shape class {shape.shape_class_name}, semi-axes {shape.semi_axes.round(6).tolist()} m, "
          f"n1 = n2 = {shape.n1:g}, particle mass {props.mass:.4e} kg, "
          f"time step {derive.resolved_time_step(case):.3e} s, {len(warnings)} warning(s)")

    broken = new_case()
    broken["geometry"]["hopper"]["base_angle_deg"] = 90.0
    bad = write_case(broken, out / "broken.yaml")
    proc = polysq("validate", bad, expect=2)
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    print(f"new case: {path}")
    return path


if __name__ == "__main__":
    main()
