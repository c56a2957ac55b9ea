# A short membrane suspension test for the calibration tests (fast, same physics as
# scenarios/suspension.yaml): 11 mm wide, 5 clamped rows, about 30 mm hanging.
name: suspension_small
groups: [membrane]
gravity: [0.0, 0.0, -9.81]
local_damping: 0.7
boundaries:
  - type: membrane_strip
    params: {length: 0.038, width: 0.011, thickness: 0.0025, normal_stiffness: 3.4e8,
             shear_stiffness: 2.4e8, group: membrane, clamp: near, clamp_rows: 5}
contacts:
  - {type: linear_elastic, between: [[membrane, membrane]],
     params: {effective_modulus: 1.06e6, stiffness_ratio: 1.46, friction_coefficient: 0.5}}
protocol:
  type: suspension
  params: {points: 5, unbalanced_ratio: 1.0e-9}
stages:
  - name: hang
    steps: 3000000
    until_protocol: true
