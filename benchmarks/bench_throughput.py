"""Particle-steps per second and cost per contact of settled beds, by shape class.

    .venv/bin/python benchmarks/bench_throughput.py [--particles 1500] [--threads 1,2]
        [--shapes sphere,sq_sphere,ellipsoid,cube,pebble] [--steps 400] [--scaling]
        [--rest-speed 1e-3] [--max-rest 0.5] [--bed-cache runs/bench_beds] [--show-settling]

A bed of N particles (d_eq = 5 mm, Table 3 material with e = 0.5) is dropped from a loose
lattice into a box of planes with a floor, collapses for ``--settle`` s and then comes to rest
at 1 g: it runs on until the particles' mean speed is below ``--rest-speed`` (checked every
0.01 s, for at most ``--max-rest`` s; 0 skips this). Without that the beds of 1500 were timed
still falling into place, with half their final contacts or fewer (cube-like: 0.57 contacts per
particle at 0.04 s, 2.49 at rest), so the near misses of a loose heap, not the contacts of a
bed, set the cost per contact. A bed at rest is kept under ``--bed-cache`` (by shape, N and the
settling options; delete it, or pass ``--bed-cache ''``, to settle anew), so that later runs,
and runs of other commits, time the same bed. Then ``--steps`` steps
are timed with the production step (``engine.step.advance``: poses, broad phase, contact
geometry, law, walls, integration). Reported per shape and thread count: µs per step,
particle-steps/s, contacts per particle, and ns per contact (step time / contacts: everything
included). "Python overhead" is the step time of an 8-particle bed of the same class, the fixed
per-step cost that does not scale with N, as a share of the N-particle step. ``sq_sphere`` is
a sphere forced through the superquadric Newton kernel (class SQ). ``--scaling`` times
beds of growing N, also at rest (cost per particle-step should stay flat).
"""

from __future__ import annotations

import argparse
import math
import pickle
import time
from pathlib import Path

import numba
import numpy as np

from polysq_cli.engine.scene import MaterialSpec, Planes, Scene
from polysq_cli.engine.step import advance, prime
from polysq_cli.kernels.constants import N_HIST, SQ
from polysq_cli.pipeline.insertion import random_quaternions
from polysq_cli.shapes import Shape

D_EQ = 0.005
# Settling defaults (module docstring); bench_step_parts --bed loads the beds they make.
SETTLE_S = 0.04
REST_SPEED = 1e-3
MAX_REST_S = 0.5
BED_CACHE = str(Path(__file__).resolve().parent.parent / "runs" / "bench_beds")
MATERIAL = MaterialSpec(density=2500.0, youngs_modulus=5e8, poisson_ratio=0.25,
                        sliding_friction=0.3, rolling_friction=0.0, tangential_damping=0.3,
                        restitution=0.5)
SHAPES = {
    "sphere": lambda: Shape.preset("sphere", d_eq=D_EQ),
    "sq_sphere": lambda: Shape.preset("sphere", d_eq=D_EQ),
    "ellipsoid": lambda: Shape.preset("ellipsoid", d_eq=D_EQ),
    "cube": lambda: Shape.preset("cube", d_eq=D_EQ),
    "pebble": lambda: Shape.preset("pebble", d_eq=D_EQ),
}


def rayleigh_step() -> float:
    nu = MATERIAL.poisson_ratio
    g = MATERIAL.youngs_modulus / (2 * (1 + nu))
    return math.pi * 0.5 * D_EQ * math.sqrt(MATERIAL.density / g) / (0.1631 * nu + 0.8766)


