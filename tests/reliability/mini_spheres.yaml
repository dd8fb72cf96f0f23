# The reliability tests' case: 30 soft spheres packed and discharged in about 3 s of wall time
# on one thread (E = 5 MPa allows a 30 us step). Modelled on tests/data/tiny_spheres.yaml, with
# frequent checkpoints so that kills land between, in and right after checkpoint writes.
# SI units, angles in degrees.
name: mini-spheres
seed: 5
materials: {glass: {youngs_modulus: 5.0e6, restitution: 0.5, sliding_friction: 0.3}}
species: [{name: s, shape: {preset: sphere}, d_eq: 0.004, count: 30}]
geometry:
  container: {length: 0.024, width: 0.024, height: 0.05}
  hopper: {base_angle_deg: 60, orifice_length: 0.014, orifice_width: 0.014}
time_step: {rayleigh_fraction: 0.1}
stages:
  - kind: packing
    insertion: {region_bottom: 0.3, batch_size: 15, interval: 0.03}
    stop: {max_time: 0.3, kinetic_energy_per_particle: 1.0e-7, max_speed: 0.03, settle_time: 0.01}
  - kind: discharge
    record_interval: 0.002
    stop: {max_time: 0.3, discharged_fraction: 0.95, jam_time: 0.1}
output: {directory: runs, frame_interval: 0.01, series_interval: 0.004, checkpoint_interval: 0.02}
