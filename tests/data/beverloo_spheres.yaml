# Flat-bottomed silo of 900 spheres (d = 4 mm) over a 20 x 20 mm orifice (5 d): the Beverloo
# check of tests/pipeline/test_beverloo.py (slow: about 12 minutes on 2 cores). SI units.
name: beverloo-spheres
seed: 5
materials: {glass: {restitution: 0.5, sliding_friction: 0.3}}
species: [{name: s, shape: {preset: sphere}, d_eq: 0.004, count: 900}]
geometry:
  container: {length: 0.04, width: 0.04, height: 0.1}
  hopper: {base_angle_deg: 0, orifice_length: 0.02, orifice_width: 0.02}
time_step: {rayleigh_fraction: 0.15}
stages:
  - kind: packing
    insertion: {region_bottom: 0.3, batch_size: 300, interval: 0.03}
    stop: {max_time: 0.8, kinetic_energy_per_particle: 1.0e-7, max_speed: 0.02, settle_time: 0.01}
  - kind: discharge
    record_interval: 0.001
    flow_rate_window: [0.1, 0.4]
    stop: {max_time: 1.0, discharged_fraction: 0.5, jam_time: 0.2}
output: {directory: runs, frame_interval: 0.05, series_interval: 0.002, checkpoint_interval: 0.1}
