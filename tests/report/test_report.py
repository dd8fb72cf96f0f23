"""``polysq report`` back end on synthetic run folders (no simulation).

Run folders are built with the real layout from validated variants of ``tests/data/
tiny_spheres.yaml``: the resolved config and folder name come from ``config.load``, the discharge
stage gets a linear discharge curve and a summary with known numbers. The checks: the table copies
the summaries, swept parameters are found (from ``sweep.json`` or from differing configs), the
plotted data equal the table, PNG and SVG files load back, jammed and unfinished cases are shown as
such, and damaged input raises ``ReportError`` with a one-line message naming the file.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import matplotlib.image
import matplotlib.text
import numpy as np
import pandas as pd
import pytest
import yaml

from polysq_cli.config.load import (load_yaml, parse_case, resolved_yaml, run_folder_name,
                                    validate_data)
from polysq_cli.config.schema import ShapeSpec
from polysq_cli.report import ReportError
from polysq_cli.report.collect import collect, shape_label
from polysq_cli.report.plots import blockiness_varies, q_star_vs_blockiness_figure, varies
from polysq_cli.report.writer import table_rows, write_report

BASE = Path(__file__).resolve().parents[1] / "data" / "tiny_spheres.yaml"
BED_KG = 0.005
DT = 1e-3


def make_case(name: str, edits: dict | None = None):
    """The tiny-spheres case named ``name`` with ``edits`` (dotted path -> value) applied."""
    data = load_yaml(BASE.read_text())
    data["name"] = name
    for path, value in (edits or {}).items():
        *parents, last = path.split(".")
        node = data
        for part in parents:
            node = node[int(part)] if isinstance(node, list) else node.setdefault(part, {})
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value
    case, _ = parse_case(yaml.safe_dump(data))
    return case


def curve(duration: float, final_fraction: float) -> pd.DataFrame:
    """A linear discharge at BED_KG / duration up to ``final_fraction``, sampled every DT."""
    t = np.arange(0.0, duration * final_fraction + 5 * DT, DT)
    frac = np.minimum(t / duration, final_fraction)
    return pd.DataFrame(dict(time_s=t, discharged_mass_kg=frac * BED_KG, discharged_fraction=frac,
                             n_discharged=np.round(frac * 60).astype(int)))


def write_run(parent: Path, case, *, duration: float = 0.1, final_fraction: float = 0.95,
              finished: str | None = "discharged", q_star: float | None = None,
              config_only: bool = False) -> Path:
    """A run folder of ``case`` under ``parent``; ``finished`` None leaves the discharge stage
    unfinished (a partial curve whose last line is half written)."""
    folder = parent / run_folder_name(case)
    folder.mkdir(parents=True)
    (folder / "config.resolved.yaml").write_text(resolved_yaml(case))
    if config_only:
        return folder
    (folder / "01_packing").mkdir()
    (folder / "01_packing" / "done.json").write_text(json.dumps(
        dict(finished="settled", steps=100, sim_time_s=0.3, wall_time_s=2.0, summary=None)))
    sdir = folder / "02_discharge"
    sdir.mkdir()
    c = curve(duration, final_fraction)
    if finished is None:
        text = c.to_csv(index=False)
        (sdir / "discharge.csv").write_text(text + "0.2,0.00")
        return folder
    c.to_csv(sdir / "discharge.csv", index=False)
    fitted = q_star is not None
    summary = dict(q_star_kg_s=q_star, flow_rate_window=[0.2, 0.8],
                   window_time_s=[0.2 * duration, 0.8 * duration] if fitted else [None, None],
                   r2=1.0 if fitted else None, fit_points=61 if fitted else 0,
                   bed_mass_kg=BED_KG, discharged_mass_kg=final_fraction * BED_KG,
                   discharged_fraction=final_fraction, jammed=finished == "jammed",
                   finished=finished, wall_time_s=3.0, steps=1000)
    (sdir / "summary.json").write_text(json.dumps(summary))
    (sdir / "done.json").write_text(json.dumps(
        dict(finished=finished, steps=1000, sim_time_s=float(c["time_s"].iloc[-1]),
             wall_time_s=3.5, summary=summary)))
    return folder


ANGLE = "geometry.hopper.base_angle_deg"
SHAPE = "species.0.shape"
SHAPES = {"sphere": {"preset": "sphere"}, "cube": {"preset": "cube"},
          "sq4": {"semi_axes": [1, 1, 1], "blockiness": 4},
          "sq6": {"semi_axes": [1, 1, 1], "blockiness": 6}, "pebble": {"preset": "pebble"}}
# (angle, shape) -> how the case ended; Q* = BED_KG / duration where a fit exists.
OUTCOMES = {
    (30, "sphere"): dict(duration=0.10),
    (30, "cube"): dict(duration=0.125),
    (30, "sq4"): dict(duration=0.2, final_fraction=0.9, finished="jammed"),
    (30, "sq6"): dict(duration=0.25),
    (30, "pebble"): "pending",
    (60, "sphere"): dict(duration=0.08),
    (60, "cube"): dict(duration=0.1, final_fraction=0.1, finished="jammed", fitted=False),
    (60, "sq4"): "running",
    (60, "sq6"): dict(duration=0.2),
    (60, "pebble"): "failed",
}


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    """A sweep folder: hopper angle x shape, with every outcome a case can have."""
    root = tmp_path_factory.mktemp("sweep") / "angle-shape"
    root.mkdir()
    cases = []
    for (angle, shape), outcome in OUTCOMES.items():
        name = f"hopper-a{angle}-{shape}"
        case = make_case(name, {ANGLE: angle, SHAPE: SHAPES[shape]})
        entry = dict(name=name, folder=run_folder_name(case),
                     params={ANGLE: angle, SHAPE: SHAPES[shape]}, status="done", error=None)
        if outcome == "pending":
            entry["status"] = "pending"
        elif outcome == "failed":
            write_run(root, case, config_only=True)
            entry.update(status="failed", error="packing: numba raised MemoryError")
        elif outcome == "running":
            write_run(root, case, finished=None)
            entry["status"] = "running"
        else:
            kw = dict(outcome)
            fitted = kw.pop("fitted", True)
            write_run(root, case, q_star=BED_KG / kw["duration"] if fitted else None, **kw)
        cases.append(entry)
    (root / "sweep.json").write_text(json.dumps(
        dict(name="angle-shape", parameters=[ANGLE, SHAPE], cases=cases)))
    return root


@pytest.fixture(scope="module")
def report(sweep, tmp_path_factory):
    return write_report(sweep, tmp_path_factory.mktemp("out") / "report")


def expected_q(angle, shape) -> float:
    outcome = OUTCOMES[(angle, shape)]
    if isinstance(outcome, str) or not outcome.get("fitted", True):
        return math.nan
    return BED_KG / outcome["duration"]


def figure_text(fig) -> str:
    return "\n".join(t.get_text() for t in fig.findobj(matplotlib.text.Text))


def lines(ax, gid):
    return [line for line in ax.lines if line.get_gid() == gid]


# -- the table ------------------------------------------------------------------------------------
def test_sweep_table_copies_the_summaries(sweep, report):
    table = report.table
    assert report.parameters == (ANGLE, SHAPE)
    assert list(table["case"]) == [f"hopper-a{a}-{s}" for a, s in OUTCOMES]
    for (angle, shape), (_, row) in zip(OUTCOMES, table.iterrows()):
        summary_path = sweep / row["folder"] / "02_discharge" / "summary.json"
        if summary_path.exists():
            summary = json.loads(summary_path.read_text())
            assert row["discharged_fraction"] == summary["discharged_fraction"]
            assert row["fit_fraction_lo"] == 0.2 and row["fit_fraction_hi"] == 0.8
        np.testing.assert_equal(row["q_star_kg_s"], expected_q(angle, shape))
        assert row[ANGLE] == angle
        if row["status"] != "pending":  # a pending case has no resolved config yet
            assert row["base_angle_deg"] == angle
    assert list(table[SHAPE]) == ["sphere", "cube", "sq 1:1:1 n=4", "sq 1:1:1 n=6",
                                  "pebble"] * 2
    assert list(table["n1"].iloc[5:]) == [2.0, 6.0, 4.0, 6.0, 2.0]
    assert list(table["shape_class"].iloc[5:]) == ["sphere", "sq", "sq", "sq", "polysq"]
    assert (table["n_particles"].dropna() == 60).all()
    assert (table["d_eq_m"].dropna() == 0.004).all()
    done = table["status"] == "done"
    assert (table.loc[done, "wall_time_s"] == 5.5).all()
    assert (table.loc[done, "discharge_wall_time_s"] == 3.0).all()


def test_jammed_and_unfinished_cases_are_shown(report):
    t = report.table.set_index("case")
    late = t.loc["hopper-a30-sq4"]
    assert late["status"] == "done" and late["finished"] == "jammed" and late["jammed"]
    assert late["q_star_kg_s"] == pytest.approx(BED_KG / 0.2)
    assert "jammed at 90.0% discharged" in late["note"]
    early = t.loc["hopper-a60-cube"]
    assert early["jammed"] and math.isnan(early["q_star_kg_s"])
    assert early["note"].startswith("no Q*: jammed at 10.0% discharged")
    running = t.loc["hopper-a60-sq4"]
    assert running["status"] == "running" and running["finished"] == ""
    assert math.isnan(running["q_star_kg_s"])
    assert running["discharged_fraction"] == pytest.approx(0.95)  # half-written line dropped
    failed = t.loc["hopper-a60-pebble"]
    assert failed["status"] == "failed" and "MemoryError" in failed["note"]
    assert failed["base_angle_deg"] == 60  # its config exists: it can be placed on the plots
    pending = t.loc["hopper-a30-pebble"]
    assert pending["status"] == "pending" and pending["note"] == "not run yet"
    assert math.isnan(pending["base_angle_deg"]) and pending[SHAPE] == "pebble"


def test_table_rows_for_the_console(report):
    headings, rows = table_rows(report.table, report.parameters)
    assert headings[:4] == ["case", "status", ANGLE, SHAPE] and "Q* [kg/s]" in headings
    assert len(rows) == len(report.table) and all(len(r) == len(headings) for r in rows)
    by_case = {r[0]: dict(zip(headings, r)) for r in rows}
    assert by_case["hopper-a30-sphere"]["Q* [kg/s]"] == f"{BED_KG / 0.1:.5g}"
    assert by_case["hopper-a60-cube"]["status"] == "jammed"
    assert by_case["hopper-a60-cube"]["Q* [kg/s]"] == ""
    assert by_case["hopper-a30-pebble"]["status"] == "pending"


# -- files ----------------------------------------------------------------------------------------
def test_files_are_written_and_load_back(report):
    names = sorted(p.name for p in report.files)
    stems = ["discharged_mass", "q_star_by_shape", "q_star_vs_angle", "q_star_vs_blockiness"]
    assert names == sorted(["flow_rates.csv"] + [f"{s}.{e}" for s in stems
                                                 for e in ("png", "svg")])
    assert sorted(report.figures) == stems
    for path in report.files:
        assert path.parent == report.out_dir and path.stat().st_size > 0
        if path.suffix == ".png":
            image = matplotlib.image.imread(path)
            assert image.ndim == 3 and min(image.shape[:2]) > 100
        elif path.suffix == ".svg":
            assert ET.parse(path).getroot().tag.endswith("svg")
    assert not [p for p in report.out_dir.iterdir() if p.name.startswith(".")]
    csv = pd.read_csv(report.out_dir / "flow_rates.csv")
    assert list(csv.columns) == list(report.table.columns)
    np.testing.assert_allclose(csv["q_star_kg_s"], report.table["q_star_kg_s"], rtol=1e-15)
    assert list(csv["status"]) == list(report.table["status"])


def test_stale_figures_are_removed(sweep, report, tmp_path):
    out = tmp_path / "again"
    write_report(sweep, out)
    assert (out / "q_star_vs_angle.svg").exists()
    single = write_report(sweep / report.table["folder"].iloc[0], out)
    assert sorted(p.name for p in out.iterdir()) == [
        "discharged_mass.png", "discharged_mass.svg", "flow_rates.csv"]
    assert list(single.figures) == ["discharged_mass"]


# -- plotted data equal the table -----------------------------------------------------------------
def test_discharged_mass_curves(sweep, report):
    ax = report.figures["discharged_mass"].axes[0]
    assert ax.get_xlabel() == "time t [s]" and ax.get_ylabel() == "discharged mass [%]"
    curves = lines(ax, "discharge")
    table = report.table.set_index("case")
    labels = [c.get_label() for c in curves]
    assert labels == ["hopper-a30-sphere: sphere, 30°", "hopper-a30-cube: cube, 30°",
                      "hopper-a30-sq4: sq 1:1:1 n=4, 30° (jammed)",
                      "hopper-a30-sq6: sq 1:1:1 n=6, 30°", "hopper-a60-sphere: sphere, 60°",
                      "hopper-a60-cube: cube, 60° (jammed)",
                      "hopper-a60-sq4: sq 1:1:1 n=4, 60° (running)",
                      "hopper-a60-sq6: sq 1:1:1 n=6, 60°"]
    for line in curves:
        case = line.get_label().split(":")[0]
        data = pd.read_csv(sweep / table.loc[case, "folder"] / "02_discharge" /
                           "discharge.csv", on_bad_lines="skip").dropna()
        np.testing.assert_allclose(line.get_ydata(), 100.0 * data["discharged_fraction"])
        np.testing.assert_allclose(line.get_xdata(), data["time_s"])
    styles = [c.get_linestyle() for c in curves]
    assert styles.count("--") == 1 and styles[6] == "--"  # only the running case is unfinished
    text = figure_text(report.figures["discharged_mass"])
    assert "hopper-a30-pebble: not run yet" in text and "hopper-a60-pebble: failed" in text


def test_q_star_vs_angle(report):
    ax = report.figures["q_star_vs_angle"].axes[0]
    assert ax.get_xlabel() == "base angle θ [°]" and ax.get_ylabel() == "Q* [kg/s]"
    table = report.table
    data = lines(ax, "q_star")
    assert [line.get_label() for line in data] == ["sphere", "cube", "sq 1:1:1 n=4",
                                                   "sq 1:1:1 n=6", "pebble"]
    for line in data:
        rows = table[(table["shape"] == line.get_label()) & table["base_angle_deg"].notna()]
        rows = rows.sort_values("base_angle_deg")
        np.testing.assert_array_equal(line.get_xdata(), rows["base_angle_deg"])
        np.testing.assert_array_equal(line.get_ydata(), rows["q_star_kg_s"])
    missing = sorted(x for line in lines(ax, "no_q_star") for x in line.get_xdata())
    assert missing == [60, 60, 60]  # jammed early, running and failed; pending has no angle
    (ringed,) = lines(ax, "jammed")
    assert list(ringed.get_xdata()) == [30]
    assert list(ringed.get_ydata()) == [pytest.approx(BED_KG / 0.2)]
    text = figure_text(report.figures["q_star_vs_angle"])
    for case in ("hopper-a60-cube", "hopper-a60-sq4", "hopper-a60-pebble", "hopper-a30-pebble"):
        assert f"no Q*: {case}" in text


def test_q_star_by_shape_bars(report):
    fig = report.figures["q_star_by_shape"]
    assert [ax.get_title() for ax in fig.axes] == ["θ = 30°", "θ = 60°"]
    table = report.table
    for ax, angle in zip(fig.axes, (30, 60)):
        rows = table[table["base_angle_deg"] == angle]
        bars = [p for p in ax.patches if p.get_gid() == "q_star_bar"]
        np.testing.assert_array_equal([b.get_height() for b in bars], rows["q_star_kg_s"])
        ticks = [t.get_text() for t in ax.get_xticklabels()]
        assert [ticks[round(b.get_x() + b.get_width() / 2)] for b in bars] == list(rows["shape"])
        assert [bool(b.get_hatch()) for b in bars] == [
            bool(j and not math.isnan(q)) for j, q in zip(rows["jammed"], rows["q_star_kg_s"])]
        assert ax.get_ylabel() == "Q* [kg/s]"
    assert len(lines(fig.axes[1], "no_q_star")[0].get_xdata()) == 3
    top = max(table["q_star_kg_s"])
    assert all(ax.get_ylim()[0] == 0.0 and ax.get_ylim()[1] >= top for ax in fig.axes)


def test_blockiness_plot_needs_n_to_vary_within_a_family(report):
    table = report.table
    others = table[~table["shape_family"].eq("sq 1:1:1")]
    assert varies(others, "n1") and not blockiness_varies(others)
    assert blockiness_varies(table)


def test_q_star_vs_blockiness_panels(report):
    fig = report.figures["q_star_vs_blockiness"]
    assert [ax.get_title() for ax in fig.axes] == ["θ = 30°", "θ = 60°"]
    ax30 = fig.axes[0]
    assert ax30.get_xlabel() == "blockiness n"
    by_label = {line.get_label(): line for line in lines(ax30, "q_star")}
    assert list(by_label) == ["sphere", "cube", "sq 1:1:1"]  # the pending pebble has no angle
    assert list(by_label["cube"].get_xdata()) == [6.0]
    assert list(by_label["cube"].get_ydata()) == [pytest.approx(BED_KG / 0.125)]
    np.testing.assert_array_equal(by_label["sq 1:1:1"].get_xdata(), [4.0, 6.0])
    np.testing.assert_allclose(by_label["sq 1:1:1"].get_ydata(), [BED_KG / 0.2, BED_KG / 0.25])
    ax60 = fig.axes[1]
    (sq60,) = [line for line in lines(ax60, "q_star") if line.get_label() == "sq 1:1:1"]
    np.testing.assert_allclose(sq60.get_ydata(), [math.nan, BED_KG / 0.2])  # n = 4 is running
    assert ax60.get_ylim()[0] == 0.0 and ax60.get_ylim()[1] >= BED_KG / 0.08


# -- run folders without sweep.json ---------------------------------------------------------------
def test_loose_runs_find_what_varies(tmp_path):
    families = {"sq": {"semi_axes": [1, 1, 1]},
                "polysq": {"rx": [1, 0.7], "ry": [1, 0.4], "rz": [1, 0.5]}}
    durations = {}
    for family, spec in families.items():
        for n in (2, 4, 6):
            case = make_case(f"{family}-n{n}", {SHAPE: {**spec, "blockiness": n}, ANGLE: 45})
            durations[case.name] = 0.1 + 0.01 * n + (0.005 if family == "sq" else 0.0)
            # One level down and two levels down (a group folder) are both searched.
            parent = tmp_path / "group" if n == 6 else tmp_path
            write_run(parent, case, duration=durations[case.name],
                      q_star=BED_KG / durations[case.name])
    unfinished = make_case("sq-n8", {SHAPE: {"semi_axes": [1, 1, 1], "blockiness": 8},
                                     ANGLE: 45})
    write_run(tmp_path, unfinished, finished=None)
    (tmp_path / "notes").mkdir()
    col = collect(tmp_path)
    assert col.kind == "runs" and col.parameters == (SHAPE,)
    table = col.table
    assert list(table["folder"]) == sorted(table["folder"])
    assert set(table["case"]) == set(durations) | {"sq-n8"}
    assert table.set_index("case").loc["sq-n8", "status"] == "incomplete"
    assert "has not finished" in table.set_index("case").loc["sq-n8", "note"]
    for _, row in table[table["status"] == "done"].iterrows():
        assert row["q_star_kg_s"] == BED_KG / durations[row["case"]]
    assert set(table["shape_family"]) == {"sq 1:1:1", "polysq 1:0.7,1:0.4,1:0.5"}
    fig = q_star_vs_blockiness_figure(table, col.parameters)
    (ax,) = fig.axes
    for line in lines(ax, "q_star"):
        rows = table[table["shape_family"] == line.get_label()].sort_values("n1")
        np.testing.assert_array_equal(line.get_xdata(), rows["n1"])
        np.testing.assert_array_equal(line.get_ydata(), rows["q_star_kg_s"])
    assert [line.get_xdata()[0] for line in lines(ax, "no_q_star")] == [8.0]


def test_seed_study_and_hopper_edits_are_parameters(tmp_path):
    for k, (seed, width) in enumerate([(1, 0.016), (2, 0.016), (3, 0.014)]):
        write_run(tmp_path, make_case(f"seed-{k}", {"seed": seed,
                                                    "geometry.hopper.orifice_width": width,
                                                    "output.directory": f"runs{k}"}),
                  q_star=0.05)
    col = collect(tmp_path)
    assert col.parameters == ("seed", "geometry.hopper.orifice_width")
    assert list(col.table["seed"]) == [1, 2, 3]


def test_single_run_folder(tmp_path):
    folder = write_run(tmp_path, make_case("one"), q_star=0.042)
    result = write_report(folder)
    assert result.out_dir == folder / "report"
    assert result.collection.kind == "run" and result.parameters == ()
    assert list(result.table["q_star_kg_s"]) == [0.042]
    assert result.table["folder"].iloc[0] == folder.name
    assert list(result.figures) == ["discharged_mass"]


def test_shape_labels():
    def label(spec):
        return shape_label(validate_data(ShapeSpec, spec))

    assert label({"preset": "pebble"}) == "pebble"
    assert label({"preset": "cube", "blockiness": 4}) == "cube n=4"
    assert label({"preset": "cylinder", "n1": 4}) == "cylinder n1=4 n2=2"
    assert label({"semi_axes": [3, 4, 5]}) == "sq 3:4:5 n=2"
    assert label({"semi_axes": [1, 1, 1], "n1": 6}) == "sq 1:1:1 n1=6 n2=2"
    assert label({"rx": [1, 0.5], "ry": [1, 1], "rz": [1, 1], "blockiness": 3}) == \
        "polysq 1:0.5,1:1,1:1 n=3"


# -- errors ---------------------------------------------------------------------------------------
def _one_line(exc_info) -> str:
    text = str(exc_info.value)
    assert "\n" not in text
    return text


def test_no_runs_is_an_error(tmp_path):
    with pytest.raises(ReportError) as err:
        collect(tmp_path / "nowhere")
    assert "nowhere: no such folder" in _one_line(err)
    with pytest.raises(ReportError) as err:
        write_report(tmp_path)
    assert str(tmp_path) in _one_line(err) and "no run folders found" in str(err.value)
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(ReportError, match="is a file"):
        collect(tmp_path / "file.txt")


@pytest.mark.parametrize("damage, message", [
    ("summary_json", "cannot read the discharge summary"),
    ("summary_keys", "not a discharge summary (missing or invalid: q_star_kg_s,"),
    ("summary_types", "not a discharge summary (missing or invalid: discharged_fraction)"),
    ("discharge_csv", "discharge curve needs numeric columns"),
    ("config", "config.resolved.yaml"),
])
def test_damaged_run_folder_is_an_error(tmp_path, damage, message):
    folder = write_run(tmp_path, make_case("broken"), q_star=0.05)
    sdir = folder / "02_discharge"
    if damage == "summary_json":
        (sdir / "summary.json").write_text('{"q_star_kg_s": 0.0')
    elif damage == "summary_keys":
        (sdir / "summary.json").write_text('{"r2": 1.0}')
    elif damage == "summary_types":
        summary = json.loads((sdir / "summary.json").read_text())
        (sdir / "summary.json").write_text(json.dumps({**summary, "discharged_fraction": "95%"}))
    elif damage == "discharge_csv":
        (sdir / "discharge.csv").write_text("time,mass\n0,0\n")
    else:
        (folder / "config.resolved.yaml").write_text("name: [unclosed\n")
    with pytest.raises(ReportError) as err:
        write_report(tmp_path)
    text = _one_line(err)
    assert message in text and str(folder) in text
    assert "--force" in text


def test_bad_sweep_record_is_an_error(tmp_path):
    (tmp_path / "sweep.json").write_text('{"name": "x", "cases": [{"name": "a"}]}')
    with pytest.raises(ReportError) as err:
        collect(tmp_path)
    assert "sweep.json: not a sweep record" in _one_line(err)
    assert "rerun the sweep with `polysq sweep" in str(err.value)
    (tmp_path / "sweep.json").write_text("not json")
    with pytest.raises(ReportError, match="cannot read the sweep record"):
        collect(tmp_path)


def test_sweep_paths_in_bracket_form_are_dotted(tmp_path):
    case = make_case("bracket", {SHAPE: {"preset": "cube"}})
    write_run(tmp_path, case, q_star=0.03)
    (tmp_path / "sweep.json").write_text(json.dumps(dict(
        name="b", parameters=["species[0].shape"],
        cases=[dict(name="bracket", folder=run_folder_name(case),
                    params={"species[0].shape": {"preset": "cube"}}, status="done")])))
    col = collect(tmp_path)
    assert col.parameters == (SHAPE,) and list(col.table[SHAPE]) == ["cube"]
