"""Find the runs under a path and build the flow-rate table (one row per case).

``collect(PATH)`` accepts three kinds of folder:

- a **sweep folder** (holds ``sweep.json``): its case list, swept parameters and statuses, in the
  sweep's order;
- a **run folder** (holds ``config.resolved.yaml``): one case;
- any other folder: the run folders one or two levels below it, sorted by path; the swept
  parameters are the dotted paths of the resolved configs whose values differ between the runs
  (``name``, ``description`` and ``output.*`` never count; ``seed`` does, a seed study is a sweep).

A run is read from its files only (resolved config, the discharge stage's ``done.json``,
``summary.json`` and ``discharge.csv``); the engine is never imported. A case whose discharge stage
has not finished is not an error: it gets its status and no Q*. A damaged run folder (unreadable
config, a finished stage with a missing or corrupt summary or curve) or a path holding no runs
raises ``ReportError`` with one line naming the file and the fix.

Table columns, units in the names (SI): ``case``, ``folder`` (relative to PATH), ``status``
(done | failed | pending | running | incomplete | missing | no discharge), ``finished``
(discharged | jammed | time limit; empty unless done), ``jammed``, ``note`` (why Q* is missing or
what to keep in mind), one column per swept parameter named by its dotted path (dicts and lists
rendered as short text, a shape as its label), the derived ``base_angle_deg`` (NaN without a
hopper: a closed floor), ``shape``, ``shape_family`` (the label without the blockiness),
``shape_class``, ``n1``, ``n2``, ``d_eq_m``, ``n_particles``, then ``q_star_kg_s``,
``fit_fraction_lo``, ``fit_fraction_hi``, ``fit_t_start_s``, ``fit_t_end_s``, ``r2``,
``fit_points``, ``bed_mass_kg``, ``discharged_mass_kg``, ``discharged_fraction``,
``discharge_time_s`` (simulated after the gate opened), ``discharge_wall_time_s`` and
``wall_time_s`` (all stages).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Sequence

import pandas as pd

from polysq_cli.config.derive import spec_shape, species_shape
from polysq_cli.config.load import CaseError, parse_case, validate_data
from polysq_cli.config.schema import Case, DischargeStage, ShapeSpec
from polysq_cli.report import ReportError

SWEEP_FILE = "sweep.json"
CONFIG_FILE = "config.resolved.yaml"
SWEEP_STATUSES = ("done", "failed", "pending", "running")
DISCHARGE_KEYS = ("time_s", "discharged_fraction")
SHAPE_PATH = re.compile(r"^(species\.\d+\.shape)(\.|$)")
"""Parameters that set (part of) a species' shape; group 1 is the whole shape."""
HOPPER_PATH = re.compile(r"^geometry\.hopper(\.|$)")
"""Parameters that set (part of) the hopper."""
# Config paths that name or file a run rather than change its physics.
_NOT_PARAMETERS = re.compile(r"^(name|description|output)(\.|$)")
_SHAPE_SPEC = re.compile(r"^species\.\d+\.shape$")
_RERUN = "rerun the case with `polysq run CASE.yaml --force`"
_RERUN_SWEEP = "rerun the sweep with `polysq sweep SWEEP.yaml`"
_ABSENT = "<absent>"


@dataclass(frozen=True)
class Run:
    """One case as read from its run folder.

    ``params`` holds the raw value of each swept parameter (by dotted path); ``case`` is None
    when the folder holds no resolved config yet (a pending sweep case); ``summary`` and ``done``
    are the discharge stage's files, None until it has finished; ``discharge`` is its
    discharged-mass curve (partial for an unfinished stage, None when there is none);
    ``wall_time_s`` sums the wall time of every stage of a finished run (s).
    """

    name: str
    folder: Path
    status: str
    note: str
    params: dict[str, Any]
    case: Case | None = None
    summary: dict | None = None
    done: dict | None = None
    discharge: pd.DataFrame | None = None
    wall_time_s: float = math.nan


