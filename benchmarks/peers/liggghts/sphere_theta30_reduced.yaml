# Reduced peer case for the Q* comparison of benchmarks/bench_peer_liggghts.py (full mode): the
# paper's spheres and material (d_eq = 5 mm, Table 3) and hopper (theta = 30 deg, orifice
# 25 x 25 mm = 5 d, which does not jam), but 1000 spheres in a 50 x 50 x 100 mm container, so that
# packing and discharge run to completion in a few minutes per code at the paper's time step
# (the time step cannot be coarsened: 4.5e-6 s is already ~21 steps per Hertz contact at the
# packing impact speeds). The bed (about 44 mm above the hopper) stays deeper than the orifice
# width through most of the 20-80 % window. The LIGGGHTS deck takes every parameter from this
# file; see README.md. SI units; angles in degrees.
name: peer-liggghts-reduced
description: LIGGGHTS peer benchmark, reduced hopper (1000 spheres, theta = 30 deg)
seed: 2021
materials:
  paper:
    density: 2500.0
    youngs_modulus: 5.0e8
    poisson_ratio: 0.25
    sliding_friction: 0.3
    rolling_friction: 0.0
    normal_damping: 0.3       # = LIGGGHTS coefficientRestitution 0.335159 (README.md)
    tangential_damping: 0.3   # = LIGGGHTS' tangential damping with the same beta
species:
  - name: sphere
    shape: {preset: sphere}
    d_eq: 0.005
    count: 1000
geometry:
  container: {length: 0.05, width: 0.05, height: 0.10}
  hopper: {base_angle_deg: 30.0, orifice_length: 0.025, orifice_width: 0.025}
  gate: {enabled: true}
time_step:
  dt: 4.5e-6                  # 0.149 of the Rayleigh step; >= 21 steps per Hertz contact
stages:
  - kind: packing
    insertion: {region_bottom: 0.3, batch_size: 500, interval: 0.03, max_attempts: 100}
    stop: {max_time: 0.35, kinetic_energy_per_particle: 1.0e-8, max_speed: 0.01, settle_time: 0.02}
  - kind: discharge
    cut_below_orifice: 0.02
    record_interval: 0.001
    flow_rate_window: [0.2, 0.8]
    stop: {max_time: 3.0, discharged_fraction: 1.0, jam_time: 0.2}
output:
  directory: runs
  frame_interval: 1000.0
  series_interval: 0.001
  checkpoint_interval: 1000.0
