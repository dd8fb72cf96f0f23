# Wang & Ji (2021) §5.1, Fig. 14: mean flow rate Q* against the hopper base angle for spheres,
# pebble poly-superquadrics and cube-like superquadrics. 3 shapes x 5 angles = 15 cases of 6000
# particles (d_eq = 5 mm, Table 3), on the paper's container and 25 x 25 mm orifice.
# SI units; angles in degrees. Run: polysq sweep configs/sweeps/paper_hopper_angle.yaml
# then: polysq report runs/sweeps/paper-hopper-angle
name: paper-hopper-angle
description: paper §5.1 (Fig. 14), Q* vs hopper base angle for three shapes
base: ../paper/sphere_theta30.yaml
grid:
  species.0.shape: [{preset: sphere}, {preset: pebble}, {preset: cube}]
  geometry.hopper.base_angle_deg: [15, 30, 45, 60, 75]
output: {directory: runs/sweeps}
