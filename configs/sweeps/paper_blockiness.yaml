# Wang & Ji (2021) §5.2, Figs. 15-16: Q* against the blockiness n1 = n2 for a superquadric
# (a:b:c = 1:1:1) and the pebble poly-superquadric (r+:r- = 0.7, 0.4, 0.5), in hoppers of 30 and
# 60 degrees. The paper does not list its blockiness values; we take n = 2, 4, 6, 8, 10.
# 2 angles x 2 shapes x 5 blockiness values = 20 cases of 6000 particles (d_eq = 5 mm).
# SI units; angles in degrees. The shape key is set before its blockiness (grid order).
name: paper-blockiness
description: paper §5.2 (Fig. 16), Q* vs blockiness, superquadric and poly-superquadric
base: ../paper/sphere_theta30.yaml
grid:
  geometry.hopper.base_angle_deg: [30, 60]
  species.0.shape: [{semi_axes: [1, 1, 1]}, {preset: pebble}]
  species.0.shape.blockiness: [2, 4, 6, 8, 10]
output: {directory: runs/sweeps}