@dataclass(frozen=True)
class Collection:
    """Runs found under ``path`` (``kind``: "sweep", "run" or "runs"), the swept parameters
    in grid or config order, and the flow-rate table (one row per run, same order)."""

    path: Path
    kind: str
    parameters: tuple[str, ...]
    runs: tuple[Run, ...]
    table: pd.DataFrame


# -- reading files --------------------------------------------------------------------------------
def _read_json(path: Path, what: str, fix: str = _RERUN) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) else str(exc).splitlines()[0]
        raise ReportError(f"{path}: cannot read the {what} ({reason}); {fix}") from None


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _is_pair(x: Any, optional: bool) -> bool:
    return isinstance(x, list) and len(x) == 2 and all(
        _is_number(v) or (optional and v is None) for v in x)


# What ``pipeline.runner`` writes into summary.json, as checks of each value.
_SUMMARY_CHECKS = {
    "q_star_kg_s": lambda x: x is None or _is_number(x),
    "flow_rate_window": lambda x: _is_pair(x, False),
    "window_time_s": lambda x: _is_pair(x, True),
    "r2": lambda x: x is None or _is_number(x),
    "fit_points": lambda x: isinstance(x, int) and not isinstance(x, bool),
    "bed_mass_kg": _is_number,
    "discharged_mass_kg": _is_number,
    "discharged_fraction": _is_number,
    "jammed": lambda x: isinstance(x, bool),
    "finished": lambda x: isinstance(x, str),
    "wall_time_s": _is_number,
}


def _read_summary(path: Path, done: dict) -> dict:
    """The discharge summary (summary.json, else the copy in done.json), checked key by key."""
    if path.exists():
        summary = _read_json(path, "discharge summary")
    elif isinstance(done.get("summary"), dict):
        summary = done["summary"]
    else:
        raise ReportError(f"{path}: missing although the stage has finished; {_RERUN}")
    bad = [k for k, ok in _SUMMARY_CHECKS.items()
           if not isinstance(summary, dict) or k not in summary or not ok(summary[k])]
    if bad:
        raise ReportError(f"{path}: not a discharge summary (missing or invalid: "
                          f"{', '.join(bad)}); {_RERUN}")
    return summary


def _read_stage_record(path: Path) -> dict:
    done = _read_json(path, "stage record")
    if not isinstance(done, dict):
        raise ReportError(f"{path}: not a stage record; {_RERUN}")
    return done


def _record_number(done: dict, key: str) -> float:
    value = done.get(key)
    return float(value) if _is_number(value) else math.nan


def _read_discharge_csv(path: Path) -> pd.DataFrame:
    try:
        curve = pd.read_csv(path)
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise ReportError(f"{path}: cannot read the discharge curve "
                          f"({str(exc).splitlines()[0]}); {_RERUN}") from None
    missing = [c for c in DISCHARGE_KEYS if c not in curve.columns]
    if missing or not all(pd.api.types.is_numeric_dtype(curve[c]) for c in DISCHARGE_KEYS):
        raise ReportError(f"{path}: the discharge curve needs numeric columns "
                          f"{', '.join(DISCHARGE_KEYS)}; {_RERUN}")
    return curve


def _read_partial_curve(path: Path) -> pd.DataFrame | None:
    """The curve of a stage still running or interrupted: its last line may be half written, so
    rows that do not parse are dropped and an unreadable file gives None instead of an error."""
    try:
        curve = pd.read_csv(path, on_bad_lines="skip")
        curve = curve[list(DISCHARGE_KEYS)].apply(pd.to_numeric, errors="coerce").dropna()
    except (OSError, ValueError, KeyError, pd.errors.ParserError):
        return None
    return curve if len(curve) else None


