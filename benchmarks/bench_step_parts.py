"""Where one step goes: each kernel of a force evaluation timed alone, for a sphere hopper or
a settled bed.

    .venv/bin/python benchmarks/bench_step_parts.py [--threads 1,2] [--discharge 1000]
        [--reps 200] [--steps 300] [--case sphere_theta30_full.yaml] [--bed SHAPE]
        [--particles 1500]

The bed of ``bench_peer_liggghts`` (``--case``: a case of ``benchmarks/peers/liggghts``, by
default ``sphere_theta30_full.yaml``, packed once and cached under ``runs/peer_liggghts``)
discharges for ``--discharge`` steps; or, with ``--bed`` (sphere, sq_sphere, ellipsoid, cube,
pebble), the bed at rest of ``--particles`` (default 1500) of ``bench_throughput`` (its default
options, from its cache). Then each kernel the stepper calls in a step (``kernels.stepper``)
runs ``--reps`` times on that frozen state, and ``--steps`` real steps are timed with
``engine.forces.advance`` (the fastest of three blocks). "geometric pose" is the step's pose
choice (``stepper.poses``: the origins alone in a scene of spheres, else origins and frames).
"mesh compaction" is the part of "mesh geometry" that lists its contacts (``geom_mesh``'s
serial copy of the filled slots); "pair law" is the law and sums alone (``pair_rows`` after
the geometry; where every pair is a sphere pair, with the sphere geometry, as in the step):
the pairs' geometry is the difference. The state is restored after every kernel that changes
it; "pairs" and "pair law" run once per repetition (median), each from the pair history of one
step before, as a real step sees it. The sum of the kernels can differ from the real step: the
real step also rebuilds the neighbour lists now and then, returns to Python between calls, and
its kernels evict each other's data from the caches, which a kernel repeated on one state does
not see.

Timings scatter between processes on a shared machine (up to 1.7 x here): run it more than
once and compare the minima of runs made the same way.
"""

from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

import numba
import numpy as np

import polysq_cli  # noqa: F401  (before numba.set_num_threads: it picks the OpenMP layer)
from polysq_cli.engine import forces
from polysq_cli.kernels import stepper
from polysq_cli.kernels.broadphase import needs_rebuild
from polysq_cli.kernels.geom_mesh import mesh_compact
from polysq_cli.kernels.pair_rows import pair_rows

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import bench_peer_liggghts as peer  # noqa: E402


@numba.njit
def _first(reps, dt, part, g):
    pos, vel, quat, angmom, ft, tt, omega, mass, inertia = part[:9]
    for _ in range(reps):
        stepper.integrate_first_half(dt, pos, vel, quat, angmom, ft, tt, mass, inertia, part[12],
                                     g)


@numba.njit
def _second(reps, dt, part, g):
    for _ in range(reps):
        stepper.integrate_second_half(dt, part[1], part[3], part[4], part[5], part[7], part[12],
                                      g)


@numba.njit
def _omega(reps, part):
    for _ in range(reps):
        stepper.angular_velocity(part[2], part[3], part[8], part[6], part[13])


@numba.njit
def _pose(reps, part, shp, pose, pairs):
    for _ in range(reps):
        stepper.poses(part, shp, pose, pairs)


@numba.njit
def _pose_path(reps, part, shp, pose, pairs):
    for _ in range(reps):
        stepper.pose_path(pose[0], pose[1], part[11], shp[3], pairs[6], pairs[7], pairs[8])


@numba.njit
def _rebuild_test(reps, pose, build, active, skin):
    s = 0
    for _ in range(reps):
        s += needs_rebuild(pose[0], build[0], active, build[1], skin)
    return s


@numba.njit
def _mesh_geometry(reps, part, shp, pose, mesh, mbuf, tol, max_iter):
    k = 0
    for _ in range(reps):
        k = stepper._mesh_geometry(part, shp, pose, mesh, mbuf, tol, max_iter)[0]
    return k


@numba.njit
def _mesh_compact(reps, mesh, mbuf):
    triangles, triangle_edges, cand_start, cand_tri = mesh[1], mesh[6], mesh[17], mesh[18]
    slot, outputs = mbuf[1], mbuf[3:10]  # geom_mesh's scratch and its seven outputs
    for _ in range(reps):
        mesh_compact(cand_start, cand_tri, triangles, triangle_edges, slot, *outputs)


