# Work-precision study of Q* for a reduced pebble hopper (issue 7): run time against the error of
# the mean flow rate. The grid runs the default time step (0.15 Rayleigh steps) and the reference
# (0.05) over 32 insertion seeds each; the Newton tolerance, the neighbour skin and a coarser
# step (0.3) are each varied alone from the defaults over seeds 1-4. Q* of one bed scatters by
# about 8 %, so settings are compared by their means and standard errors.
#   .venv/bin/python benchmarks/bench_qstar_precision.py      # runs this sweep, prints the table
# SI units; angles in degrees.
name: work-precision-hopper
base: ../configs/quickstart.yaml
set:
  species.0.count: 150
grid:
  time_step.rayleigh_fraction: [0.15, 0.05]
  seed: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25,
         26, 27, 28, 29, 30, 31, 32]
cases:
  - {name: wp-dt030-s1, set: {seed: 1, time_step: {rayleigh_fraction: 0.3}}}
  - {name: wp-dt030-s2, set: {seed: 2, time_step: {rayleigh_fraction: 0.3}}}
  - {name: wp-dt030-s3, set: {seed: 3, time_step: {rayleigh_fraction: 0.3}}}
  - {name: wp-dt030-s4, set: {seed: 4, time_step: {rayleigh_fraction: 0.3}}}
  - {name: wp-tol1e-6-s1, set: {seed: 1, solver.newton_tolerance: 1.0e-6}}
  - {name: wp-tol1e-6-s2, set: {seed: 2, solver.newton_tolerance: 1.0e-6}}
  - {name: wp-tol1e-6-s3, set: {seed: 3, solver.newton_tolerance: 1.0e-6}}
  - {name: wp-tol1e-6-s4, set: {seed: 4, solver.newton_tolerance: 1.0e-6}}
  - {name: wp-skin03-s1, set: {seed: 1, solver.skin: 0.3}}
  - {name: wp-skin03-s2, set: {seed: 2, solver.skin: 0.3}}
  - {name: wp-skin03-s3, set: {seed: 3, solver.skin: 0.3}}
  - {name: wp-skin03-s4, set: {seed: 4, solver.skin: 0.3}}
output: {directory: runs/benchmarks}
