# A short membrane tensile test for the calibration tests (fast, same physics as
# scenarios/tensile.yaml): a 30 x 11 mm strip, two strain increments.
name: tensile_small
groups: [membrane]
local_damping: 0.7
boundaries:
  - type: membrane_strip
    params: {length: 0.03, width: 0.011, thickness: 0.0025, normal_stiffness: 3.4e8,
             shear_stiffness: 2.4e8, group: membrane}
contacts:
  - {type: linear_elastic, between: [[membrane, membrane]],
     params: {effective_modulus: 1.06e6, stiffness_ratio: 1.46, friction_coefficient: 0.5}}
protocol:
  type: tensile
  params: {strain_increment: 5.0e-4, increments: 2, move_steps: 1000, unbalanced_ratio: 1.0e-9}
stages:
  - name: pull
    steps: 2000000
    until_protocol: true
