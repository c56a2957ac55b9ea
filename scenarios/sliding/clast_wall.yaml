# Sliding test, clast on steel plate (the paper's section 4.3, Fig. 19): a 50 mm clump of
# the scanned stone E34 laid on its flattest face (dem_core.shapes.clump.resting_face:
# 4 pebbles, tipping angle 49 degrees) on the plate.  The 20 angles are illustrative
# readings around the paper's mu_cw = 0.43 (23.3 degrees): replace them with your own.
# Takes: a few minutes on 2 cores.  Run: `demrun scenarios/sliding/clast_wall.yaml`.
name: sliding_clast_wall
groups: [clast, plate]
gravity: [0.0, 0.0, -9.81]
local_damping: 0.7
fuse_steps: true  # many steps per kernel call (nothing acts between steps here)
particles:
  - {kind: clump, group: clast, template: ../templates/low_res_E34.clump.h5, size: 0.05,
     density: 2710.0, position: [0.0, 0.0, 0.0], face: down}
boundaries:
  - {type: rigid_wall, params: {shape: plane, point: [0, 0, 0], normal: [0, 0, 1], group: plate}}
contacts:
  - {type: linear_elastic, between: [[clast, plate]],
     params: {effective_modulus: 1.981e9, stiffness_ratio: 1.167, friction_coefficient: 0.43}}
protocol:
  type: sliding
  params: {slope_angle: 23.3, lower_group: plate, upper_group: clast, friction_step: 0.01,
           trial_margin: 0.05}
stages:
  - name: slide
    time: 60.0
    until_protocol: true
sweep:
  key: protocol.params.slope_angle
  values: [22.6, 23.9, 23.1, 24.4, 22.2, 23.5, 23.0, 24.1, 22.8, 23.7,
           22.4, 23.3, 24.6, 22.9, 23.6, 22.1, 23.2, 24.0, 23.4, 23.3]
