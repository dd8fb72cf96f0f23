"""Figures of a flow-rate report (paper Figs. 12, 14, 16 and 18), headless.

Each function returns a ``matplotlib.figure.Figure`` on an Agg canvas (pyplot is never used, so
nothing depends on a display or on global figure state); ``figures_for`` picks the figures that
the varying quantities make meaningful:

- ``discharged_mass``: discharged mass [%] against time per case (Fig. 12), always;
- ``q_star_vs_angle``: Q* against the hopper base angle, one line per shape and other swept
  parameters (Fig. 14), when the base angle varies;
- ``q_star_vs_blockiness``: Q* against the blockiness, one panel per base angle and one line per
  shape family (Fig. 16), when n1 or n2 varies within a shape family;
- ``q_star_by_shape``: Q* bars per shape, one panel per base angle (Fig. 18), when the shape
  family varies.

Nothing is dropped silently. A case without Q* (jammed or stopped before the fit window, not run,
failed) is drawn as an ``x`` on the bottom edge of the axes at its abscissa and listed with the
reason in a note under the figure; a case that jammed after the fit window keeps its Q* and is
ringed. The artists carry gids so that tests and scripts can read the plotted data back:
``q_star`` (the data lines, NaN where Q* is missing, points sorted by abscissa; the label is the
group), ``no_q_star`` and ``jammed`` (the markers), ``discharge`` (Fig. 12 curves, labelled by
case), ``q_star_bar`` (the bars, NaN height where Q* is missing).
"""

from __future__ import annotations

import math
import textwrap
from typing import Sequence

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.transforms import blended_transform_factory

from polysq_cli.report.collect import HOPPER_PATH, SHAPE_PATH, Collection

Q_LABEL = "Q* [kg/s]"
ANGLE_LABEL = "base angle θ [°]"
TIME_LABEL = "time t [s]"
MASS_LABEL = "discharged mass [%]"
_MAX_NOTED = 8
_MAX_PANEL_COLUMNS = 4
# Height of the "no Q*" markers as a fraction of the axes: visibly off the data, inside the frame.
_MISSING_Y = 0.03


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def case_labels(table: pd.DataFrame) -> list[str]:
    """Case names, or run folders where two runs share a case name."""
    dup = table["case"].duplicated(keep=False)
    return [f if d else c for c, f, d in zip(table["case"], table["folder"], dup)]


def _distinct(values: pd.Series) -> list:
    return list(dict.fromkeys(v for v in values if not _missing(v)))


def _missing(v) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v)) or v is pd.NA


def varies(table: pd.DataFrame, column: str) -> bool:
    """Whether ``column`` takes two or more distinct known values."""
    return column in table and len(_distinct(table[column])) > 1


def blockiness_varies(table: pd.DataFrame) -> bool:
    """Whether n1 or n2 varies within one shape family; across families alone (sphere against
    cube) there is no curve to draw and the bars by shape show it."""
    known = table[table["shape_family"].notna()]
    return any(varies(rows, "n1") or varies(rows, "n2")
               for _, rows in known.groupby("shape_family", sort=False))


def _short_name(path: str) -> str:
    words = [w for w in path.split(".") if not w.isdigit()]
    return words[-1] if words else path


def _group_labels(table: pd.DataFrame, columns: Sequence[str]) -> list[str]:
    """One label per row from the values of ``columns``: a shape column's value alone (it reads
    as a shape), any other column as ``name=value``."""
    labels = []
    for _, row in table.iterrows():
        parts = []
        for col in columns:
            value = row[col]
            text = "?" if _missing(value) else (f"{value:g}" if isinstance(value, float)
                                                else str(value))
            parts.append(text if col in ("shape", "shape_family") else
                         f"{_short_name(col)}={text}")
        labels.append(", ".join(parts))
    return labels


def _other_parameters(table: pd.DataFrame, parameters: Sequence[str]) -> list[str]:
    """Swept parameters that are neither the hopper nor a species shape (seed, size, ...)."""
    return [p for p in parameters if not HOPPER_PATH.match(p) and not SHAPE_PATH.match(p)
            and varies(table, p)]


