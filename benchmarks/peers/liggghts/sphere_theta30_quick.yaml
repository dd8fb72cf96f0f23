# Smoke-size peer case for benchmarks/bench_peer_liggghts.py --quick: 300 spheres of the paper's
# material (Table 3) in a 40 x 40 x 80 mm container over a 30-degree hopper with the paper's
# 25 x 25 mm orifice (5 diameters, so it does not jam). SI units; angles in degrees.
# The LIGGGHTS deck (hopper.lmp) takes every parameter from this file (see README.md).
name: peer-liggghts-quick
description: LIGGGHTS peer benchmark, smoke size (300 spheres)
seed: 2021
materials:
  paper:
    density: 2500.0
    youngs_modulus: 5.0e8
    poisson_ratio: 0.25
    sliding_friction: 0.3
    rolling_friction: 0.0
    normal_damping: 0.3       # = LIGGGHTS e = 0.3352 (README.md)
    tangential_damping: 0.3   # = the same beta on LIGGGHTS' tangential spring
species:
  - name: sphere
    shape: {preset: sphere}
    d_eq: 0.005
    count: 300
geometry:
  container: {length: 0.04, width: 0.04, height: 0.08}
  hopper: {base_angle_deg: 30.0, orifice_length: 0.025, orifice_width: 0.025}
  gate: {enabled: true}
time_step:
  dt: 4.5e-6                  # 0.149 of the Rayleigh step; >= 21 steps per Hertz contact
stages:
  - kind: packing
    insertion: {region_bottom: 0.3, batch_size: 300, interval: 0.03, max_attempts: 100}
    stop: {max_time: 0.3, kinetic_energy_per_particle: 1.0e-8, max_speed: 0.01, settle_time: 0.02}
  - kind: discharge
    cut_below_orifice: 0.02
    record_interval: 0.001
    flow_rate_window: [0.2, 0.8]
    stop: {max_time: 1.0, discharged_fraction: 1.0, jam_time: 0.2}
output:
  directory: runs
  frame_interval: 1000.0
  series_interval: 0.001
  checkpoint_interval: 1000.0
