# Sliding test, clast on membrane (the paper's section 4.3, Fig. 19): a 50 mm clump of the
# scanned stone E34 laid on its flattest face on a fixed 60 x 60 mm sheet of the bonded-
# particle membrane.  The 20 angles are illustrative readings around the paper's
# mu_cm = 0.97 (44.1 degrees; the clast tips over beyond 49): replace them with your own.
# Takes: several minutes on 2 cores.  Run: `demrun scenarios/sliding/clast_membrane.yaml`.
name: sliding_clast_membrane
groups: [clast, sheet]
gravity: [0.0, 0.0, -9.81]
local_damping: 0.7
particles:
  - {kind: clump, group: clast, template: ../templates/low_res_E34.clump.h5, size: 0.05,
     density: 2710.0, position: [0.0, 0.0, 0.00125], face: down}
boundaries:
  - type: membrane_strip
    params: {length: 0.06, width: 0.06, thickness: 0.0025, origin: [-0.025, -0.03, 0.0],
             normal_stiffness: 3.4e8, shear_stiffness: 2.4e8, group: sheet, clamp: none}
contacts:
  - {type: linear_elastic, between: [[clast, sheet]],
     params: {effective_modulus: 2.119e6, stiffness_ratio: 1.461, friction_coefficient: 0.97}}
protocol:
  type: sliding
  params: {slope_angle: 44.1, lower_group: sheet, upper_group: clast, friction_step: 0.01,
           trial_margin: 0.05}
stages:
  - name: slide
    time: 60.0
    until_protocol: true
sweep:
  key: protocol.params.slope_angle
  values: [43.4, 44.6, 43.9, 45.0, 43.1, 44.3, 44.8, 43.6, 44.1, 43.8,
           44.9, 43.3, 44.4, 44.0, 43.7, 45.2, 43.2, 44.5, 44.2, 44.1]
