"""Cost of the instability guard (issue 8: < 3 % of the step time).

    .venv/bin/python benchmarks/bench_guard.py [--particles 1500] [--shapes sphere,pebble]

A settled bed (benchmarks/bench_throughput.py) is advanced in blocks of steps from copies of the
same state, with and without the guard as the stage loop runs it: the steps between two scans in
one kernel call that stops after a step whose overlap exceeds the guard's limit, then
``after_step`` and, every ``check_interval``, ``check`` (default Guard settings; the walls are
the bed's planes). Both variants split the steps into the same calls. Reported: the best block
time per step of each and the guard's share from them; "paired", the median over the blocks of
(on / off - 1), each block's two variants doing the same work in alternating order; "guard
itself", the time spent in the guard's own calls (after_step and check) over the mean step
time without it, the cost measured directly, free of the block-to-block noise. One thread.
"""

from __future__ import annotations

import argparse
import copy
import math
import time

import numba
import numpy as np

from bench_throughput import bed, rayleigh_step, settle
from polysq_cli.config.schema import Guard
from polysq_cli.engine.step import advance
from polysq_cli.pipeline.guard import StateGuard


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=1500)
    ap.add_argument("--shapes", default="sphere,pebble")
    ap.add_argument("--block", type=int, default=200, help="steps per timed block")
    ap.add_argument("--blocks", type=int, default=6, help="blocks per variant (alternating)")
    args = ap.parse_args()
    numba.set_num_threads(1)
    print(f"{'shape':8s} {'N':>6s} {'us/step off':>12s} {'us/step on':>11s} {'guard share':>11s} "
          f"{'paired':>8s} {'guard itself':>12s}")
    for name in args.shapes.split(","):
        scene = bed(name, args.particles)
        settle(scene, 0.04)
        guard = StateGuard.for_stage(Guard(), scene, "bench", rayleigh_step())
        in_guard = [0.0]

        def stage_loop(sc, steps, with_guard):
            """The stage loop's calls: up to the next scan, then the guard's tests."""
            end = sc.step + steps
            while sc.step < end:
                k = min(end, (sc.step // guard.period + 1) * guard.period) - sc.step
                st = advance(sc, k, stop_overlap=guard.max_overlap_ratio if with_guard
                             else math.inf)
                if with_guard:
                    t = time.perf_counter()
                    guard.after_step(sc, st)
                    if sc.step % guard.period == 0:
                        guard.check(sc)
                    in_guard[0] += time.perf_counter() - t

        stage_loop(scene, 5, True)  # compile and warm
        times = {"off": [], "on": []}
        in_guard[0] = 0.0
        for b in range(args.blocks):
            # Both variants start from copies of one state, so they do the same work
            # (neighbour rebuilds included) and differ only by the guard; which runs first
            # alternates.
            start = copy.deepcopy(scene)
            for key in (("off", "on") if b % 2 == 0 else ("on", "off")):
                run = copy.deepcopy(start)
                t = time.perf_counter()
                stage_loop(run, args.block, key == "on")
                times[key].append((time.perf_counter() - t) / args.block)
            advance(scene, args.block)
        off, on = min(times["off"]), min(times["on"])
        paired = float(np.median(np.array(times["on"]) / np.array(times["off"]))) - 1.0
        itself = in_guard[0] / (args.blocks * args.block) / float(np.mean(times["off"]))
        print(f"{name:8s} {scene.particles.n:6d} {off * 1e6:12.1f} {on * 1e6:11.1f} "
              f"{(on - off) / off:11.1%} {paired:8.1%} {itself:12.2%}", flush=True)


if __name__ == "__main__":
    main()
