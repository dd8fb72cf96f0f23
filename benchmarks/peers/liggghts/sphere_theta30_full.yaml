# The paper's sphere case (configs/paper/sphere_theta30.yaml: Wang & Ji 2021 §5, 6000 spheres,
# d_eq = 5 mm, Table 3 parameters, theta = 30 deg, orifice 25 x 25 mm, container 75 x 75 x 180 mm)
# for the LIGGGHTS peer benchmark (benchmarks/bench_peer_liggghts.py). Changes from the paper
# config, all for the comparison: an explicit time step shared with LIGGGHTS (the Rayleigh
# fraction 0.15 there gives 4.54e-6 s), a packing time limit of 0.5 s (the throughput benchmark
# times discharge steps from this bed; it need not meet the strict rest criterion) and no
# trajectory frames. The LIGGGHTS deck (hopper.lmp) takes every parameter from this file; see
# README.md. SI units; angles in degrees.
name: peer-liggghts-full
description: LIGGGHTS peer benchmark, paper sphere case (6000 spheres, theta = 30 deg)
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
    count: 6000
geometry:
  container: {length: 0.075, width: 0.075, height: 0.180}
  hopper: {base_angle_deg: 30.0, orifice_length: 0.025, orifice_width: 0.025}
  gate: {enabled: true}
time_step:
  dt: 4.5e-6                  # 0.149 of the Rayleigh step; >= 21 steps per Hertz contact
stages:
  - kind: packing
    insertion: {region_bottom: 0.3, batch_size: 1000, interval: 0.03, max_attempts: 100}
    stop: {max_time: 0.5, kinetic_energy_per_particle: 1.0e-9, max_speed: 0.005, settle_time: 0.05}
  - kind: discharge
    cut_below_orifice: 0.02
    record_interval: 0.001
    flow_rate_window: [0.2, 0.8]
    stop: {max_time: 10.0, discharged_fraction: 1.0, jam_time: 0.5}
output:
  directory: runs
  frame_interval: 1000.0
  series_interval: 0.001
  checkpoint_interval: 0.1
