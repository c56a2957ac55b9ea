# Membrane tensile test (the paper's section 4.2): a 75.0 x 22.0 x 2.5 mm strip of the
# bonded-particle membrane (Table 1 bonds: k_n bar 3.4e8, k_t bar 2.4e8 Pa/m), its end rows
# clamped kinematically, pulled in 4 strain increments of 5e-4, each relaxed to an
# unbalanced-force ratio below 1e-10; /results/youngs_modulus is the slope of the clamp
# stress (over 22 x 2.5 mm) against the strain over the gauge length.
# Shows: the membrane_strip boundary and the tensile protocol.
# Takes: about half a minute.  Run: `demrun scenarios/tensile.yaml`.
name: tensile
groups: [membrane]
local_damping: 0.7
boundaries:
  - type: membrane_strip
    params: {length: 0.075, width: 0.022, thickness: 0.0025, normal_stiffness: 3.4e8,
             shear_stiffness: 2.4e8, group: membrane}
contacts:
  - {type: linear_elastic, between: [[membrane, membrane]],
     params: {effective_modulus: 1.06e6, stiffness_ratio: 1.46, friction_coefficient: 0.5}}
protocol:
  type: tensile
  params: {strain_increment: 5.0e-4, increments: 4, move_steps: 2000, unbalanced_ratio: 1.0e-10}
stages:
  - name: pull
    steps: 2000000
    until_protocol: true