@numba.njit
def _pairs(reps, part, shp, pose, pairs, pscr, params, tol, max_iter, dt, stats, fstats):
    for _ in range(reps):
        stepper._pairs(part, shp, pose, pairs, pscr, params, tol, max_iter, dt, stats, fstats)


@numba.njit
def _pair_law(reps, part, shp, pose, pairs, pscr, params, dt):
    pos, vel, quat, angmom, ft, tt, omega, mass, inertia, r_eq, material_id, shape_id = part[:12]
    touch, overlap, normal, point, status, iters, sf, st, ps, lb = pscr
    fused = pairs[4][1] == pairs[4][4]
    for _ in range(reps):
        pair_rows(fused, pairs[5], pairs[0], pairs[1], pose[0], shape_id, shp[1], touch, overlap,
                  normal, point, iters, pos, vel, omega, mass, part[13], r_eq, material_id,
                  params, pairs[9][0], pairs[2], dt, ft, tt, sf, st, ps, lb)


@numba.njit
def _mesh_law(reps, part, mesh, mbuf, counts, k, params, dt, stats, fstats, blk):
    for _ in range(reps):
        stepper._mesh(part, mesh, mbuf, counts, k, params, dt, stats, fstats, blk)


@numba.njit
def _plane_geometry(reps, part, shp, pose, planes, pbuf):
    k = 0
    for _ in range(reps):
        k = stepper._plane_geometry(part, shp, pose, planes, pbuf)
    return k


@numba.njit
def _plane_law(reps, part, planes, pbuf, counts, k, params, dt, stats, fstats, blk):
    for _ in range(reps):
        stepper._planes(part, planes, pbuf, counts, k, params, dt, stats, fstats, blk)


def discharging_hopper(steps: int, case_file: Path = peer.FULL_THROUGHPUT):
    """The packed bed of ``case_file`` with the gate open, after ``steps`` discharge steps."""
    case = peer.with_output(peer.load(case_file), peer.ROOT / "runs" / "peer_liggghts")
    scene = peer.packed_scene(case)
    scene.walls.set_active("gate", False)
    forces.advance(scene, steps)
    return scene


def settled_bed(shape: str, n: int = 1500):
    """The bed of ``n`` particles at rest of ``bench_throughput`` (its default options)."""
    import bench_throughput as bt
    return bt.bed_at_rest(shape, n, bt.SETTLE_S, bt.REST_SPEED, bt.MAX_REST_S, bt.BED_CACHE)