def _reason(row: pd.Series) -> str:
    return row["note"] if isinstance(row["note"], str) and row["note"] else row["status"]


def _add_note(fig: Figure, lines: list[str]) -> None:
    if not lines:
        return
    if len(lines) > _MAX_NOTED:
        lines = lines[:_MAX_NOTED] + [f"and {len(lines) - _MAX_NOTED} more (see flow_rates.csv)"]
    width = int(fig.get_figwidth() * 16)
    text = "\n".join(textwrap.fill(line, width, subsequent_indent="    ") for line in lines)
    fig.supxlabel(text, fontsize=7, ha="left", x=0.0, multialignment="left")


def _no_q_note(table: pd.DataFrame, labels: list[str]) -> list[str]:
    return [f"no Q*: {label}: {_reason(row).removeprefix('no Q*: ')}" for label, (_, row)
            in zip(labels, table.iterrows()) if math.isnan(row["q_star_kg_s"])]


def _panels(n: int, panel_width: float = 4.2,
            panel_height: float = 3.4) -> tuple[Figure, list]:
    ncols = min(n, _MAX_PANEL_COLUMNS)
    nrows = math.ceil(n / ncols)
    fig = _figure(panel_width * ncols, panel_height * nrows + 0.6)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharey=True).ravel().tolist()
    for ax in axes[n:]:
        fig.delaxes(ax)
    return fig, axes[:n]


