"""``polysq report PATH``: write the flow-rate table and figures of the runs under PATH.

``write_report`` collects the runs (``report.collect``), writes ``flow_rates.csv`` and each
figure of ``report.plots.figures_for`` as PNG and SVG into the output folder (default
``PATH/report/``), every file atomically (a temporary file in the same folder, then
``os.replace``), so a reader never sees half a file. A figure that a previous report made but
this one does not (nothing varies along its axis any more) is removed, so the folder never mixes
two reports. ``table_rows`` renders the table as text cells for the console. Every failure is a
``ReportError`` with one line.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import matplotlib
import pandas as pd
from matplotlib.figure import Figure

from polysq_cli.report import ReportError
from polysq_cli.report.collect import Collection, collect
from polysq_cli.report.plots import figures_for

TABLE_FILE = "flow_rates.csv"
FIGURE_NAMES = ("discharged_mass", "q_star_vs_angle", "q_star_vs_blockiness", "q_star_by_shape")
FIGURE_FORMATS = ("png", "svg")
PNG_DPI = 150


@dataclass(frozen=True)
class ReportResult:
    """What ``write_report`` made: the output folder, the flow-rate table, the files written
    (table first, then PNG and SVG per figure), the figures by name and the collected runs."""

    out_dir: Path
    table: pd.DataFrame
    files: tuple[Path, ...]
    figures: dict[str, Figure]
    collection: Collection

    @property
    def parameters(self) -> tuple[str, ...]:
        return self.collection.parameters


def _write_atomic(path: Path, write: Callable[[str], None]) -> None:
    """Call ``write(temporary path)`` and move the result onto ``path``."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        write(tmp)
        # mkstemp makes the file private; a report is meant to be read by others.
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise ReportError(f"{path}: cannot write ({exc.strerror}); check the output folder "
                          "(--output DIR)") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _save_figure(fig: Figure, path: Path, fmt: str) -> None:
    # No dates and fixed SVG ids: the same runs give the same bytes, so reports diff cleanly.
    metadata = {"Date": None} if fmt == "svg" else {"Software": None}
    with matplotlib.rc_context({"svg.hashsalt": "polysq"}):
        _write_atomic(path, lambda tmp: fig.savefig(tmp, format=fmt, dpi=PNG_DPI,
                                                    metadata=metadata))


def write_report(path: str | Path, out_dir: str | Path | None = None) -> ReportResult:
    """Collect the runs under ``path`` and write their table and figures into ``out_dir``.

    Parameters
    ----------
    path
        A sweep folder (with ``sweep.json``), a run folder (with ``config.resolved.yaml``) or a
        folder holding run folders one or two levels down.
    out_dir
        Output folder, created if needed; default ``path/report``.

    Returns
    -------
    ReportResult
        The table, the files written and the figures (see ``report.plots`` for which are made).

    Raises
    ------
    ReportError
        No runs found, a damaged run folder, or an output folder that cannot be written.
    """
    path = Path(path)
    collection = collect(path)
    out = Path(out_dir) if out_dir is not None else path / "report"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReportError(f"{out}: cannot create the report folder ({exc.strerror}); give "
                          "another one with --output DIR") from None
    table_path = out / TABLE_FILE
    _write_atomic(table_path, lambda tmp: collection.table.to_csv(tmp, index=False))
    files = [table_path]
    figures = figures_for(collection)
    for name in FIGURE_NAMES:
        for fmt in FIGURE_FORMATS:
            target = out / f"{name}.{fmt}"
            if name in figures:
                _save_figure(figures[name], target, fmt)
                files.append(target)
            else:
                target.unlink(missing_ok=True)
    return ReportResult(out, collection.table, tuple(files), figures, collection)


def _cell(value, digits: int = 4) -> str:
    if value is None or value is pd.NA or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, bool):
        return "yes" if value else ""
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def table_rows(table: pd.DataFrame,
               parameters: Sequence[str]) -> tuple[list[str], list[list[str]]]:
    """The table for the console: column headings (units in brackets) and one list of text
    cells per case, in table order. Shows the case, its outcome, the swept parameters, Q*, its
    fit window, R^2, the discharged share, the wall time and the note."""
    headings = ["case", "status", *parameters, "Q* [kg/s]", "fit window [s]", "R^2",
                "discharged [%]", "wall [s]", "note"]
    rows = []
    for _, r in table.iterrows():
        status = r["finished"] if r["status"] == "done" else r["status"]
        window = "" if math.isnan(r["fit_t_start_s"]) else \
            f"{r['fit_t_start_s']:.4g}-{r['fit_t_end_s']:.4g}"
        share = r["discharged_fraction"]
        rows.append([r["case"], status, *(_cell(r[p]) for p in parameters),
                     _cell(r["q_star_kg_s"], 5), window, _cell(r["r2"]),
                     "" if math.isnan(share) else f"{100.0 * share:.1f}",
                     _cell(r["wall_time_s"], 3), r["note"]])
    return headings, rows
