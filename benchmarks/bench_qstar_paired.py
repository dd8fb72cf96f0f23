"""Q* against the time step with the bed held fixed: paired discharges of one packed bed.

    .venv/bin/python benchmarks/bench_qstar_paired.py --seeds 1-16 [--replicates K] [--out FILE]
        [--also 0.1] [--skip-checks]

``bench_qstar_precision`` compares the mean Q* of independent beds, whose scatter (about 7 % per
bed) hides a time-step error of 2 %. Here each insertion seed's case (the work-precision
hopper: the quick-start case with 150 pebbles) runs once at the defaults through the pipeline
(packing, then discharge: Q* "defaults"); its packed bed (the packing stage's final.h5) is then
discharged again, outside the pipeline, at
- the default step (a check: it must give the pipeline's Q* exactly),
- the default step times (1 + 1e-9) (the same bed, trajectories that part by chaos alone: the
  scatter of Q* that no choice of step can remove), and
- the reference step, 0.05 Rayleigh steps.
The difference reference - defaults of one bed is then free of the bed-to-bed scatter, as far
as the discharge of a given bed is not chaotic itself (the second line measures how far it is).
``--also F[,F...]`` discharges the bed at F Rayleigh steps too (a candidate default), and the
table adds the pairs Q*(F) - Q*(defaults) and Q*(reference) - Q*(F). ``--skip-checks`` leaves
out the first two discharges (the bit-for-bit check and the chaos-only one) of new seeds.
``--replicates K`` adds K more pairs per bed, the default and the reference step each times
(1 + 2k 1e-9), k = 1 .. K: chaos makes them independent discharges of the same bed, at a
fraction of the cost of a new bed. The packing's own time-step error is not in these
differences: ``--pack-reference`` (its own ``--out`` file) runs each seed's case at the
reference step throughout (packing and discharge) and ``--replicates`` more discharges of that
bed at the reference step; ``--compare FILE`` (of such runs) then prints the packing's effect,
Q*(beds packed at the reference) - Q*(beds packed at the defaults), both discharged at the
reference step. Those are different beds (unpaired).

One JSON line per seed goes to ``--out`` (appended; seeds already there are skipped, or
extended with the replicates and ``--also`` steps they lack), and the table of the differences
is printed at the end, over all the ``--out`` files given (two processes side by side write
one each): per bed the mean over its pairs of Q*(reference) - Q*(defaults), then the mean and
standard error over the beds, relative to the mean Q* at the defaults.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

import bench_peer_liggghts as peer  # noqa: E402
from polysq_cli.config.derive import case_rayleigh_time_step  # noqa: E402
from polysq_cli.engine.scene import scene_from_case  # noqa: E402
from polysq_cli.geometry.mesh import orifice_z  # noqa: E402
from polysq_cli.io.checkpoint import load_checkpoint  # noqa: E402
from polysq_cli.pipeline.runner import run_case, run_folder_name, stage_hashes  # noqa: E402
from polysq_cli.pipeline.stages import Counters, StageWriters, flow_rate, run_discharge  # noqa: E402

REFERENCE = 0.05
CHAOS = 1e-9
OUT_DIR = ROOT / "runs" / "benchmarks" / "qstar-paired"


def seed_case(seed: int):
    """The work-precision hopper's case of one insertion seed, at the defaults."""
    case = peer.load(ROOT / "configs" / "quickstart.yaml")
    species = [dict(case.species[0].model_dump(mode="json"), count=150)]
    return peer.with_output(peer.modified(case, seed=seed, species=species), OUT_DIR)


def discharge_again(case, packed: Path, h_pack: str, dt: float) -> tuple[float, float]:
    """(Q* kg/s, wall s) of the packed bed ``packed`` discharged at time step ``dt``."""
    pack, stage = case.stages
    scene = scene_from_case(case)
    load_checkpoint(packed, scene, config_hash=h_pack, stage=pack.name)
    scene.dt = dt
    writers = StageWriters()
    t0 = time.perf_counter()
    run_discharge(scene, stage, orifice_z(case.geometry) - stage.cut_below_orifice,
                  Counters(start_step=scene.step), writers, case.output)
    return flow_rate(writers.records, tuple(stage.flow_rate_window)).q_star, \
        time.perf_counter() - t0


def packed_bed(case) -> tuple[Path, str]:
    """(the packing stage's final.h5, that stage's hash) of a case the pipeline has run."""
    folder = Path(case.output.directory) / run_folder_name(case)
    return folder / f"01_{case.stages[0].name}" / "final.h5", stage_hashes(case)[0]