def read_case(folder: Path) -> Case:
    """The validated case of a run folder's ``config.resolved.yaml``."""
    path = folder / CONFIG_FILE
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) else "not UTF-8 text"
        raise ReportError(f"{path}: cannot read ({reason}); {_RERUN}") from None
    try:
        case, _ = parse_case(text, str(path))
    except CaseError as exc:
        raise ReportError(f"{exc.lines[0]} (written by another polysq version? {_RERUN})") \
            from None
    return case


def discharge_stage(case: Case) -> tuple[str, DischargeStage] | None:
    """Folder name (``NN_<name>``) and settings of the case's last discharge stage, or None."""
    found = None
    for k, stage in enumerate(case.stages):
        if isinstance(stage, DischargeStage):
            found = (f"{k + 1:02d}_{stage.name}", stage)
    return found


def _stage_wall_time(folder: Path, case: Case) -> float:
    total = 0.0
    for k, stage in enumerate(case.stages):
        path = folder / f"{k + 1:02d}_{stage.name}" / "done.json"
        total += _record_number(_read_stage_record(path), "wall_time_s") if path.exists() \
            else math.nan
    return total


def _done_note(summary: dict) -> str:
    lo, hi = summary["flow_rate_window"]
    frac = summary["discharged_fraction"]
    finished = summary["finished"]
    if summary["q_star_kg_s"] is None:
        return (f"no Q*: {finished} at {frac:.1%} discharged, fewer than 3 samples in the fit "
                f"window {lo:g}-{hi:g}")
    if finished == "discharged":
        return ""
    partial = "; Q* from the part of the fit window reached" if frac < hi else ""
    return f"{finished} at {frac:.1%} discharged{partial}"


def read_run(folder: Path, name: str | None = None, params: dict | None = None,
             sweep_status: str | None = None, sweep_error: str | None = None) -> Run:
    """Read one run folder; ``name``, ``params`` and the sweep's status and error come from
    ``sweep.json`` where there is one.

    Raises
    ------
    ReportError
        The config cannot be read, or the discharge stage has finished but its summary or
        discharge curve is missing or corrupt.
    """
    params = dict(params or {})
    failed = f"failed: {sweep_error}" if sweep_error else "failed"
    waiting = {"failed": failed, "pending": "not run yet", "running": "running"}
    if not (folder / CONFIG_FILE).exists():
        status = sweep_status if sweep_status in waiting else "missing"
        note = waiting.get(status, f"run folder {folder} has no {CONFIG_FILE}")
        return Run(name or folder.name, folder, status, note, params)
    case = read_case(folder)
    name = name or case.name
    found = discharge_stage(case)
    if found is None:
        return Run(name, folder, "no discharge", "no discharge stage in the case", params, case)
    sdir = folder / found[0]
    done_path = sdir / "done.json"
    if not done_path.exists():
        if sweep_status in waiting:
            status, note = sweep_status, waiting[sweep_status]
        elif sweep_status == "done":
            status, note = "missing", f"sweep.json says done but {done_path} is missing; {_RERUN}"
        else:
            status, note = "incomplete", f"{found[0]} has not finished (running or interrupted)"
        curve = _read_partial_curve(sdir / "discharge.csv")
        return Run(name, folder, status, note, params, case, discharge=curve)
    done = _read_stage_record(done_path)
    summary = _read_summary(sdir / "summary.json", done)
    curve = _read_discharge_csv(sdir / "discharge.csv")
    return Run(name, folder, "done", _done_note(summary), params, case, summary, done, curve,
               _stage_wall_time(folder, case))


