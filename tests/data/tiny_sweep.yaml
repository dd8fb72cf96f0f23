# A 2 x 2 sweep of tiny hopper cases for the end-to-end tests (about 10 s per case on 2 cores).
# SI units; angles in degrees.
name: tiny-sweep
base: tiny_spheres.yaml
set:
  species.0.count: 25
  stages.0.stop.max_time: 0.15
  stages.1.stop.max_time: 0.15
grid:
  geometry.hopper.base_angle_deg: [45, 60]
  species.0.shape: [{preset: sphere}, {preset: ellipsoid}]
output: {directory: runs/sweeps}
