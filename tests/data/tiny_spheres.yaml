# A tiny hopper case for end-to-end tests: 60 spheres of 4 mm, packed and discharged in about
# 10 s of wall time. SI units, angles in degrees.
name: tiny-spheres
seed: 3
materials: {glass: {restitution: 0.5, sliding_friction: 0.3}}
species: [{name: s, shape: {preset: sphere}, d_eq: 0.004, count: 60}]
geometry:
  container: {length: 0.03, width: 0.03, height: 0.05}
  hopper: {base_angle_deg: 60, orifice_length: 0.016, orifice_width: 0.016}
time_step: {rayleigh_fraction: 0.15}
stages:
  - kind: packing
    insertion: {region_bottom: 0.2, batch_size: 60, interval: 0.02}
    stop: {max_time: 0.4, kinetic_energy_per_particle: 1.0e-7, max_speed: 0.02, settle_time: 0.01}
  - kind: discharge
    record_interval: 0.001
    stop: {max_time: 0.5, discharged_fraction: 0.95, jam_time: 0.1}
output: {directory: runs, frame_interval: 0.02, series_interval: 0.002, checkpoint_interval: 0.05}