# -- finding runs ---------------------------------------------------------------------------------
def _read_sweep(path: Path) -> tuple[list[str], list[Run]]:
    sweep_file = path / SWEEP_FILE
    data = _read_json(sweep_file, "sweep record", _RERUN_SWEEP)
    cases = data.get("cases") if isinstance(data, dict) else None
    parameters = data.get("parameters", []) if isinstance(data, dict) else None
    if not isinstance(cases, list) or not isinstance(parameters, list) or not all(
            isinstance(c, dict) and isinstance(c.get("name"), str)
            and isinstance(c.get("folder"), str) and isinstance(c.get("params", {}), dict)
            for c in cases):
        raise ReportError(f"{sweep_file}: not a sweep record (needs 'parameters' and 'cases' "
                          f"with 'name', 'folder' and 'params'); {_RERUN_SWEEP}")
    runs = []
    for c in cases:
        status = c.get("status", "pending")
        if status not in SWEEP_STATUSES:
            raise ReportError(f"{sweep_file}: case {c['name']!r} has status {status!r}, not one "
                              f"of {', '.join(SWEEP_STATUSES)}; {_RERUN_SWEEP}")
        params = {dotted(str(k)): v for k, v in c.get("params", {}).items()}
        runs.append(read_run(path / c["folder"], c["name"], params, status, c.get("error")))
    return [dotted(str(p)) for p in parameters], runs


def dotted(path: str) -> str:
    """``species[0].shape`` (the case-file error style) as ``species.0.shape``."""
    return re.sub(r"\[(\d+)\]", r".\1", path)


def _run_folders(path: Path) -> list[Path]:
    """Run folders one or two levels below ``path``, sorted by path."""
    found = [p.parent for p in path.glob(f"*/{CONFIG_FILE}")]
    found += [p.parent for p in path.glob(f"*/*/{CONFIG_FILE}")]
    return sorted(found)


def collect(path: str | Path) -> Collection:
    """Find and read the runs under ``path`` (a sweep folder, a run folder or a folder holding
    run folders) and build the flow-rate table.

    Raises
    ------
    ReportError
        ``path`` is not a folder, holds no runs, or a run folder is damaged.
    """
    path = Path(path)
    if not path.exists():
        raise ReportError(f"{path}: no such folder; give a sweep folder, a run folder or a "
                          "folder holding run folders")
    if not path.is_dir():
        raise ReportError(f"{path}: is a file; give a sweep folder, a run folder or a folder "
                          "holding run folders")
    if (path / SWEEP_FILE).exists():
        parameters, runs = _read_sweep(path)
        kind = "sweep"
        if not runs:
            raise ReportError(f"{path / SWEEP_FILE}: the sweep lists no cases; check the grid "
                              "of the sweep file")
    elif (path / CONFIG_FILE).exists():
        runs, parameters, kind = [read_run(path)], [], "run"
    else:
        folders = _run_folders(path)
        if not folders:
            raise ReportError(f"{path}: no run folders found (no {CONFIG_FILE} here or one or "
                              "two levels down); give the output folder of `polysq run` or "
                              "`polysq sweep`")
        runs = [read_run(f) for f in folders]
        parameters = varying_parameters([r.case for r in runs])
        runs = [replace(r, params={p: value_at(r.case.model_dump(mode="json"), p)
                                   for p in parameters}) for r in runs]
        kind = "runs"
    return Collection(path, kind, tuple(parameters), tuple(runs),
                      flow_rate_table(runs, parameters, path))


# -- parameters -----------------------------------------------------------------------------------
def flatten(data: Any, prefix: str = "") -> dict[str, Any]:
    """Leaves of a resolved config by dotted path. Mappings and lists of mappings are followed
    (``species.0.shape.preset``); other lists (``gravity``) and None are leaves."""
    if isinstance(data, dict) and data:
        items = data.items()
    elif isinstance(data, list) and data and all(isinstance(x, dict) for x in data):
        items = enumerate(data)
    else:
        return {prefix: data}
    out: dict[str, Any] = {}
    for key, value in items:
        out.update(flatten(value, f"{prefix}.{key}" if prefix else str(key)))
    return out