def one_seed(seed: int, checks: bool = True) -> dict:
    case = seed_case(seed)
    t0 = time.perf_counter()
    results = run_case(case)
    row = dict(seed=seed, q_pipeline=results[1].summary["q_star_kg_s"],
               wall_pipeline_s=time.perf_counter() - t0)
    packed, h_pack = packed_bed(case)
    t_r = case_rayleigh_time_step(case)
    dt = t_r * case.time_step.rayleigh_fraction
    steps = (("q_again", dt), ("q_chaos", dt * (1.0 + CHAOS))) if checks else ()
    for name, step in steps + (("q_reference", t_r * REFERENCE),):
        row[name], row[name + "_wall_s"] = discharge_again(case, packed, h_pack, step)
    return row


def bed_discharges(seed: int):
    """(the seed's case, q(fraction)): Q* of its packed bed discharged at ``fraction`` Rayleigh
    steps."""
    case = seed_case(seed)
    packed, h_pack = packed_bed(case)
    t_r = case_rayleigh_time_step(case)
    return case, lambda fraction: discharge_again(case, packed, h_pack, t_r * fraction)[0]


def also(row: dict, fractions: list[float]) -> dict:
    """``row`` with its bed discharged at each of ``fractions`` Rayleigh steps it lacks, in
    row["also"] (keyed by the fraction as text)."""
    _, q = bed_discharges(row["seed"])
    done = row.setdefault("also", {})
    for f in fractions:
        if f"{f:g}" not in done:
            done[f"{f:g}"] = q(f)
    return row


def replicates(row: dict, k_max: int) -> dict:
    """``row`` with pairs (defaults, reference) k = 1 .. k_max, each step times
    (1 + 2k CHAOS), in row["pairs"]."""
    case, q = bed_discharges(row["seed"])
    pairs = row.setdefault("pairs", [])
    for k in range(len(pairs) + 1, k_max + 1):
        f = 1.0 + 2 * k * CHAOS
        pairs.append([q(case.time_step.rayleigh_fraction * f), q(REFERENCE * f)])
    return row


def reference_bed(seed: int, k_max: int, row: dict | None) -> dict:
    """``--pack-reference``: the seed's case at the reference step throughout (its pipeline Q*)
    and discharges of its bed at the reference step times (1 + 2k CHAOS), k = 1 .. k_max."""
    case = seed_case(seed)
    case = peer.modified(case, time_step=dict(rayleigh_fraction=REFERENCE))
    if row is None:
        results = run_case(case)
        row = dict(seed=seed, q_pipeline=results[1].summary["q_star_kg_s"], pairs=[])
    packed, h_pack = packed_bed(case)
    t_r = case_rayleigh_time_step(case)
    for k in range(len(row["pairs"]) + 1, k_max + 1):
        row["pairs"].append(discharge_again(case, packed, h_pack,
                                            t_r * REFERENCE * (1.0 + 2 * k * CHAOS))[0])
    return row


def packing_effect(default_rows: list[dict], reference_rows: list[dict]) -> None:
    """Q* at the reference discharge step of beds packed at the reference against beds packed
    at the defaults: per bed the mean of its discharges, then the beds' mean and its error."""
    def bed_means(rows, pick):
        return np.array([np.mean(pick(r)) for r in rows])

    a = bed_means(default_rows, lambda r: [r["q_reference"]] + [p[1] for p in r.get("pairs", [])])
    b = bed_means(reference_rows, lambda r: [r["q_pipeline"]] + list(r["pairs"]))
    diff = b.mean() / a.mean() - 1.0
    se = math.sqrt(b.var(ddof=1) / b.size / a.mean() ** 2
                   + (b.mean() / a.mean()) ** 2 * a.var(ddof=1) / a.size / a.mean() ** 2)
    print(f"packing at the reference step, {b.size} beds against {a.size}, all discharged at the "
          f"reference: Q* {b.mean():.5f} against {a.mean():.5f} kg/s, {diff:+.2%} +- {se:.2%}")


