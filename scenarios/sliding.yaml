# Inclined-plane sliding test (the paper's section 4.3, Fig. 19): a 30 x 30 mm piece of
# the bonded-particle membrane (t = 2.5 mm, Table 1 bonds) on a steel plate.  For each
# measured slip angle the slope is set to it, the membrane-plate friction starts above
# tan(alpha) (by 0.05) and is lowered by 0.01 until the piece slips; /results/friction_coefficient
# holds one value per angle, with its mean and spread (friction_coefficient_mean, _std).
# The 20 angles below are illustrative readings around the paper's mu_mw = 0.64
# (32.6 degrees): replace them with your own.  Other pairs: scenarios/sliding/.
# Shows: the sliding protocol, a scenario sweep (20 independent runs on all cores).
# Takes: a few minutes on 2 cores.  Run: `demrun scenarios/sliding.yaml`.
name: sliding_membrane_wall
groups: [membrane, plate]
gravity: [0.0, 0.0, -9.81]
local_damping: 0.7
boundaries:
  - type: membrane_strip
    params: {length: 0.03, width: 0.03, thickness: 0.0025, origin: [0.0, 0.0, 0.00125],
             normal_stiffness: 3.4e8, shear_stiffness: 2.4e8, group: membrane, clamp: none}
  - {type: rigid_wall, params: {shape: plane, point: [0, 0, 0], normal: [0, 0, 1], group: plate}}
contacts:
  - {type: linear_elastic, between: [[membrane, plate]],
     params: {effective_modulus: 1.06e6, stiffness_ratio: 1.462, friction_coefficient: 0.64}}
  - {type: linear_elastic, between: [[membrane, membrane]],
     params: {effective_modulus: 1.06e6, stiffness_ratio: 1.462, friction_coefficient: 0.9}}
protocol:
  type: sliding
  params: {slope_angle: 32.6, lower_group: plate, upper_group: membrane, friction_step: 0.01,
           trial_margin: 0.05}
stages:
  - name: slide
    time: 60.0
    until_protocol: true
sweep:
  key: protocol.params.slope_angle
  values: [32.1, 33.0, 32.4, 31.8, 33.5, 32.7, 32.2, 33.1, 32.9, 31.9,
           32.5, 33.3, 32.0, 32.8, 32.6, 33.6, 31.7, 32.3, 33.2, 32.6]
