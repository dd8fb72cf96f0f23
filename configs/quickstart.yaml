# Quick start: 300 pebble-shaped poly-superquadrics (d_eq = 5 mm, paper §5) packed into a
# scaled-down container and discharged through a 60-degree hopper with a 20 x 20 mm orifice.
# About three minutes on 2 cores. Units are SI throughout (m, kg, s, Pa); angles are in degrees.
name: quickstart
description: 300 pebbles, hopper base angle 60 deg, orifice 20 x 20 mm
seed: 1
materials:
  glass:                      # paper Table 3, with a restitution instead of the raw C_n
    density: 2500.0           # kg/m^3
    youngs_modulus: 5.0e8     # Pa
    poisson_ratio: 0.25
    sliding_friction: 0.3
    rolling_friction: 0.0
    restitution: 0.5          # normal damping follows exactly (PHYSICS.md §7)
    tangential_damping: 0.3
species:
  - name: pebble
    shape: {preset: pebble}
    d_eq: 0.005               # volume-equivalent diameter, m
    count: 300
geometry:
  container: {length: 0.04, width: 0.04, height: 0.08}
  hopper: {base_angle_deg: 60.0, orifice_length: 0.02, orifice_width: 0.02}
  gate: {enabled: true}
time_step:
  rayleigh_fraction: 0.15
stages:
  - kind: packing
    insertion: {region_bottom: 0.3, batch_size: 150, interval: 0.04}
    stop: {max_time: 0.6, kinetic_energy_per_particle: 1.0e-8, max_speed: 0.01, settle_time: 0.02}
  - kind: discharge
    cut_below_orifice: 0.02
    record_interval: 0.001
    flow_rate_window: [0.2, 0.8]
    stop: {max_time: 1.0, discharged_fraction: 0.99, jam_time: 0.2}
output:
  directory: runs
  frame_interval: 0.01
  series_interval: 0.001
  checkpoint_interval: 0.05