def seed_list(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def table(rows: list[dict]) -> None:
    def mean_se(values):
        v = np.asarray(values, float)
        return v.mean(), v.std(ddof=1) / math.sqrt(v.size) if v.size > 1 else math.nan

    q0 = np.array([r["q_pipeline"] for r in rows])
    print(f"{len(rows)} beds; Q* at the defaults {q0.mean():.5f} kg/s, scatter per bed "
          f"{q0.std(ddof=1) / q0.mean():.1%}")
    checked = [r for r in rows if "q_again" in r]
    same = sum(r["q_again"] == r["q_pipeline"] for r in checked)
    if checked:
        print(f"discharged again at the default step: {same} of {len(checked)} give the "
              "pipeline's Q* bit for bit")
    for name, label in (("q_chaos", f"default step x (1 + {CHAOS:g})"),
                        ("q_reference", f"reference, {REFERENCE:g} t_R")):
        d = [r[name] / r["q_pipeline"] - 1.0 for r in rows if name in r]
        if not d:
            continue
        m, se = mean_se(d)
        sd = float(np.std(d, ddof=1)) if len(d) > 1 else math.nan
        print(f"{label:32s} Q* / Q*(defaults) - 1 = {m:+.2%} +- {se:.2%} (one bed: {sd:.2%})")
    # All pairs of each bed: (defaults, reference) from the pipeline's discharge and the
    # replicates; the beds' mean differences are independent.
    per_bed = []
    for r in rows:
        pairs = [(r["q_pipeline"], r["q_reference"])] + [tuple(p) for p in r.get("pairs", [])]
        per_bed.append((np.mean([b for _, b in pairs]) - np.mean([a for a, _ in pairs]),
                        len(pairs)))
    d = np.array([x for x, _ in per_bed]) / q0.mean()
    m, se = mean_se(d)
    n_pairs = sum(k for _, k in per_bed)
    print(f"{'all pairs, ' + str(n_pairs) + ' in ' + str(len(rows)) + ' beds':32s} "
          f"Q*(reference) - Q*(defaults) = {m:+.2%} +- {se:.2%} of Q*(defaults) (beds' means: "
          f"{float(np.std(d, ddof=1)):.2%})")
    for f in sorted({f for r in rows for f in r.get("also", {})}, key=float):
        with_f = [r for r in rows if f in r.get("also", {})]
        qf = np.array([r["also"][f] for r in with_f])
        q_def = np.array([r["q_pipeline"] for r in with_f])
        q_ref = np.array([r["q_reference"] for r in with_f])
        for label, d in ((f"{f} t_R against the defaults", qf - q_def),
                         (f"reference against {f} t_R", q_ref - qf),
                         ("reference against the defaults", q_ref - q_def)):
            m, se = mean_se(d / q_def.mean())
            print(f"{len(with_f)} beds, {label:32s} Q* difference {m:+.2%} +- {se:.2%} of "
                  f"Q*(defaults) (one bed: {float(np.std(d / q_def.mean(), ddof=1)):.2%})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1-8", help="e.g. 1-16 or 1,3,5")
    ap.add_argument("--out", nargs="+", default=[str(OUT_DIR / "paired.jsonl")],
                    help="runs append to the first; the table reads them all")
    ap.add_argument("--also", default="", help="more steps, in Rayleigh steps: e.g. 0.1")
    ap.add_argument("--skip-checks", action="store_true",
                    help="new seeds: no bit-for-bit or chaos-only discharge")
    ap.add_argument("--replicates", type=int, default=0, help="more pairs per bed")
    ap.add_argument("--pack-reference", action="store_true",
                    help="beds packed and discharged at the reference step (own --out)")
    ap.add_argument("--compare", help="with the default beds' --out: a --pack-reference file")
    ap.add_argument("--table-only", action="store_true")
    args = ap.parse_args()
    outs = [Path(o) for o in args.out]
    out = outs[0]
    out.parent.mkdir(parents=True, exist_ok=True)
    fractions = [float(f) for f in args.also.split(",") if f]

    def read(files=(out,)) -> dict[int, dict]:
        return {(r := json.loads(line))["seed"]: r for o in files if o.is_file()
                for line in o.read_text().splitlines()}

    if not args.table_only:
        for seed in seed_list(args.seeds):
            row = read().get(seed)
            if args.pack_reference:
                if row is not None and len(row["pairs"]) >= args.replicates:
                    continue
                row = reference_bed(seed, args.replicates, row)
            else:
                fresh = row is None
                if fresh:
                    row = one_seed(seed, checks=not args.skip_checks)
                lacking = [f for f in fractions if f"{f:g}" not in row.get("also", {})]
                if not (fresh or lacking or len(row.get("pairs", [])) < args.replicates):
                    continue
                row = also(replicates(row, args.replicates), lacking)
            # The last line of a seed wins (read), so an extended row is appended as is.
            with out.open("a") as f:
                f.write(json.dumps(row) + "\n")
            print(json.dumps(row), flush=True)
    if args.pack_reference:
        return
    rows = sorted(read(outs).values(), key=lambda r: r["seed"])
    if rows:
        table(rows)
    if args.compare:
        ref = [json.loads(line) for line in Path(args.compare).read_text().splitlines()]
        ref = list({r["seed"]: r for r in ref}.values())
        packing_effect(rows, ref)


if __name__ == "__main__":
    main()
