"""Two source trees timed on the same bed, in alternating processes: µs per step of each.

    .venv/bin/python benchmarks/bench_ab.py OLD_TREE NEW_TREE [--bed sphere] [--rounds 4]
        [--steps 100] [--blocks 8] [--threads 1]

A tree is a checkout of polysq (``git worktree add /tmp/old <commit>``). ``--bed`` is a shape
of ``bench_throughput`` (its 1500-particle bed at rest, from its cache under runs/bench_beds,
made there first by this tree if missing), ``hopper`` (the 6000-sphere hopper of
``bench_step_parts`` after 1000 discharge steps, cached there too; try ``--threads 2``) or
the path of a pickled scene. Each round runs one process per tree, in turn, with
``PYTHONPATH`` and the working directory set to the tree (so each uses its own kernels and
numba cache); a process loads the scene, runs 20 steps, then times ``--blocks`` blocks of
``--steps`` steps and reports its fastest block. The table gives every process's figure and
the minimum per tree, and the ratio of the minima.

Why processes and minima: on the shared 2-core machine of the twelfth session the same bed ran
at 343 µs/step in one process and 553 in the next (the same code, the same array offsets), while
blocks within one process agree to a few per cent. Only the fastest processes of many compare.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

CHILD = r"""
import pickle, sys, time
import numpy as np
from polysq_cli.engine.forces import advance
from polysq_cli.kernels.constants import N_HIST
with open(sys.argv[1], "rb") as f:
    scene = pickle.load(f)
# A bed pickled by a tree of another history layout: its columns fitted to this tree's
# (new columns empty: no warm-start gauge; the 20 steps below fill them). bench_throughput's
# fit_histories, written out here: the child runs the other tree, whose copy may lack it.
for name in ("hist", "wall_hist", "mesh_hist"):
    h = getattr(scene.contacts, name)
    if h.shape[1] != N_HIST:
        fitted = np.zeros((h.shape[0], N_HIST))
        fitted[:, :min(N_HIST, h.shape[1])] = h[:, :N_HIST]
        setattr(scene.contacts, name, fitted)
steps, blocks = int(sys.argv[2]), int(sys.argv[3])
advance(scene, 20)
best = float("inf")
for _ in range(blocks):
    t = time.perf_counter()
    advance(scene, steps)
    best = min(best, time.perf_counter() - t)
print(best / steps * 1e6)
"""

HOPPER_STEPS = 1000


def bed_file(bed: str) -> Path:
    """The pickled scene of ``bed``: a path as given, ``hopper`` (the 6000-sphere hopper of
    ``bench_step_parts`` after HOPPER_STEPS discharge steps, pickled under runs/bench_beds the
    first time), or bench_throughput's bed of that shape."""
    if Path(bed).is_file():
        return Path(bed)
    sys.path.insert(0, str(HERE))
    import bench_throughput as bt

    if bed == "hopper":
        path = Path(bt.BED_CACHE) / f"hopper_discharge{HOPPER_STEPS}.pkl"
        if not path.is_file():
            import pickle

            import bench_step_parts as bsp

            scene = bsp.discharging_hopper(HOPPER_STEPS)
            scene.scratch = {}
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp")
            with open(tmp, "wb") as f:
                pickle.dump(scene, f)
            tmp.replace(path)
        return path
    bt.bed_at_rest(bed, 1500, bt.SETTLE_S, bt.REST_SPEED, bt.MAX_REST_S, bt.BED_CACHE)
    return (Path(bt.BED_CACHE) / f"{bed}_1500_settle{bt.SETTLE_S:g}_rest{bt.REST_SPEED:g}_"
            f"{bt.MAX_REST_S:g}.pkl")


def one(tree: Path, bed: Path, steps: int, blocks: int, threads: int) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_NUM_THREADS=str(threads))
    out = subprocess.run([sys.executable, "-c", CHILD, str(bed), str(steps), str(blocks)],
                         cwd=tree, env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.split()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("trees", nargs=2, type=Path)
    ap.add_argument("--bed", default="sphere")
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--blocks", type=int, default=8)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    bed = bed_file(a.bed).resolve()
    times: dict[Path, list[float]] = {t: [] for t in a.trees}
    for _ in range(a.rounds):
        for tree in a.trees:
            times[tree].append(one(tree.resolve(), bed, a.steps, a.blocks, a.threads))
    print(f"bed {bed.name}, {a.threads} thread(s), fastest of {a.blocks} blocks of {a.steps} "
          "steps per process")
    for tree, ts in times.items():
        print(f"{str(tree):40s} " + " ".join(f"{t:8.1f}" for t in ts) + f"   min {min(ts):8.1f}")
    old, new = (min(times[t]) for t in a.trees)
    print(f"min {a.trees[0]} / min {a.trees[1]}: {old / new:.3f}")


if __name__ == "__main__":
    main()
