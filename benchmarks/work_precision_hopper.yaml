# Work-precision study of Q* for a reduced pebble hopper (issue 7): run time against the error of
# the mean flow rate, for the time step (fraction of the Rayleigh step), the Newton tolerance and
# the neighbour skin, each varied alone from the defaults, over 4 insertion seeds each (Q* of one
# bed scatters by about 10 %, so settings are compared by their means).
#   .venv/bin/python benchmarks/bench_qstar_precision.py      # runs this sweep, prints the table
# SI units; angles in degrees.
name: work-precision-hopper
base: ../configs/quickstart.yaml
set:
  species.0.count: 150
grid:
  seed: [1, 2, 3, 4]
cases:
  - {name: wp-dt005-s1, set: {seed: 1, time_step: {rayleigh_fraction: 0.05}}}
  - {name: wp-dt005-s2, set: {seed: 2, time_step: {rayleigh_fraction: 0.05}}}
  - {name: wp-dt005-s3, set: {seed: 3, time_step: {rayleigh_fraction: 0.05}}}
  - {name: wp-dt005-s4, set: {seed: 4, time_step: {rayleigh_fraction: 0.05}}}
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