def parts(scene, reps: int, steps: int) -> list[tuple[str, float]]:
    """(kernel, µs per call) of one force evaluation, then the real step."""
    c = scene.contacts
    before = (c.pair_i.copy(), c.pair_j.copy(), c.hist.copy())
    run = forces._Run(scene)
    run.call(1, np.inf)
    run = forces._Run(scene)
    part, shp, pose = run.part, run.shp, run.pose
    changed = part[:4] + (run.pairs[2], run.pbuf[0], run.pbuf[1], run.pbuf[2]) + \
        tuple(run.pairs[6:9])
    saved = [a.copy() for a in changed]
    # The pair history as it was before that step (same pair list: no rebuild in it), so
    # that the pairs' warm starts and springs are one step old, as in a real step. The
    # history after the step holds the solutions at this very pose, from which a Newton
    # solve converges with no iteration at all (a pebble bed's pairs then timed 25 % fast).
    if np.array_equal(before[0], c.pair_i) and np.array_equal(before[1], c.pair_j):
        saved[4] = before[2]
    counts_saved = run.counts.copy()

    def restore():
        for a, b in zip(changed, saved):
            a[:] = b
        run.counts[:] = counts_saved

    stats = np.zeros(stepper.N_STATS, np.int64)
    fstats = np.zeros(stepper.N_FSTATS)
    g = tuple(float(x) for x in scene.gravity)
    dt, tol, mi = scene.dt, scene.newton_tol, scene.newton_max_iter
    k_mesh = _mesh_geometry(1, part, shp, pose, run.mesh, run.mbuf, tol, mi)
    k_planes = _plane_geometry(1, part, shp, pose, run.planes, run.pbuf)
    counts = run.counts.copy()
    kernels = [
        ("first half step", lambda r: _first(r, dt, part, g)),
        ("angular velocity", lambda r: _omega(r, part)),
        ("geometric pose", lambda r: _pose(r, part, shp, pose, run.pairs)),
        ("pose path", lambda r: _pose_path(r, part, shp, pose, run.pairs)),
        ("rebuild test", lambda r: _rebuild_test(r, pose, run.build, part[12], scene.skin)),
        ("mesh geometry", lambda r: _mesh_geometry(r, part, shp, pose, run.mesh, run.mbuf, tol,
                                                   mi)),
        ("mesh compaction", lambda r: _mesh_compact(r, run.mesh, run.mbuf)),
        ("pairs", lambda r: _pairs(r, part, shp, pose, run.pairs, run.pscr, scene.pair_params,
                                   tol, mi, dt, stats, fstats)),
        ("pair law", lambda r: _pair_law(r, part, shp, pose, run.pairs, run.pscr,
                                         scene.pair_params, dt)),
        ("mesh law and sums", lambda r: _mesh_law(r, part, run.mesh, run.mbuf, counts, k_mesh,
                                                  scene.pair_params, dt, stats, fstats,
                                                  run.pscr[-1])),
        ("plane geometry", lambda r: _plane_geometry(r, part, shp, pose, run.planes, run.pbuf)),
        ("plane law and sums", lambda r: _plane_law(r, part, run.planes, run.pbuf, run.counts,
                                                    k_planes, scene.pair_params, dt, stats,
                                                    fstats, run.pscr[-1])),
        ("second half step", lambda r: _second(r, dt, part, g)),
    ]
    if not run.pairs[6].shape[0]:
        kernels = [kv for kv in kernels if kv[0] != "pose path"]
    if not run.has_mesh:
        kernels = [kv for kv in kernels if not kv[0].startswith("mesh")]
    if not run.planes[0].shape[0]:
        kernels = [kv for kv in kernels if not kv[0].startswith("plane")]
    out = []
    for name, f in kernels:
        f(1)
        restore()
        if name in ("pairs", "pair law"):
            # Each call from the one-step-old history (restored between calls, untimed).
            best = []
            for _ in range(reps):
                t = time.perf_counter()
                f(1)
                best.append(time.perf_counter() - t)
                restore()
            out.append((name, float(np.median(best)) * 1e6))
            continue
        t = time.perf_counter()
        f(reps)
        out.append((name, (time.perf_counter() - t) / reps * 1e6))
        restore()
    out.append(("sum of the kernels",
                sum(v for k, v in out if k not in ("pair law", "mesh compaction"))))
    real = copy.deepcopy(scene)
    forces.advance(real, 20)
    # The fastest of three blocks: a process loads the neighbour-list kernels from numba's
    # cache at its first rebuild (about 35 ms), which a bed at rest may meet only now.
    block = max(1, steps // 3)
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        forces.advance(real, block)
        best = min(best, (time.perf_counter() - t) / block)
    out.append(("real step (advance)", best * 1e6))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--discharge", type=int, default=1000, help="discharge steps before timing")
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--steps", type=int, default=300, help="real steps timed")
    ap.add_argument("--case", default=peer.FULL_THROUGHPUT.name,
                    help="case file in benchmarks/peers/liggghts")
    ap.add_argument("--bed", default="", help="a settled bed of bench_throughput instead")
    ap.add_argument("--particles", type=int, default=1500, help="particles of the --bed")
    a = ap.parse_args()
    threads = [int(t) for t in a.threads.split(",")]
    if a.bed:
        scene = settled_bed(a.bed, a.particles)
        print(f"{a.bed} bed of {scene.particles.n} at rest: "
              f"{scene.contacts.pair_i.size} pair rows")
    else:
        scene = discharging_hopper(a.discharge, peer.PEER / a.case)
        print(f"{a.case}, hopper after {a.discharge} discharge steps: "
              f"{int(scene.particles.active.sum())} active, {scene.contacts.pair_i.size} pair "
              "rows")
    table = {}
    for t in threads:
        numba.set_num_threads(t)
        table[t] = parts(scene, a.reps, a.steps)
    print(f"{'kernel':22s}" + "".join(f"  {t} thr us" for t in threads))
    for row, (name, _) in enumerate(table[threads[0]]):
        print(f"{name:22s}" + "".join(f"  {table[t][row][1]:8.1f}" for t in threads))


if __name__ == "__main__":
    main()
