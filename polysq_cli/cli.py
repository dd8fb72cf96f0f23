"""The ``polysq`` command line (typer): parse arguments, print errors, call the library.

Bad input is answered with one line per problem on stderr and exit code 2; a sweep with a failed
case exits with 1.
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from pathlib import Path
from typing import Optional

import numpy as np
import typer
import yaml
from pydantic import ValidationError
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from polysq_cli import __version__
from polysq_cli.config import derive
from polysq_cli.config.load import (CaseError, config_hash, load_case, load_yaml, problem_lines,
                                    run_folder_name, validate_data, validation_problems)
from polysq_cli.config.schema import ShapeSpec
from polysq_cli.shapes import PRESETS, Shape, ShapeError
from polysq_cli.shapes.mass import MassProperties

app = typer.Typer(
    name="polysq",
    help="DEM for poly-superquadric particles: packing and hopper discharge (SI units).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

EXIT_BAD_INPUT = 2
EXIT_GUARD = 3  # the instability guard stopped a run (see pipeline/guard.py)


def _console() -> Console:
    # Tables must not be squeezed to 80 columns when stdout is a file or a pipe.
    return Console(width=None if sys.stdout.isatty() else 160, highlight=False)


def _fail(lines: list[str], code: int = EXIT_BAD_INPUT) -> None:
    for line in lines:
        typer.echo(line, err=True)
    raise typer.Exit(code)


def _warn(lines: list[str]) -> None:
    for line in lines:
        typer.echo(f"warning: {line}", err=True)


def _load(case_path: Path):
    try:
        case, warnings = load_case(case_path)
    except CaseError as exc:
        _fail(exc.lines)
    _warn(warnings)
    return case


def _vec(values, scale: float = 1.0, fmt: str = "{:.4g}") -> str:
    return ", ".join(fmt.format(v * scale) for v in values)


def _shape_rows(name: str, count: int | None, shape: Shape, props: MassProperties) -> list[str]:
    return [
        name,
        shape.shape_class_name,
        "" if count is None else str(count),
        f"{props.d_eq * 1e3:.4g}",
        _vec(shape.semi_axes, 1e3),
        f"{shape.n1:g}, {shape.n2:g}",
        f"{props.mass:.4e}",
        _vec(props.centroid, 1e3),
        _vec(props.principal_moments, 1.0, "{:.4e}"),
        f"{props.bounding_radius * 1e3:.4g}",
    ]


SHAPE_COLUMNS = ["species", "class", "count", "d_eq [mm]", "rx+, rx-, ry+, ry-, rz+, rz- [mm]",
                 "n1, n2", "mass [kg]", "centroid offset [mm]", "principal moments [kg m^2]",
                 "R_bound [mm]"]


@app.command()
def validate(
    cases: list[Path] = typer.Argument(..., help="One or more case or sweep files (YAML).",
                                       metavar="CASE.yaml..."),
) -> None:
    """Load and check case files; print each case's shapes with their exact mass properties.

    A sweep file (one with a `base:` key) is expanded and every case in it checked.
    Exit code 0 when every file is valid, 2 (with one line per problem) otherwise.
    """
    from polysq_cli.sweep.expand import is_sweep_file, load_sweep

    console = _console()
    problems: list[str] = []
    for case_path in cases:
        if is_sweep_file(case_path):
            try:
                plan = load_sweep(case_path)
            except CaseError as exc:
                problems += exc.lines
                continue
            _warn(plan.warnings)
            console.print(escape(f"{case_path}: sweep '{plan.sweep.name}', {len(plan.cases)} "
                                 f"cases over {', '.join(plan.parameters)} -> {plan.folder}"))
            continue
        try:
            case, warnings = load_case(case_path)
        except CaseError as exc:
            problems += exc.lines
            continue
        _warn(warnings)
        table = Table(title=escape(f"{case_path}: case '{case.name}'  (run folder "
                                   f"{case.output.directory}/{run_folder_name(case)})"))
        for col in SHAPE_COLUMNS:
            table.add_column(escape(col), justify="left" if col in ("species", "class") else "right")
        total = 0.0
        for sp in case.species:
            shape = derive.species_shape(sp)
            material = case.materials[derive.species_material_name(case, sp)]
            props = shape.mass_properties(material.density)
            total += sp.count * props.mass
            table.add_row(*map(escape, _shape_rows(sp.name, sp.count, shape, props)))
        console.print(table)
        geo = case.geometry
        box = geo.container
        hopper = ("none (flat closed bottom)" if geo.hopper is None else
                  f"base angle {geo.hopper.base_angle_deg:g} deg, orifice "
                  f"{geo.hopper.orifice_length * 1e3:g} x {geo.hopper.orifice_width * 1e3:g} mm")
        dt = derive.resolved_time_step(case)
        dt_r = derive.case_rayleigh_time_step(case)
        console.print(escape(
            f"  container {box.length * 1e3:g} x {box.width * 1e3:g} x {box.height * 1e3:g} mm; "
            f"hopper {hopper}; gate {'on' if geo.gate.enabled else 'off'}\n"
            f"  {sum(sp.count for sp in case.species)} particles, total mass {total:.4g} kg; "
            f"time step {dt:.3e} s = {dt / dt_r:.3g} x Rayleigh step {dt_r:.3e} s\n"
            f"  stages: {', '.join(f'{st.name} ({st.kind})' for st in case.stages)}; "
            f"config hash {config_hash(case)[:8]}"
        ))
    if problems:
        _fail(problems)


def _snippet_or_file(spec: str) -> str:
    """The text of ``--yaml``: a file's contents when it names a readable file, else itself."""
    try:
        is_file = Path(spec).is_file()
    except (OSError, ValueError):
        is_file = False  # e.g. a snippet longer than a file name may be
    if not is_file:
        return spec
    try:
        return Path(spec).read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        _fail([f"--yaml {spec}: not UTF-8 text (byte {exc.start})"])
    except OSError as exc:
        _fail([f"--yaml {spec}: cannot read: {exc.strerror}"])


