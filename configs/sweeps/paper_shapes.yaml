# Wang & Ji (2021) §5.3, Figs. 17-18: Q* for entire, approximately half, quarter and eighth
# spheres, cylinders (n1 = 6, n2 = 2) and 3:4:5 ellipsoids, in hoppers of 30 and 60 degrees.
# 2 angles x 12 shapes = 24 cases of 6000 particles of equal volume (d_eq = 5 mm).
# SI units; angles in degrees.
name: paper-shapes
description: paper §5.3 (Fig. 18), Q* by shape family and fraction of the body
base: ../paper/sphere_theta30.yaml
grid:
  geometry.hopper.base_angle_deg: [30, 60]
  species.0.shape:
    - {preset: sphere}
    - {preset: half_sphere}
    - {preset: quarter_sphere}
    - {preset: eighth_sphere}
    - {preset: cylinder}
    - {preset: half_cylinder}
    - {preset: quarter_cylinder}
    - {preset: eighth_cylinder}
    - {preset: ellipsoid}
    - {preset: half_ellipsoid}
    - {preset: quarter_ellipsoid}
    - {preset: eighth_ellipsoid}
output: {directory: runs/sweeps}
