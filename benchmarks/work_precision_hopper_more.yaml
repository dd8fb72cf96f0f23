# Second batch of the Q* work-precision study (issue 7): the default time step (0.15 Rayleigh
# steps) and the reference (0.05) over 32 further insertion seeds (33-64), to halve the error of
# their mean deviation (work_precision_hopper.yaml holds the first 32 and the other settings).
#   .venv/bin/python benchmarks/bench_qstar_precision.py --sweep benchmarks/work_precision_hopper_more.yaml
# SI units; angles in degrees.
name: work-precision-hopper-more
base: ../configs/quickstart.yaml
set:
  species.0.count: 150
grid:
  time_step.rayleigh_fraction: [0.15, 0.05]
  seed: [33, 34, 35, 36, 37, 38, 39, 40, 41, 42, 43, 44, 45, 46, 47, 48, 49, 50, 51, 52, 53, 54,
         55, 56, 57, 58, 59, 60, 61, 62, 63, 64]
