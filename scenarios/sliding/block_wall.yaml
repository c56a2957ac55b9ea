# Verification of the sliding protocol: a block that cannot roll (a sphere whose rotation
# is fixed) on a steel plate slips where tan(alpha) = mu (Coulomb).  Three slope angles
# as a sweep; /results/friction_coefficient should equal tan(alpha) within one
# friction_step (tests/test_sliding.py holds it to 1 degree of slope).  The threshold does
# not depend on the contact stiffness, so a soft one (2e7 Pa) keeps the time step long.
# Takes: about ten seconds.  Run: `demrun scenarios/sliding/block_wall.yaml`.
name: sliding_block_wall
groups: [block, plate]
gravity: [0.0, 0.0, -9.81]
local_damping: 0.7
fuse_steps: true  # many steps per kernel call (nothing acts between steps here)
particles:
  - {kind: explicit, group: block, positions: [[0.0, 0.0, 0.01]], radius: 0.01, density: 2710.0}
boundaries:
  - {type: rigid_wall, params: {shape: plane, point: [0, 0, 0], normal: [0, 0, 1], group: plate}}
contacts:
  - {type: linear_elastic, between: [[block, plate]],
     params: {effective_modulus: 2.0e7, stiffness_ratio: 1.5, friction_coefficient: 0.5}}
protocol:
  type: sliding
  params: {slope_angle: 25.0, lower_group: plate, upper_group: block, friction_step: 0.005,
           trial_margin: 0.03,
           upper_rotation: fixed}
stages:
  - name: slide
    time: 60.0
    until_protocol: true
sweep:
  key: protocol.params.slope_angle
  values: [15.0, 25.0, 35.0]
