"""One sphere hitting a plane wall, in polysq and in LIGGGHTS, with the peer contact law.

    .venv/bin/python benchmarks/peers/liggghts/impact_check.py [CASE.yaml] [--dt-fraction F]

A check of the parameter mapping of README.md, separate from the benchmark: the material of
CASE (default sphere_theta30_quick.yaml), impact speed 1 m/s normal to the wall, tangential
speed 0, 1 and 3 m/s, no gravity, time step F (default 0.01) times the case's, so that the
integrators do not matter. Prints the rebound normal speed (the restitution e), the tangential
speed and the contact-point spin r w of polysq and of LIGGGHTS (impact.lmp), all over the
impact speed. Normal impacts agree to the time-step error (both clip the normal force at zero);
oblique ones show the different tangential laws (README.md, "What differs").
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent))

from bench_peer_liggghts import liggghts_command, load, peer_model  # noqa: E402

SPEEDS = (0.0, 1.0, 3.0)


def polysq_impact(mat, r, dt, vt, vn=1.0):
    from polysq_cli.engine.scene import MaterialSpec, Planes, Scene
    from polysq_cli.engine.step import advance, prime
    from polysq_cli.shapes import Shape

    spec = MaterialSpec(density=mat.density, youngs_modulus=mat.youngs_modulus,
                        poisson_ratio=mat.poisson_ratio, sliding_friction=mat.sliding_friction,
                        rolling_friction=0.0, tangential_damping=mat.tangential_damping,
                        restitution=mat.restitution, normal_damping=mat.normal_damping)
    sc = Scene.build([Shape.preset("sphere", d_eq=2 * r)], [spec], 1, dt=dt, gravity=(0, 0, 0),
                     planes=Planes.of([[0, 0, 0]], [[0, 0, 1]]))
    sc.place(0, (0, 0, r * (1 + 1e-6)), (1, 0, 0, 0), vel=(vt, 0, -vn))
    prime(sc)
    p = sc.particles
    while not (p.pos[0, 2] > r * (1 + 1e-3) and p.vel[0, 2] > 0):
        advance(sc, 50)
    return p.vel[0, 2] / vn, p.vel[0, 0] / vn, r * p.omega[0, 1] / vn


def liggghts_impact(mat, e, r, dt, vt, vn=1.0):
    steps = int(round(6 * r / vn / dt))  # contact and a little flight
    args = dict(youngs=mat.youngs_modulus, poisson=mat.poisson_ratio, restitution=e,
                friction=mat.sliding_friction, dt=dt, skin=0.1 * r, z0=r * (1 + 1e-6),
                diameter=2 * r, density=mat.density, vt=vt, vn=-vn, steps=steps)
    cmd = liggghts_command(1) + ["-in", str(HERE / "impact.lmp"), "-log", "none", "-nocite"]
    for k, v in args.items():
        cmd += ["-var", k, repr(v) if isinstance(v, float) else str(v)]
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True).stdout
    m = re.search(r"^RESULT (\S+) (\S+) (\S+)$", out, re.M)
    if m is None:
        raise SystemExit("LIGGGHTS impact failed:\n" + out[-2000:])
    vz, vx, wy = (float(x) for x in m.groups())
    return vz / vn, vx / vn, r * wy / vn


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("case", nargs="?", default=str(HERE / "sphere_theta30_quick.yaml"))
    ap.add_argument("--dt-fraction", type=float, default=0.01)
    a = ap.parse_args()
    from polysq_cli.config import derive

    case = load(a.case)
    (mat,) = case.materials.values()
    model = peer_model(case)
    r = 0.5 * case.species[0].d_eq
    dt = a.dt_fraction * derive.resolved_time_step(case)
    print(f"C_n = {model['c_n']:.4g}, C_t = {model['c_t']:.4g}, LIGGGHTS e = "
          f"{model['restitution']:.6f}; exact 1-D e with the force clipped at zero: "
          f"{model['e_clipped']:.5f}; dt = {dt:.3g} s")
    print(f"{'vt/vn':>5s} | {'polysq e':>9s} {'vx/vn':>7s} {'r w/vn':>7s} | "
          f"{'LIGGGHTS e':>10s} {'vx/vn':>7s} {'r w/vn':>7s}")
    for vt in SPEEDS:
        a_ = polysq_impact(mat, r, dt, vt)
        b_ = liggghts_impact(mat, model["restitution"], r, dt, vt)
        print(f"{vt:5.1f} | {a_[0]:9.5f} {a_[1]:7.4f} {a_[2]:7.4f} | {b_[0]:10.5f} {b_[1]:7.4f} "
              f"{b_[2]:7.4f}")


if __name__ == "__main__":
    main()