def bed(name: str, n: int, seed: int = 1) -> Scene:
    """N particles in random orientations on a loose cubic lattice (spacing 2.05 bounding
    radii) in a box of planes about 1.6 (N/4)^(1/3) columns wide: a bed about twice as tall as
    wide once settled."""
    shape = SHAPES[name]()
    r = shape.bounding_radius
    a = 2.05 * r
    side = max(2, int(round((n / 4.0) ** (1.0 / 3.0) * 1.6)))  # columns per side
    half = 0.5 * side * a
    planes = Planes.of([(0, 0, 0), (-half, 0, 0), (half, 0, 0), (0, -half, 0), (0, half, 0)],
                       [(0, 0, 1), (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)])
    scene = Scene.build([shape], [MATERIAL], n, dt=0.15 * rayleigh_step(), planes=planes)
    if name == "sq_sphere":
        scene.shapes.shape_class[:] = SQ
    rng = np.random.default_rng(seed)
    quats = random_quaternions(rng, n)
    for k in range(n):
        ix, iy, iz = k % side, (k // side) % side, k // side**2
        origin = (-half + a * (ix + 0.5), -half + a * (iy + 0.5), a * (iz + 0.5))
        jitter = rng.uniform(-0.02, 0.02, 3) * r
        scene.place(k, np.add(origin, jitter), quats[k])
    return scene


def settle(scene: Scene, seconds: float) -> None:
    """Let the bed fall and settle: three quarters of the time at 10 g (the lattice collapses
    3 x sooner), the rest at 1 g."""
    g = scene.gravity.copy()
    scene.gravity = 10.0 * g
    prime(scene)
    advance(scene, max(1, int(0.75 * seconds / scene.dt)))
    scene.gravity = g
    advance(scene, max(1, int(0.25 * seconds / scene.dt)))


def mean_speed(scene: Scene) -> float:
    """Mean speed of the particles, m/s."""
    return float(np.linalg.norm(scene.particles.vel, axis=1).mean())


def come_to_rest(scene: Scene, speed: float, max_seconds: float, show: bool = False) -> None:
    """Run at the scene's gravity, 0.01 s at a time, until the mean speed is below ``speed``
    or ``max_seconds`` have passed; ``show`` prints the contacts per particle and the mean
    speed after each 0.01 s."""
    block = max(1, int(0.01 / scene.dt))
    t_end = scene.time + max_seconds
    while mean_speed(scene) >= speed and scene.time < t_end:
        st = advance(scene, block)
        if show:
            print(f"  settling: t = {scene.time:.3f} s, "
                  f"{(st.contacts + st.wall_contacts) / scene.particles.n:.2f} contacts/particle, "
                  f"mean speed {mean_speed(scene):.1e} m/s", flush=True)


def fit_histories(scene: Scene) -> Scene:
    """A cached bed's contact histories fitted to this tree's N_HIST columns: a bed pickled
    before a history column was added gets it empty (the first steps fill it), so that beds
    stay shared between trees of different layouts (``bench_ab.py`` does the same)."""
    for name in ("hist", "wall_hist", "mesh_hist"):
        h = getattr(scene.contacts, name)
        if h.shape[1] != N_HIST:
            fitted = np.zeros((h.shape[0], N_HIST))
            fitted[:, :min(N_HIST, h.shape[1])] = h[:, :N_HIST]
            setattr(scene.contacts, name, fitted)
    return scene


def bed_at_rest(name: str, n: int, seconds: float, speed: float, max_rest: float,
                cache: str, show: bool = False) -> Scene:
    """``bed`` after ``settle`` and ``come_to_rest``, loaded from the cache folder when it
    holds it (saved there otherwise)."""
    path = None
    if cache:
        path = Path(cache) / f"{name}_{n}_settle{seconds:g}_rest{speed:g}_{max_rest:g}.pkl"
        if path.exists():
            with path.open("rb") as f:
                return fit_histories(pickle.load(f))
    scene = bed(name, n)
    settle(scene, seconds)
    if speed > 0.0:
        come_to_rest(scene, speed, max_rest, show)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        with tmp.open("wb") as f:
            pickle.dump(scene, f)
        tmp.replace(path)
    return scene


def time_steps(scene: Scene, steps: int) -> tuple[float, float]:
    """Seconds per step and mean contacts (particle pairs + walls) over ``steps`` steps."""
    contacts = []
    advance(scene, 5)  # warm caches after any thread-count change
    blocks = 10  # contacts sampled at the end of each block (a callback per step would time
    # the one-step-per-call path instead of the production one)
    t = time.perf_counter()
    for b in range(blocks):
        st = advance(scene, steps // blocks + (1 if b < steps % blocks else 0))
        contacts.append(st.contacts + st.wall_contacts)
    return (time.perf_counter() - t) / steps, float(np.mean(contacts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=1500)
    ap.add_argument("--shapes", default="sphere,sq_sphere,ellipsoid,cube,pebble")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--settle", type=float, default=SETTLE_S, help="s of settling before timing")
    ap.add_argument("--rest-speed", type=float, default=REST_SPEED,
                    help="m/s: settle on at 1 g until the mean speed is below this (0: no)")
    ap.add_argument("--max-rest", type=float, default=MAX_REST_S,
                    help="s: at most this much more")
    ap.add_argument("--bed-cache", default=BED_CACHE,
                    help="folder of the beds at rest ('': none)")
    ap.add_argument("--show-settling", action="store_true",
                    help="print contacts per particle and mean speed while a bed settles")
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--scaling", default="", metavar="SHAPE:N,N,...;SHAPE:...",
                    help="cost per particle-step against N, e.g. 'sphere:1000,4000,16000,64000'")
    args = ap.parse_args()
    threads = [int(t) for t in args.threads.split(",")]
    print(f"numba {numba.__version__}, threading layer via NUMBA_THREADING_LAYER="
          f"{numba.config.THREADING_LAYER}, max threads {numba.config.NUMBA_NUM_THREADS}")
    print(f"{'shape':10s} {'N':>6s} {'thr':>3s} {'us/step':>9s} {'psteps/s':>10s} "
          f"{'cont/p':>6s} {'ns/contact':>10s} {'py ovh':>7s}  bed: settled for, mean speed")
    for name in args.shapes.split(","):
        scene = bed_at_rest(name, args.particles, args.settle, args.rest_speed, args.max_rest,
                            args.bed_cache, args.show_settling)
        bed_note = f"  {scene.time:.3f} s, {mean_speed(scene):.1e} m/s"
        tiny = bed(name, 8)
        settle(tiny, 0.002)
        for th in threads:
            numba.set_num_threads(th)
            per_step, contacts = time_steps(scene, args.steps)
            fixed, _ = time_steps(tiny, args.steps)
            n = scene.particles.n
            print(f"{name:10s} {n:6d} {th:3d} {per_step * 1e6:9.0f} {n / per_step:10.3g} "
                  f"{contacts / n:6.2f} {per_step / max(contacts, 1) * 1e9:10.0f} "
                  f"{fixed / per_step:7.1%}{bed_note}", flush=True)
    for spec in filter(None, args.scaling.split(";")):
        name, counts = spec.split(":")
        numba.set_num_threads(threads[-1])
        print(f"\nscaling ({threads[-1]} threads): ns per particle-step")
        for n in map(int, counts.split(",")):
            scene = bed_at_rest(name, n, args.settle, args.rest_speed, args.max_rest,
                                args.bed_cache, args.show_settling)
            per_step, contacts = time_steps(scene, max(20, args.steps * 1000 // n))
            print(f"{name:10s} {n:6d} {per_step / n * 1e9:10.0f} ns  "
                  f"({contacts / n:.2f} contacts/particle; bed settled for {scene.time:.3f} s, "
                  f"mean speed {mean_speed(scene):.1e} m/s)", flush=True)


if __name__ == "__main__":
    main()