def value_at(data: Any, path: str) -> Any:
    """The value at dotted ``path`` of nested mappings and lists; None where it is absent."""
    for part in path.split("."):
        if isinstance(data, dict):
            data = data.get(part)
        elif isinstance(data, list) and part.isdigit() and int(part) < len(data):
            data = data[int(part)]
        else:
            return None
    return data


def varying_parameters(cases: Sequence[Case]) -> list[str]:
    """Dotted paths whose values differ between ``cases``, in config order.

    A subtree that is a mapping in some cases and null or absent in others (a hopper that is
    null in one case, a second species or stage in one case only) is reported once, as a whole;
    so is a species' shape (``species.0.shape``), whose fields only make sense together.
    """
    flats = [flatten(c.model_dump(mode="json")) for c in cases]
    leaves = list(dict.fromkeys(p for flat in flats for p in flat))
    containers = [{p.rsplit(".", k)[0] for p in flat for k in range(1, p.count(".") + 1)}
                  for flat in flats]
    differ = [p for p in leaves if not _NOT_PARAMETERS.match(p)
              and len({json.dumps(flat.get(p, _ABSENT), sort_keys=True, default=repr)
                       for flat in flats}) > 1]
    out = []
    for p in differ:
        parts = p.split(".")
        ancestors = [".".join(parts[:k]) for k in range(1, len(parts))]
        p = next((a for a in ancestors if any(a not in c for c in containers)), p)
        shape = SHAPE_PATH.match(p)
        out.append(shape.group(1) if shape else p)
    return list(dict.fromkeys(out))


def _number(x: float) -> str:
    return f"{x:g}"


