# yaml-language-server: $schema=../../polysq.schema.json
# A sweep over the tiny case: two hopper base angles, 2 cases of a few seconds each. The keys of
# `set` and `grid` are dotted paths into the base case; `polysq sweep --dry-run` lists the cases.
# SI units; angles in degrees.
name: tiny-sweep
description: tiny case at hopper base angles of 45 and 60 degrees
base: tiny_case.yaml                      # relative to this file
set:
  species.0.count: 25                     # every case: 25 particles instead of 30
grid:
  geometry.hopper.base_angle_deg: [45, 60]
output: {directory: runs/sweeps}
