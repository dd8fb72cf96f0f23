# Quick start: 400 spheres of 5 mm packed in the paper's 75 x 75 mm container, then discharged
# through a 60-degree hopper with a 25 x 25 mm orifice. Small enough for a few minutes on 2 cores.
# Units are SI throughout (m, kg, s, Pa); angles are in degrees.
name: quickstart
description: 400 spheres, hopper base angle 60 deg, orifice 25 x 25 mm
seed: 1
materials:
  glass:                      # paper Table 3
    density: 2500.0           # kg/m^3
    youngs_modulus: 5.0e8     # Pa
    poisson_ratio: 0.25
    sliding_friction: 0.3
    rolling_friction: 0.0
    restitution: 0.5          # normal damping follows exactly (PHYSICS.md §7)
    tangential_damping: 0.3
species:
  - name: sphere
    shape: {preset: sphere}
    d_eq: 0.005               # volume-equivalent diameter, m
    count: 400
geometry:
  container: {length: 0.075, width: 0.075, height: 0.060}
  hopper: {base_angle_deg: 60.0, orifice_length: 0.025, orifice_width: 0.025}
  gate: {enabled: true}
time_step:
  rayleigh_fraction: 0.15
stages:
  - kind: packing
    insertion: {region_bottom: 0.3, batch_size: 200, interval: 0.03}
    stop: {max_time: 0.5, kinetic_energy_per_particle: 1.0e-8, max_speed: 0.01, settle_time: 0.02}
  - kind: discharge
    cut_below_orifice: 0.02
    record_interval: 0.001
    flow_rate_window: [0.2, 0.8]
    stop: {max_time: 1.0, discharged_fraction: 0.99, jam_time: 0.3}
output:
  directory: runs
  frame_interval: 0.01
  series_interval: 0.001
  checkpoint_interval: 0.05
