# Sliding test, membrane on membrane (the paper's section 4.3, Fig. 19): a free 20 x 20 mm
# piece of the bonded-particle membrane on a fixed 45 x 35 mm sheet of it.  The piece's
# particles nest in the sheet's hollows, so the friction coefficient at slip comes out
# below tan(alpha): that difference is what the calibration is for.  The 20 angles are
# illustrative readings around the paper's mu_m = 0.9 (42 degrees): replace them.
# Takes: several minutes on 2 cores.  Run: `demrun scenarios/sliding/membrane_membrane.yaml`.
name: sliding_membrane_membrane
groups: [sheet, piece]
gravity: [0.0, 0.0, -9.81]
local_damping: 0.7
boundaries:
  - type: membrane_strip
    params: {length: 0.045, width: 0.035, thickness: 0.0025, origin: [-0.01, -0.0075, 0.0],
             normal_stiffness: 3.4e8, shear_stiffness: 2.4e8, group: sheet, clamp: none}
  - type: membrane_strip
    params: {length: 0.02, width: 0.02, thickness: 0.0025, origin: [0.0, 0.0, 0.0025],
             normal_stiffness: 3.4e8, shear_stiffness: 2.4e8, group: piece, clamp: none}
contacts:
  - {type: linear_elastic, between: [[sheet, piece], [piece, piece]],
     params: {effective_modulus: 1.06e6, stiffness_ratio: 1.462, friction_coefficient: 0.9}}
protocol:
  type: sliding
  params: {slope_angle: 42.0, lower_group: sheet, upper_group: piece, friction_step: 0.01,
           trial_margin: 0.05}
stages:
  - name: slide
    time: 60.0
    until_protocol: true
sweep:
  key: protocol.params.slope_angle
  values: [41.5, 42.4, 41.8, 42.9, 41.2, 42.1, 42.6, 41.7, 42.3, 41.9,
           42.8, 41.4, 42.0, 42.5, 41.6, 43.1, 41.3, 42.2, 42.7, 42.0]
