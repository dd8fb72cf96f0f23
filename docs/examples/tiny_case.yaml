# yaml-language-server: $schema=../../polysq.schema.json
# A tiny hopper case for the examples: 30 spheres of 5 mm packed into a 30 x 30 x 40 mm box and
# discharged through a 60-degree hopper with an 18 x 18 mm orifice. It runs in seconds, so it
# shows the workflow and the outputs, not the physics of a real bed (the paper's beds hold 6000
# particles). The material is 5 x softer than the paper's (E = 1e8 Pa instead of 5e8 Pa): the
# time step grows with E^-1/2, so the run needs half the steps. SI units; angles in degrees.
name: tiny-case
description: 30 spheres, hopper base angle 60 deg, orifice 18 x 18 mm
seed: 3
materials:
  soft: {youngs_modulus: 1.0e8, restitution: 0.3, sliding_friction: 0.3}   # rest: Table 3
species:
  - {name: s, shape: {preset: sphere}, d_eq: 0.005, count: 30}
geometry:
  container: {length: 0.03, width: 0.03, height: 0.04}
  hopper: {base_angle_deg: 60, orifice_length: 0.018, orifice_width: 0.018}
time_step: {rayleigh_fraction: 0.15}
stages:
  - kind: packing
    insertion: {region_bottom: 0.1, batch_size: 30, interval: 0.02}
    stop: {max_time: 0.3, kinetic_energy_per_particle: 2.0e-7, max_speed: 0.05, settle_time: 0.01}
  - kind: discharge
    record_interval: 0.001
    stop: {max_time: 0.3, discharged_fraction: 0.95, jam_time: 0.1}
output: {directory: runs, frame_interval: 0.02, series_interval: 0.002, checkpoint_interval: 0.05}
