# Wang & Ji (2021) §5: cube-like superquadric a:b:c = 1:1:1, n1 = n2 = 6.
# 6000 particles, volume-equivalent diameter 5 mm, hopper base angle 60 deg, orifice 25 x 25 mm,
# container 75 x 75 x 180 mm, Table 3 parameters. SI units; angles in degrees.
# The paper says "diameter 5 mm" (§5) and "radius 5 mm" (§5.3); we read both as a
# volume-equivalent diameter of 5 mm (PHYSICS.md §2).
# Damping: the raw Table 3 coefficients C_n = C_t = 0.3 (normal_damping); the paper gives no
# rolling friction, so it is off.
name: paper-cube-theta60
description: paper §5, cube, theta = 60 deg
seed: 2021
materials:
  paper:
    density: 2500.0
    youngs_modulus: 5.0e8
    poisson_ratio: 0.25
    sliding_friction: 0.3
    rolling_friction: 0.0
    normal_damping: 0.3
    tangential_damping: 0.3
species:
  - name: cube
    shape: {preset: cube}
    d_eq: 0.005
    count: 6000
geometry:
  container: {length: 0.075, width: 0.075, height: 0.180}
  hopper: {base_angle_deg: 60.0, orifice_length: 0.025, orifice_width: 0.025}
  gate: {enabled: true}
time_step:
  rayleigh_fraction: 0.15
stages:
  - kind: packing
    insertion: {region_bottom: 0.3, batch_size: 1000, interval: 0.03}
    stop: {max_time: 3.0, kinetic_energy_per_particle: 1.0e-9, max_speed: 0.005, settle_time: 0.05}
  - kind: discharge
    cut_below_orifice: 0.02
    record_interval: 0.001
    flow_rate_window: [0.2, 0.8]
    stop: {max_time: 10.0, discharged_fraction: 1.0, jam_time: 0.5}
output:
  directory: runs
  frame_interval: 0.01
  series_interval: 0.001
  checkpoint_interval: 0.1