def render_value(path: str, value: Any) -> Any:
    """A parameter value as a table cell: scalars as they are, a species shape as its label,
    other mappings and lists as short text (``key=value, ...``, ``[a, b]``)."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, dict) and _SHAPE_SPEC.match(path):
        try:
            return shape_label(validate_data(ShapeSpec, value))
        except ValueError:  # pydantic's ValidationError and ShapeError are ValueErrors
            pass
    return _text(value)


def _text(value: Any, top: bool = True) -> str:
    if isinstance(value, dict):
        text = ", ".join(f"{k}={_text(v, False)}" for k, v in value.items() if v is not None)
        return text if top else "{" + text + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_text(v, False) for v in value) + "]"
    if isinstance(value, float):
        return _number(value)
    return str(value)


# -- shapes ---------------------------------------------------------------------------------------
def _blockiness_text(n1: float, n2: float) -> str:
    return f"n={_number(n1)}" if n1 == n2 else f"n1={_number(n1)} n2={_number(n2)}"


def shape_family(spec: ShapeSpec) -> str:
    """A shape's label without its blockiness: the preset name, ``sq a:b:c`` or
    ``polysq rx+:rx-,ry+:ry-,rz+:rz-`` (proportions as given)."""
    if spec.preset is not None:
        return spec.preset
    if spec.semi_axes is not None:
        return "sq " + ":".join(_number(a) for a in spec.semi_axes)
    return "polysq " + ",".join(f"{_number(p)}:{_number(m)}" for p, m in (spec.rx, spec.ry,
                                                                          spec.rz))


def shape_label(spec: ShapeSpec) -> str:
    """Compact shape label: ``pebble``, ``cube n=4`` (a preset with its blockiness overridden),
    ``sq 1:1:1 n=4``, ``polysq 0.7:1,0.4:1,0.5:1 n=2``."""
    shape = spec_shape(spec, None)
    overridden = spec.preset is None or any(
        n is not None for n in (spec.n1, spec.n2, spec.blockiness))
    family = shape_family(spec)
    return f"{family} {_blockiness_text(shape.n1, shape.n2)}" if overridden else family


def _common(values: list) -> Any:
    return values[0] if len(set(values)) == 1 else math.nan


def derived_columns(case: Case | None) -> dict[str, Any]:
    """Hopper angle and species shape columns of a case; NaN or None without a case. With
    several species the labels are joined with " + " and a number that differs between species
    is NaN."""
    if case is None:
        return dict(base_angle_deg=math.nan, shape=None, shape_family=None, shape_class=None,
                    n1=math.nan, n2=math.nan, d_eq_m=math.nan, n_particles=math.nan)
    shapes = [species_shape(sp) for sp in case.species]
    many = len(case.species) > 1

    def joined(texts):
        return " + ".join(f"{sp.name}: {t}" if many else t for sp, t in zip(case.species, texts))

    hopper = case.geometry.hopper
    return dict(
        base_angle_deg=math.nan if hopper is None else hopper.base_angle_deg,
        shape=joined([shape_label(sp.shape) for sp in case.species]),
        shape_family=joined([shape_family(sp.shape) for sp in case.species]),
        # A mixed pair runs on the kernel of the higher class (DESIGN.md §4).
        shape_class=max(shapes, key=lambda s: s.shape_class).shape_class_name,
        n1=_common([s.n1 for s in shapes]), n2=_common([s.n2 for s in shapes]),
        d_eq_m=_common([sp.d_eq for sp in case.species]),
        n_particles=sum(sp.count for sp in case.species))


# -- the table ------------------------------------------------------------------------------------
def _nan(x: Any) -> float:
    return math.nan if x is None else float(x)


def _flow_columns(run: Run) -> dict[str, Any]:
    found = discharge_stage(run.case) if run.case is not None else None
    window = found[1].flow_rate_window if found is not None else (math.nan, math.nan)
    out = dict(q_star_kg_s=math.nan, fit_fraction_lo=window[0], fit_fraction_hi=window[1],
               fit_t_start_s=math.nan, fit_t_end_s=math.nan, r2=math.nan, fit_points=math.nan,
               bed_mass_kg=math.nan, discharged_mass_kg=math.nan, discharged_fraction=math.nan,
               discharge_time_s=math.nan, discharge_wall_time_s=math.nan,
               wall_time_s=run.wall_time_s)
    s = run.summary
    if s is None:
        if run.discharge is not None:
            out["discharged_fraction"] = float(run.discharge["discharged_fraction"].iloc[-1])
        return out
    t0, t1 = s["window_time_s"]
    out.update(q_star_kg_s=_nan(s["q_star_kg_s"]), fit_fraction_lo=s["flow_rate_window"][0],
               fit_fraction_hi=s["flow_rate_window"][1], fit_t_start_s=_nan(t0),
               fit_t_end_s=_nan(t1), r2=_nan(s["r2"]), fit_points=s["fit_points"],
               bed_mass_kg=s["bed_mass_kg"], discharged_mass_kg=s["discharged_mass_kg"],
               discharged_fraction=s["discharged_fraction"],
               discharge_time_s=_record_number(run.done, "sim_time_s"),
               discharge_wall_time_s=_nan(s["wall_time_s"]))
    return out


def _relative(folder: Path, root: Path) -> str:
    try:
        rel = folder.relative_to(root)
    except ValueError:
        return str(folder)
    return str(rel) if rel.parts else folder.resolve().name


def flow_rate_table(runs: Sequence[Run], parameters: Sequence[str], root: Path) -> pd.DataFrame:
    """The flow-rate table of ``runs`` (columns: see the module docstring); ``folder`` is
    given relative to ``root``."""
    rows = []
    for run in runs:
        s = run.summary
        row = dict(case=run.name, folder=_relative(run.folder, root), status=run.status,
                   finished=s["finished"] if s else "", jammed=bool(s["jammed"]) if s else False,
                   note=run.note)
        row.update({p: render_value(p, run.params.get(p)) for p in parameters})
        row.update(derived_columns(run.case))
        row.update(_flow_columns(run))
        rows.append(row)
    table = pd.DataFrame(rows)
    # Counts stay integers next to the cases that have none.
    return table.astype({"n_particles": "Int64", "fit_points": "Int64"})
