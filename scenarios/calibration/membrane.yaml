# Calibration of the membrane (the paper's sections 4.2-4.3): the bond stiffnesses
# k_n bar and k_t bar from a tensile modulus and ten suspension displacements, and the
# membrane-plate friction coefficient from 20 measured slip angles.
#   demrun calibrate scenarios/calibration/membrane.yaml --workers 2
# The targets below are NOT laboratory data: they are the results of the shipped
# tensile and suspension scenarios at Table 1's bonds (3.4e8, 2.4e8 Pa/m), so a run from
# the start values below should recover those; replace them with your measurements
# (youngs_modulus [Pa]; displacement [m] at the suspension scenario's ten points, its
# /results/position).  The slip angles are in scenarios/sliding.yaml.
# Takes: about 20 minutes on 2 cores (3-4 iterations of 3 x 2 runs, and 20 sliding runs).
name: membrane
tolerance: 0.02          # the paper's criterion: every result within 2 %
parameters:
  - {name: bond_normal_stiffness, start: 3.0e8, min: 1.0e7, max: 1.0e11, units: Pa/m}
  - {name: bond_tangential_stiffness, start: 2.0e8, min: 1.0e6, max: 1.0e11, units: Pa/m}
  - {name: membrane_wall_friction, start: 0.5, min: 0.01, max: 2.0, units: "1"}
tests:
  - name: tensile
    scenario: ../tensile.yaml
    parameters: {bond_normal_stiffness: boundaries.0.params.normal_stiffness,
                 bond_tangential_stiffness: boundaries.0.params.shear_stiffness}
    targets:
      - {result: youngs_modulus, value: 1.0020189e+06}
  - name: suspension
    scenario: ../suspension.yaml
    parameters: {bond_normal_stiffness: boundaries.0.params.normal_stiffness,
                 bond_tangential_stiffness: boundaries.0.params.shear_stiffness}
    targets:
      - result: displacement
        value: [-0.0022196522, -0.0087644295, -0.017512973, -0.025854930, -0.034582978,
                -0.045014244, -0.055577170, -0.064680281, -0.075323570, -0.084451326]
  - name: sliding
    scenario: ../sliding.yaml
    assign: {membrane_wall_friction: friction_coefficient_mean}
