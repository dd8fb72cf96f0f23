"""Run time against error for the hemisphere-plane impact (paper Fig. 8).

    .venv/bin/python benchmarks/bench_impact.py

Error: the largest deviation over phi0 = 0, 30, 60, 90 deg of (r0 w+/v-, v+/v-) from a
converged reference run (dt = 1.25e-7 s, Newton tolerance 1e-13) of the same model, and, beside
it, from the analytic Eqs. 27-28. Time: wall-clock seconds for the four impacts.
"""

import time

import numpy as np

from polysq_cli.verify import impact

ANGLES = [0.0, 30.0, 60.0, 90.0]


def run(dt, tol):
    t = time.perf_counter()
    rows = [impact.simulate(phi, "restitution", dt, newton_tol=tol) for phi in ANGLES]
    return time.perf_counter() - t, np.array([[r.r0w_over_v, r.vplus_over_v] for r in rows])


def main():
    run(1e-6, 1e-12)  # JIT warm-up
    _, ref = run(1.25e-7, 1e-13)
    analytic = np.array([impact.analytic(phi) for phi in ANGLES])
    print(f"{'dt [s]':>9s} {'steps/contact':>13s} {'tol':>7s} {'time [s]':>9s} "
          f"{'err vs converged':>17s} {'err vs Eqs. 27-28':>18s}")
    for dt in (8e-6, 4e-6, 2e-6, 1e-6, 5e-7, 2.5e-7):
        for tol in (1e-6, 1e-9, 1e-12):
            secs, got = run(dt, tol)
            print(f"{dt:9.2e} {1.6e-4 / dt:13.0f} {tol:7.0e} {secs:9.3f} "
                  f"{np.abs(got - ref).max():17.2e} {np.abs(got - analytic).max():18.4f}")


if __name__ == "__main__":
    main()