def _pair(text: Optional[str], flag: str, size: int) -> Optional[list[float]]:
    if text is None:
        return None
    try:
        values = [float(v) for v in text.replace(" ", "").split(",")]
    except ValueError:
        _fail([f"{flag} = {text!r}: give {size} comma-separated numbers in metres"])
    if len(values) != size:
        _fail([f"{flag} = {text!r}: give {size} comma-separated numbers, got {len(values)}"])
    return values


@app.command()
def shape(
    preset: Optional[str] = typer.Option(None, help=f"Named shape: {', '.join(PRESETS)}."),
    rx: Optional[str] = typer.Option(None, help="rx+,rx- in m (with --ry, --rz)."),
    ry: Optional[str] = typer.Option(None, help="ry+,ry- in m."),
    rz: Optional[str] = typer.Option(None, help="rz+,rz- in m."),
    semi_axes: Optional[str] = typer.Option(None, "--semi-axes",
                                            help="a,b,c in m of a symmetric superquadric."),
    n1: Optional[float] = typer.Option(None, help="Blockiness of the profile along z (>= 2)."),
    n2: Optional[float] = typer.Option(None, help="Blockiness of the x-y cross-section (>= 2)."),
    blockiness: Optional[float] = typer.Option(None, help="Sets n1 = n2."),
    spec: Optional[str] = typer.Option(
        None, "--yaml", help="The shape as a YAML snippet or file, e.g. '{preset: pebble, "
                             "blockiness: 4}' (keys of a species' shape)."),
    d_eq: Optional[float] = typer.Option(None, "--d-eq",
                                         help="Rescale to this volume-equivalent diameter, m."),
    density: float = typer.Option(2500.0, help="Density, kg/m^3."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
) -> None:
    """Print mass, centroid offset, inertia, principal moments, bounding radius and d_eq of a shape.

    Without --d-eq, explicit semi-axes are in metres and presets have their largest base semi-axis
    equal to 1 m. Examples: `polysq shape --preset pebble --d-eq 0.005`,
    `polysq shape --rx 0.006,0.00001 --ry 0.006,0.006 --rz 0.006,0.006`.
    """
    if spec is not None:
        if any(v is not None for v in (preset, rx, ry, rz, semi_axes, n1, n2, blockiness)):
            _fail(["--yaml: give the shape either as a YAML snippet or with flags, not both"])
        text = _snippet_or_file(spec)
        try:
            data = load_yaml(text)
        except (yaml.YAMLError, ValueError, TypeError, AttributeError, RecursionError) as exc:
            _fail([f"--yaml: YAML error: {str(exc).splitlines()[0]}"])
        if not isinstance(data, dict):
            _fail([f"--yaml = {text!r}: must be a mapping such as '{{preset: pebble}}'"])
    else:
        data = {"preset": preset, "rx": _pair(rx, "--rx", 2), "ry": _pair(ry, "--ry", 2),
                "rz": _pair(rz, "--rz", 2), "semi_axes": _pair(semi_axes, "--semi-axes", 3),
                "n1": n1, "n2": n2, "blockiness": blockiness}
        data = {k: v for k, v in data.items() if v is not None}
    if d_eq is not None and not 0.0 < d_eq <= 1.0:
        _fail([f"--d-eq = {d_eq}: must be in (0, 1] m (SI units)"])
    if not 0.0 < density <= 1e5:
        _fail([f"--density = {density}: must be in (0, 1e5] kg/m^3"])
    try:
        shape_spec = validate_data(ShapeSpec, data)
        body = derive.spec_shape(shape_spec, d_eq)
    except ValidationError as exc:
        _fail(problem_lines("polysq shape", validation_problems(exc, root=ShapeSpec)))
    except ShapeError as exc:
        _fail([f"shape: {exc}"])
    props = body.mass_properties(density)
    if as_json:
        out = {
            "class": body.shape_class_name, "semi_axes_m": body.semi_axes.tolist(),
            "n1": body.n1, "n2": body.n2, "density_kg_m3": density,
            "volume_m3": props.volume, "mass_kg": props.mass, "d_eq_m": props.d_eq,
            "centroid_m": props.centroid.tolist(), "inertia_kg_m2": props.inertia.tolist(),
            "principal_moments_kg_m2": props.principal_moments.tolist(),
            "principal_axes": props.principal_axes.tolist(),
            "q_principal": props.q_principal.tolist(),
            "bounding_radius_m": props.bounding_radius,
        }
        typer.echo(json.dumps(out, indent=2))
        return
    console = _console()
    table = Table(title=f"{body.name} ({body.shape_class_name}), density {density:g} kg/m^3")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    rows = [
        ("semi-axes rx+, rx-, ry+, ry-, rz+, rz- [m]", _vec(body.semi_axes, 1.0, "{:.6g}")),
        ("blockiness n1, n2", f"{body.n1:g}, {body.n2:g}"),
        ("volume [m^3]", f"{props.volume:.6e}"),
        ("mass [kg]", f"{props.mass:.6e}"),
        ("equivalent diameter d_eq [m]", f"{props.d_eq:.6g}"),
        ("centroid offset from origin [m]", _vec(props.centroid, 1.0, "{:.6g}")),
        ("principal moments [kg m^2]", _vec(props.principal_moments, 1.0, "{:.6e}")),
        ("principal axes (columns, shape frame)",
         "; ".join(_vec(col, 1.0, "{:.6f}") for col in props.principal_axes.T)),
        ("bounding radius about origin [m]", f"{props.bounding_radius:.6g}"),
    ]
    for i, row in enumerate(np.asarray(props.inertia)):
        rows.append((f"inertia about centroid, row {'xyz'[i]} [kg m^2]",
                     _vec(row, 1.0, "{:.6e}")))
    for name, value in rows:
        table.add_row(escape(name), escape(value))
    console.print(table)


@app.command()
def run(
    case: Path = typer.Argument(..., help="Case file (YAML).", metavar="CASE.yaml"),
    force: bool = typer.Option(False, "--force", help="Rerun every stage, even finished ones."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress display (for scripts)."),
) -> None:
    """Run a case: packing, then hopper discharge, as checkpointed stages.

    Outputs go to OUTPUT.DIRECTORY/<case>-<hash8>/ (default runs/). A rerun skips finished
    stages, resumes an interrupted one from its checkpoint and reruns stages whose settings
    changed. Exit code 3: the instability guard stopped the run (one line says why; the stage
    folder holds guard.json and the state in guard.h5).
    """
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from polysq_cli.config.load import run_folder_name as folder_name
    from polysq_cli.pipeline.guard import GuardStop
    from polysq_cli.pipeline.runner import RunError, run_case

    loaded = _load(case)
    folder = Path(loaded.output.directory) / folder_name(loaded)
    log_lines: list[str] = []

    def log(text: str) -> None:
        stamp = time.strftime("%H:%M:%S")
        log_lines.append(f"{stamp} {text}")
        with contextlib.suppress(OSError):
            with open(folder / "run.log", "a") as fh:
                fh.write(f"{stamp} {text}\n")
        if not quiet or text.startswith("warning:"):  # warnings reach stderr even when quiet
            typer.echo(text, err=True)

    console = _console()
    columns = [TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"),
               TimeElapsedColumn()]
    with Progress(*columns, console=console, disable=quiet, transient=True) as bar:
        task = bar.add_task("starting", total=None, info="")
        state = {"t0": time.perf_counter(), "step0": 0}

        def progress(scene, counters, text, fraction):
            if state.get("stage") != counters.start_step:
                state.update(stage=counters.start_step, t0=time.perf_counter(),
                             step0=scene.step)
            elapsed = time.perf_counter() - state["t0"]
            rate = (scene.step - state["step0"]) / elapsed if elapsed > 0 else 0.0
            eta = elapsed * (1.0 - fraction) / fraction if fraction > 0 else float("nan")
            bar.update(task, description=f"t = {scene.time:.4f} s",
                       info=f"{text}, {rate:,.0f} steps/s, ETA <= {eta:,.0f} s")

        try:
            results = run_case(loaded, force=force, progress=progress, log=log)
        except RunError as exc:
            _fail([str(exc)])
        except GuardStop as exc:
            _fail([f"guard: {exc}"], code=EXIT_GUARD)
    table = Table(title=escape(f"{loaded.name}: {folder}"))
    for col in ("stage", "result", "simulated [s]", "steps", "wall [s]", "Q* [kg/s]", "R^2"):
        table.add_column(escape(col), justify="right")
    for r in results:
        q = r2 = ""
        if r.summary and r.summary.get("q_star_kg_s") is not None:
            q = f"{r.summary['q_star_kg_s']:.5g}"
            r2 = f"{r.summary['r2']:.4f}"
        table.add_row(r.name, r.finished + (" (skipped)" if r.skipped else "")
                      + (" (resumed)" if r.resumed else ""), f"{r.sim_time:.4g}",
                      str(r.steps), f"{r.wall_time:.1f}", q, r2)
    if not quiet:
        console.print(table)


def _sweep_table(state, title: str, limit: int | None = None) -> Table:
    from polysq_cli.report.collect import dotted, render_value

    counts = state.counts()
    caption = ", ".join(f"{n} {k}" for k, n in counts.items())
    table = Table(title=escape(title), caption=escape(caption))
    for col in ["case"] + state.plan.parameters + ["status", "wall [s]", "Q* [kg/s]"]:
        table.add_column(escape(col), justify="left" if col == "case" else "right")
    rows = state.cases
    if limit is not None and len(rows) > limit:
        # Keep what changes in view: the running cases first, then the rest in order.
        rows = sorted(rows, key=lambda c: c.status != "running")[:limit]
    for c in rows:
        q = (c.summary or {}).get("q_star_kg_s")
        status = c.status + (" (earlier)" if c.skipped else "")
        if c.status == "failed":
            status = "[red]failed[/red]"
        table.add_row(escape(c.case.name),
                      *[escape(str(render_value(dotted(p), c.case.params[p]))
                               if p in c.case.params else "-")
                        for p in state.plan.parameters],
                      status, "" if c.wall_time_s is None else f"{c.wall_time_s:.1f}",
                      "" if q is None else f"{q:.5g}")
    return table


@app.command()
def sweep(
    sweep_file: Path = typer.Argument(..., help="Sweep file (YAML): a base case plus a grid.",
                                      metavar="SWEEP.yaml"),
    jobs: Optional[int] = typer.Option(None, "--jobs", "-j", min=1,
                                       help="Cases run at once (default: one per core)."),
    threads: Optional[int] = typer.Option(None, "--threads", min=1,
                                          help="Numba threads per case (default: cores / jobs; "
                                               "1 on a cluster)."),
    scheduler: Optional[str] = typer.Option(
        None, "--scheduler", metavar="ADDRESS",
        help="Run on this dask.distributed scheduler (e.g. tcp://host:8786) instead of locally."),
    dry_run: bool = typer.Option(False, "--dry-run", help="List the cases and exit."),
    quiet: bool = typer.Option(False, "--quiet", help="No live overview (for scripts)."),
) -> None:
    """Run a grid of cases (hopper angle x blockiness x shape) with the `run` pipeline.

    Runs go to OUTPUT.DIRECTORY/<sweep name>/ (default runs/sweeps/), with sweep.json listing
    every case and its state. Finished cases are skipped, interrupted ones resume; a failing
    case is reported and does not stop the others (exit code 1 if any failed).
    """
    from rich.live import Live

    from polysq_cli.sweep.executors import (available_cores, log_path, prepare, run_dask,
                                            run_local, threads_per_case)
    from polysq_cli.sweep.expand import load_sweep

    try:
        plan = load_sweep(sweep_file)
    except CaseError as exc:
        _fail(exc.lines)
    _warn(plan.warnings)
    console = _console()
    try:
        state = prepare(plan) if not dry_run else None
    except OSError as exc:
        _fail([f"output.directory: cannot write {plan.folder}: {exc.strerror}"])
    if dry_run:
        from polysq_cli.sweep.executors import CaseState, SweepState

        console.print(_sweep_table(SweepState(plan, [CaseState(c) for c in plan.cases]),
                                   f"{plan.sweep.name}: {len(plan.cases)} cases -> {plan.folder}"))
        return
    pending = sum(c.status != "done" for c in state.cases)
    cores = available_cores()
    n_jobs = jobs or max(1, min(cores, pending))
    n_threads = threads or (1 if scheduler else threads_per_case(n_jobs, cores))
    title = (f"{plan.sweep.name}: {len(plan.cases)} cases, {n_jobs if not scheduler else 'dask'}"
             f" x {n_threads} thread(s) -> {plan.folder}")
    live = Live(_sweep_table(state, title, 30), console=console, refresh_per_second=2)
    with contextlib.nullcontext() if quiet else live:
        def on_change(st):
            if not quiet:
                live.update(_sweep_table(st, title, 30))

        try:
            if scheduler:
                try:
                    run_dask(state, scheduler, n_threads, on_change)
                except OSError as exc:
                    _fail([f"--scheduler {scheduler}: cannot reach the scheduler ({exc}); "
                           "start one with `dask scheduler` (see the README)"])
            else:
                run_local(state, n_jobs, n_threads, on_change)
        except KeyboardInterrupt:
            typer.echo(f"interrupted; rerun `polysq sweep {sweep_file}` to finish the "
                       "remaining cases", err=True)
            raise typer.Exit(130)
    failed = [c for c in state.cases if c.status == "failed"]
    for c in failed:
        typer.echo(f"{c.case.name}: failed: {c.error} (log: {log_path(plan, c.case)})", err=True)
    if failed:
        raise typer.Exit(1)


@app.command()
def report(
    path: Path = typer.Argument(..., help="A sweep folder, a run folder, or a folder of run "
                                          "folders.", metavar="PATH"),
    output: Optional[Path] = typer.Option(None, "--output", "-o",
                                          help="Folder for the table and figures "
                                               "(default PATH/report)."),
    quiet: bool = typer.Option(False, "--quiet", help="Do not print the table."),
) -> None:
    """Flow-rate table (Q*, fit window, R^2, jammed, swept parameters) and figures.

    Writes flow_rates.csv and PNG + SVG figures: discharged mass against time (paper Fig. 12),
    Q* against hopper angle (Fig. 14), against blockiness (Fig. 16) and by shape (Fig. 18),
    each when its parameter varies. Reads only what runs wrote; unfinished cases are listed.
    """
    from polysq_cli.report import ReportError
    from polysq_cli.report.writer import table_rows, write_report

    try:
        result = write_report(path, output)
    except ReportError as exc:
        _fail([str(exc)])
    if quiet:
        return
    headings, rows = table_rows(result.table, result.parameters)
    table = Table(title=escape(f"{path}: {len(rows)} case(s)"))
    for col in headings:
        table.add_column(escape(col), justify="left" if col in ("case", "note") else "right")
    for row in rows:
        table.add_row(*map(escape, row))
    console = _console()
    console.print(table)
    for f in result.files:
        console.print(escape(f"wrote {f}"))


@app.command()
def render(
    run_folder: Path = typer.Argument(..., help="A run folder (runs/<case>-<hash8>).",
                                      metavar="RUN"),
    stage: str = typer.Option("packing", "--stage", help="packing, discharge, or a stage "
                                                         "folder name (01_packing)."),
    at_time: Optional[float] = typer.Option(None, "--time", help="Simulated time in s (the "
                                            "nearest frame); default: the last frame."),
    output: Optional[Path] = typer.Option(None, "--output", "-o", help="PNG file or folder "
                                          "(default RUN/pictures/)."),
    view: str = typer.Option("side", "--view", help="side or iso."),
    resolution: int = typer.Option(4, "--resolution", min=1, max=32,
                                   help="Mesh cells per octant edge of each particle."),
    width: int = typer.Option(1200, "--width", min=100, max=10000, help="Image width, px."),
) -> None:
    """PNG of the bed: every particle as its real tessellated shape, coloured by height."""
    from polysq_cli.report import ReportError
    from polysq_cli.report.render import render_run

    try:
        path = render_run(run_folder, stage, at_time, output, view=view, resolution=resolution,
                          width_px=width)
    except ReportError as exc:
        _fail([str(exc)])
    typer.echo(f"wrote {path}")


@app.command()
def export(
    run_folder: Path = typer.Argument(..., help="A run folder (runs/<case>-<hash8>).",
                                      metavar="RUN"),
    fmt: str = typer.Option(..., "--format", help="vtk: one .vtp per frame plus a .pvd "
                                                  "series that ParaView opens."),
    stage: Optional[str] = typer.Option(None, "--stage", help="One stage (default: all, on "
                                        "one time line)."),
    every: int = typer.Option(1, "--every", min=1, help="Export every k-th frame (the last "
                                                        "is always included)."),
    output: Optional[Path] = typer.Option(None, "--output", "-o",
                                          help="Folder (default RUN/vtk/)."),
    resolution: int = typer.Option(3, "--resolution", min=1, max=32,
                                   help="Mesh cells per octant edge of each particle."),
) -> None:
    """Tessellated particle surfaces per frame for ParaView (and the walls)."""
    from polysq_cli.report import ReportError
    from polysq_cli.report.export_vtk import export_vtk

    if fmt != "vtk":
        _fail([f"--format = {fmt!r}: the supported format is vtk"])
    try:
        files = export_vtk(run_folder, output, stage=stage, every=every, resolution=resolution)
    except ReportError as exc:
        _fail([str(exc)])
    typer.echo(f"wrote {len(files)} files; open {files[-1]} in ParaView")


@app.command("schema")
def schema_command(
    markdown: bool = typer.Option(False, "--markdown", help="The reference of every case and "
                                  "sweep file field as Markdown (docs/reference/config.md)."),
    as_json: bool = typer.Option(False, "--json", help="The JSON Schema (draft-07) of case and "
                                 "sweep files, for editors (polysq.schema.json)."),
    output: Optional[Path] = typer.Option(None, "--output", "-o", metavar="FILE",
                                          help="Write to FILE instead of standard output."),
) -> None:
    """Print the case and sweep file reference or JSON Schema, generated from the schema that
    `validate` and `run` use.

    The JSON Schema checks a file with a `base:` key as a sweep file and any other as a case
    file. Examples: `polysq schema --markdown --output docs/reference/config.md`,
    `polysq schema --json --output polysq.schema.json`.
    """
    from polysq_cli.config import reference
    from polysq_cli.io.durable import write_atomic

    if markdown == as_json:
        _fail(["give exactly one of --markdown or --json"])
    text = reference.markdown() if markdown else reference.json_text()
    if output is None:
        typer.echo(text, nl=False)
        return
    if not output.parent.is_dir():
        _fail([f"--output {output}: folder {output.parent} does not exist"])
    if output.is_dir():
        _fail([f"--output {output}: is a folder; give a file name"])
    try:
        write_atomic(output, text, mode=0o644)  # a committed file, readable by everyone
    except OSError as exc:
        _fail([f"--output {output}: cannot write: {exc.strerror}"])


verify_app = typer.Typer(help="Validation cases of the paper, run with the simulator's engine.",
                         no_args_is_help=True)
app.add_typer(verify_app, name="verify")


def _angles(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        _fail([f"--angles = {text!r}: give comma-separated angles in degrees, e.g. 0,30,60,90"])
    bad = [v for v in values if not -90.0 <= v <= 90.0]
    if not values or bad:
        _fail([f"--angles = {text!r}: every angle must be in [-90, 90] degrees"])
    return values


@verify_app.command("impact")
def verify_impact(
    angles: str = typer.Option("0,10,20,30,40,50,60,70,80,90",
                               help="Impact angles phi0 in degrees (paper Fig. 8c-d)."),
    variant: str = typer.Option("restitution", help="'restitution' (e = 0.85, exact at the "
                                "contact point) or 'paper' (raw C_n = 0.04, Table 1's m*), or "
                                "'both'."),
    dt: float = typer.Option(1e-6, help="Time step, s."),
    output: Optional[Path] = typer.Option(None, help="Write the table as CSV."),
    history: Optional[Path] = typer.Option(None, help="Write the time history of the first "
                                           "angle (paper Fig. 8b) as CSV."),
) -> None:
    """Hemisphere-plane impact of paper §4.1 against the analytic Eqs. 27-28.

    The table has phi0_deg, r0w_over_v, vplus_over_v and the analytic values beside them.
    """
    import pandas as pd

    from polysq_cli.verify import impact

    phis = _angles(angles)
    variants = ["restitution", "paper"] if variant == "both" else [variant]
    if any(v not in ("restitution", "paper") for v in variants):
        _fail([f"--variant = {variant!r}: choose restitution, paper or both"])
    if not 0.0 < dt <= 1e-4:
        _fail([f"--dt = {dt}: must be in (0, 1e-4] s"])
    frames = []
    for v in variants:
        for phi, w, wa, vv, va, tc in impact.table(phis, v, dt):
            frames.append(dict(variant=v, phi0_deg=phi, r0w_over_v=w, r0w_over_v_analytic=wa,
                               vplus_over_v=vv, vplus_over_v_analytic=va,
                               contact_duration_s=tc))
    df = pd.DataFrame(frames)
    console = _console()
    table = Table(title="Hemisphere-plane impact (paper Fig. 8c-d), v- = -1 m/s")
    for col in ("variant", "phi0 [deg]", "r0 w+/v-", "analytic", "v+/v-", "analytic",
                "contact [ms]"):
        table.add_column(escape(col), justify="right")
    for r in frames:
        table.add_row(r["variant"], f"{r['phi0_deg']:g}", f"{r['r0w_over_v']:.5f}",
                      f"{r['r0w_over_v_analytic']:.5f}", f"{r['vplus_over_v']:.5f}",
                      f"{r['vplus_over_v_analytic']:.5f}",
                      f"{r['contact_duration_s'] * 1e3:.4f}")
    console.print(table)
    worst = (df[["r0w_over_v", "vplus_over_v"]].values
             - df[["r0w_over_v_analytic", "vplus_over_v_analytic"]].values)
    console.print(f"largest deviation from Eqs. 27-28: {np.abs(worst).max():.4f}")
    if output is not None:
        _write_csv(df, output)
    if history is not None:
        res = impact.simulate(phis[0], variants[0], dt, record=True)
        hist = pd.DataFrame(res.history, columns=["time_s", "r0w_over_v", "vz_over_v",
                                                  "overlap_m"])
        _write_csv(hist, history)


def _write_csv(df, path: Path) -> None:
    """Write atomically: a temporary file in the same folder, then os.replace."""
    import os
    import tempfile

    path = Path(path)
    if not path.parent.exists():
        _fail([f"{path}: folder {path.parent} does not exist"])
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            df.to_csv(fh, index=False)
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        _fail([f"{path}: cannot write: {exc.strerror}"])


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"polysq {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version_callback, is_eager=True,
                                 help="Print the version and exit."),
) -> None:
    """DEM for poly-superquadric particles: packing and hopper discharge (SI units)."""


def main() -> None:
    app()
