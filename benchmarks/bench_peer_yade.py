"""polysq against Yade 2023.02a level-set DEM on a settled bed of cube-like superquadrics (issue 7).

    .venv/bin/python benchmarks/bench_peer_yade.py [--particles 300] [--steps 200] [--settle 0.06]
        [--law mindlin|linear] [--nodes 600] [--prec 20] [--skip-polysq | --skip-yade]

Both codes get the same bed: polysq's bench_throughput.bed("cube", N) (n1 = n2 = 6, d_eq = 5 mm,
density 2500, E = 5e8, nu = 0.25, mu = 0.3, e = 0.5, dt = 0.15 Rayleigh step, box of planes), whose
lattice positions and orientations are handed to Yade (peers/yade/bed.py) as JSON. Each code
settles the bed its own way for --settle s (3/4 at 10 g, then 1 g), then --steps steps are timed
on one thread (polysq: numba.set_num_threads(1); Yade: -j1). Printed: code, particles, steps, wall
s, particle-steps/s, contacts per particle (pairs + walls), and the ratio polysq / Yade.
See peers/yade/README.md for what matches and what differs. Timings are figures, not tests.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402

import bench_throughput as bt  # noqa: E402
from polysq_cli.pipeline.insertion import random_quaternions  # noqa: E402


def lattice(name: str, n: int, seed: int = 1):
    """The lattice of bench_throughput.bed (same rng sequence): positions, quaternions (w,x,y,z),
    half-width of the box."""
    shape = bt.SHAPES[name]()
    r = shape.bounding_radius
    a = 2.05 * r
    side = max(2, int(round((n / 4.0) ** (1.0 / 3.0) * 1.6)))
    half = 0.5 * side * a
    rng = np.random.default_rng(seed)
    quats = random_quaternions(rng, n)
    pos = []
    for k in range(n):
        ix, iy, iz = k % side, (k // side) % side, k // side**2
        origin = (-half + a * (ix + 0.5), -half + a * (iy + 0.5), a * (iz + 0.5))
        pos.append(np.add(origin, rng.uniform(-0.02, 0.02, 3) * r).tolist())
    return shape, pos, quats.tolist(), half


def run_polysq(n: int, steps: int, settle: float) -> dict:
    import numba

    numba.set_num_threads(1)
    scene = bt.bed("cube", n)
    t0 = time.perf_counter()
    bt.settle(scene, settle)
    t_settle = time.perf_counter() - t0
    per_step, contacts = bt.time_steps(scene, steps)
    return dict(n=scene.particles.n, steps=steps, wall=per_step * steps, contacts=contacts,
                settle_s=t_settle, dt=scene.dt)


def run_yade(n: int, steps: int, settle: float, law: str, nodes: int, prec: float) -> dict:
    shape, pos, quats, half = lattice("cube", n)
    ext = [float(x) for x in shape.semi_axes[::2]]  # rx+, ry+, rz+ (symmetric shape)
    m = bt.MATERIAL
    params = dict(
        extents=ext,
        # Yade: (|x/rx|^(2/ee) + |y/ry|^(2/ee))^(ee/en) + |z/rz|^(2/en) = 1; polysq:
        # (|x/a|^n2 + |y/b|^n2)^(n1/n2) + |z/c|^n1 = 1  =>  ee = 2/n2, en = 2/n1
        epsilons=[2.0 / shape.n2, 2.0 / shape.n1],
        spacing=2.0 * min(ext) / prec, nSurfNodes=nodes,
        material=dict(E=m.youngs_modulus, nu=m.poisson_ratio, density=m.density,
                      mu=m.sliding_friction, e=m.restitution),
        dt=0.15 * bt.rayleigh_step(), law=law, settle=settle, steps=steps,
        half_width=half, positions=pos, quats=quats,
    )
    with tempfile.TemporaryDirectory() as tmp:
        pin, pout = Path(tmp) / "params.json", Path(tmp) / "result.json"
        pin.write_text(json.dumps(params))
        t0 = time.perf_counter()
        proc = subprocess.run(["yade", "-n", "-j1", "-x", str(HERE / "peers" / "yade" / "bed.py"),
                               str(pin), str(pout)], capture_output=True, text=True, cwd=tmp)
        if proc.returncode != 0 or not pout.exists():
            sys.stderr.write(proc.stdout[-3000:] + proc.stderr[-3000:])
            raise SystemExit(f"yade failed (rc {proc.returncode})")
        res = json.loads(pout.read_text())
        res["total_s"] = time.perf_counter() - t0
        res["dt"] = params["dt"]
        res["epsilons"], res["extents"] = params["epsilons"], ext
        return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=300)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--settle", type=float, default=0.06, help="s of settling before timing")
    ap.add_argument("--law", choices=["mindlin", "linear"], default="mindlin")
    ap.add_argument("--nodes", type=int, default=600, help="Yade boundary nodes per particle")
    ap.add_argument("--prec", type=float, default=20.0,
                    help="Yade level-set grid points across the smallest width")
    ap.add_argument("--skip-polysq", action="store_true")
    ap.add_argument("--skip-yade", action="store_true")
    args = ap.parse_args()
    rows = {}
    if not args.skip_polysq:
        rows["polysq"] = run_polysq(args.particles, args.steps, args.settle)
    if not args.skip_yade:
        rows["yade-LS"] = run_yade(args.particles, args.steps, args.settle, args.law,
                                   args.nodes, args.prec)
        y = rows["yade-LS"]
        print(f"yade: extents {y['extents']}, epsilons {y['epsilons']}, grid {y['grid_points']}, "
              f"{y['n_surf_nodes']} nodes, volume {y['volume']:.4g} m3 (d_eq "
              f"{(6 * y['volume'] / math.pi) ** (1 / 3) * 1e3:.3f} mm), build {y['build_s']:.1f} s, "
              f"settle {y['settle_s']:.1f} s, z_max {y['z_max'] * 1e3:.1f} mm, max overlap "
              f"{y['max_penetration'] * 1e6:.1f} um, sample {y.get('sample_contact')}")
    if "polysq" in rows:
        print(f"polysq: settle {rows['polysq']['settle_s']:.1f} s")
    print(f"dt = {0.15 * bt.rayleigh_step():.3e} s, law = {args.law}, 1 thread each")
    print(f"{'code':8s} {'N':>5s} {'steps':>6s} {'wall s':>8s} {'psteps/s':>10s} {'cont/p':>7s}")
    for code, r in rows.items():
        r["psteps"] = r["n"] * r["steps"] / r["wall"]
        print(f"{code:8s} {r['n']:5d} {r['steps']:6d} {r['wall']:8.2f} {r['psteps']:10.3g} "
              f"{r['contacts'] / r['n']:7.2f}")
    if len(rows) == 2:
        print(f"ratio polysq / Yade (particle-steps/s): "
              f"{rows['polysq']['psteps'] / rows['yade-LS']['psteps']:.1f}")


if __name__ == "__main__":
    main()