def _legend(ax) -> None:
    handles, _ = ax.get_legend_handles_labels()
    handles.sort(key=lambda h: h.get_gid() != "q_star")
    # The "no Q*" markers take their line's colour; the legend explains the symbol once, neutral.
    if any(line.get_gid() == "no_q_star" for line in ax.lines):
        handles.append(Line2D([], [], ls="none", marker="x", ms=8, mew=2, color="0.3",
                              label="no Q* (see note)"))
    if handles:
        ax.legend(handles=handles, fontsize="small", ncol=1 + len(handles) // 12)


def _floor_at_zero(axes: list) -> None:
    """Q* axes start at zero; set once all panels sharing the axis are drawn, since fixing a
    limit freezes the autoscaling of every panel that shares it."""
    for ax in axes:
        ax.autoscale_view()
    axes[0].set_ylim(bottom=0.0)


def _angle_title(angle: float) -> str:
    return f"θ = {angle:g}°"


# -- Fig. 12 --------------------------------------------------------------------------------------
def discharged_mass_figure(collection: Collection) -> Figure:
    """Discharged mass [%] (100 x discharged fraction) against time since the gate opened, one
    line per case with a curve; unfinished curves dashed, the outcome in the legend."""
    table = collection.table
    labels = case_labels(table)
    # The paper's two study axes, named in the legend when they vary.
    shown = [c for c in ("shape", "base_angle_deg") if varies(table, c)]
    fig = _figure(7.0, 4.6)
    ax = fig.add_subplot()
    missing = []
    for run, label, (_, row) in zip(collection.runs, labels, table.iterrows()):
        if run.discharge is None:
            missing.append(f"not shown: {label}: {_reason(row)}")
            continue
        parts = [f"{row[c]:g}°" if c == "base_angle_deg" else str(row[c]) for c in shown
                 if not _missing(row[c])]
        if parts:
            label = f"{label}: {', '.join(parts)}"
        outcome = row["finished"] if row["status"] == "done" else row["status"]
        ax.plot(run.discharge["time_s"].to_numpy(),
                100.0 * run.discharge["discharged_fraction"].to_numpy(),
                ls="-" if row["status"] == "done" else "--", gid="discharge",
                label=label if outcome == "discharged" else f"{label} ({outcome})")
    ax.set_xlabel(TIME_LABEL)
    ax.set_ylabel(MASS_LABEL)
    ax.set_ylim(0.0, 100.0)
    ax.set_xlim(left=0.0)
    ax.grid(alpha=0.3)
    ax.set_title("Discharged mass against time")
    _legend(ax)
    _add_note(fig, missing)
    return fig


# -- line plots of Q* (Figs. 14 and 16) -----------------------------------------------------------
def _q_lines(ax, table: pd.DataFrame, x: str, groups: list[str]) -> None:
    """Plot Q* against column ``x`` for each distinct group label (rows of ``table``)."""
    missing_transform = blended_transform_factory(ax.transData, ax.transAxes)
    keys = pd.Series(groups, index=table.index)
    stacked: dict[float, int] = {}
    first_jammed = True
    for group in dict.fromkeys(groups):
        rows = table[(keys == group) & table[x].notna()].sort_values(x, kind="stable")
        if rows.empty:
            continue
        q = rows["q_star_kg_s"].to_numpy(dtype=float)
        xs = rows[x].to_numpy(dtype=float)
        (line,) = ax.plot(xs, q, marker="o", gid="q_star", label=group or None)
        gap = np.isnan(q)
        if gap.any():
            # Stacked upwards where several groups miss Q* at one abscissa, so none hides another.
            heights = []
            for value in xs[gap]:
                heights.append(_MISSING_Y * (1 + 1.5 * stacked.get(value, 0)))
                stacked[value] = stacked.get(value, 0) + 1
            ax.plot(xs[gap], heights, ls="none", marker="x", ms=8, mew=2,
                    color=line.get_color(), transform=missing_transform, clip_on=False,
                    gid="no_q_star")
        jam = rows["jammed"].to_numpy(dtype=bool) & ~gap
        if jam.any():
            ax.plot(xs[jam], q[jam], ls="none", marker="o", ms=12, mfc="none", color="k",
                    gid="jammed", label="jammed after the fit window" if first_jammed else None)
            first_jammed = False
    ax.set_ylabel(Q_LABEL)
    ax.grid(alpha=0.3)


def q_star_vs_angle_figure(table: pd.DataFrame, parameters: Sequence[str]) -> Figure:
    """Q* against the hopper base angle, one line per shape (and per value of the other swept
    parameters)."""
    columns = (["shape"] if varies(table, "shape") else []) + _other_parameters(table,
                                                                                 parameters)
    groups = _group_labels(table, columns)
    fig = _figure(6.4, 4.6)
    ax = fig.add_subplot()
    _q_lines(ax, table, "base_angle_deg", groups)
    _floor_at_zero([ax])
    ax.set_xlabel(ANGLE_LABEL)
    ax.set_title("Flow rate against hopper angle")
    _legend(ax)
    _add_note(fig, _no_q_note(table, case_labels(table)))
    return fig


def _blockiness_axis(table: pd.DataFrame) -> tuple[str, str, list[str]]:
    """Abscissa column, its axis label and extra group columns for the blockiness plot."""
    known = table[["n1", "n2"]].dropna()
    if (known["n1"] == known["n2"]).all():
        return "n1", "blockiness n", []
    if varies(table, "n1"):
        return "n1", "blockiness n1", ["n2"] if varies(table, "n2") else []
    return "n2", "blockiness n2", []


def q_star_vs_blockiness_figure(table: pd.DataFrame, parameters: Sequence[str]) -> Figure:
    """Q* against the blockiness, one panel per hopper angle, one line per shape family (and
    per value of the other swept parameters)."""
    x, xlabel, extra = _blockiness_axis(table)
    columns = (["shape_family"] if varies(table, "shape_family") else []) + extra + \
        _other_parameters(table, parameters)
    groups = pd.Series(_group_labels(table, columns), index=table.index)
    angles = sorted(_distinct(table["base_angle_deg"]))
    fig, axes = _panels(max(len(angles), 1))
    for ax, angle in zip(axes, angles):
        sel = table["base_angle_deg"] == angle
        _q_lines(ax, table[sel], x, groups[sel].tolist())
        ax.set_xlabel(xlabel)
        ax.set_title(_angle_title(angle))
        _legend(ax)
    _floor_at_zero(axes)
    fig.suptitle("Flow rate against blockiness")
    labels = case_labels(table)
    # Species that differ in blockiness leave n NaN: such a case has a Q* but no abscissa.
    _add_note(fig, _no_q_note(table, labels) + [
        f"not placed (species differ in blockiness): {label}" for label, (_, row)
        in zip(labels, table.iterrows()) if not math.isnan(row["q_star_kg_s"])
        and math.isnan(row[x])])
    return fig


# -- Fig. 18 --------------------------------------------------------------------------------------
def q_star_by_shape_figure(table: pd.DataFrame, parameters: Sequence[str]) -> Figure:
    """Q* as bars per shape (and per value of the other swept parameters), one panel per hopper
    angle; a missing Q* leaves an empty slot marked ``x`` and labelled with the outcome, a bar
    of a case that jammed after the fit window is hatched."""
    bars = pd.Series(_group_labels(table, ["shape"] + _other_parameters(table, parameters)),
                     index=table.index)
    order = list(dict.fromkeys(bars[table["base_angle_deg"].notna()]))
    angles = sorted(_distinct(table["base_angle_deg"]))
    fig, axes = _panels(max(len(angles), 1), panel_width=max(4.2, 0.5 * len(order) + 1.5),
                        panel_height=4.2)
    for ax, angle in zip(axes, angles):
        rows = table[table["base_angle_deg"] == angle]
        names = bars[rows.index]
        pos = np.array([order.index(n) for n in names], dtype=float)
        heights = rows["q_star_kg_s"].to_numpy(dtype=float)
        gap = np.isnan(heights)
        jam = rows["jammed"].to_numpy(dtype=bool) & ~gap
        container = ax.bar(pos, heights, width=0.7, color="C0", edgecolor="k")
        for patch, jammed in zip(container.patches, jam):
            patch.set_gid("q_star_bar")
            if jammed:
                patch.set_hatch("//")
        if gap.any():
            transform = blended_transform_factory(ax.transData, ax.transAxes)
            ax.plot(pos[gap], np.full(gap.sum(), _MISSING_Y), ls="none", marker="x", ms=8,
                    mew=2, color="C3", transform=transform, clip_on=False, gid="no_q_star")
            for p, (_, row) in zip(pos[gap], rows[gap].iterrows()):
                ax.text(p, 2 * _MISSING_Y, "no Q*: " + (row["finished"] or row["status"]),
                        transform=transform, rotation=90, ha="center", va="bottom",
                        fontsize=7)
        ax.set_xticks(range(len(order)), order, rotation=35, ha="right", fontsize="small")
        ax.set_xlim(-0.6, len(order) - 0.4)
        ax.set_ylabel(Q_LABEL)
        ax.set_title(_angle_title(angle))
        ax.grid(axis="y", alpha=0.3)
    _floor_at_zero(axes)
    late_jam = (table["jammed"] & table["q_star_kg_s"].notna()).any()
    fig.suptitle("Flow rate by shape" + (" (hatched: jammed after the fit window)"
                                         if late_jam else ""))
    _add_note(fig, _no_q_note(table, case_labels(table)))
    return fig


def figures_for(collection: Collection) -> dict[str, Figure]:
    """The figures that fit what varies in ``collection``, by file stem (see the module
    docstring)."""
    table, parameters = collection.table, collection.parameters
    figures = {"discharged_mass": discharged_mass_figure(collection)}
    if varies(table, "base_angle_deg"):
        figures["q_star_vs_angle"] = q_star_vs_angle_figure(table, parameters)
    if blockiness_varies(table):
        figures["q_star_vs_blockiness"] = q_star_vs_blockiness_figure(table, parameters)
    if varies(table, "shape_family"):
        figures["q_star_by_shape"] = q_star_by_shape_figure(table, parameters)
    return figures
