# Sliding test, clast on clast (the paper's section 4.3, Fig. 19): a 50 mm clump of the
# scanned stone E34 laid on its flattest face on the same face, turned up, of a fixed
# 100 mm one.  Pebble on pebble, the contact is rough: this pair scatters most, as in the
# paper.  While the slope is raised at a trial friction just above tan(alpha), B often
# rocks off its seat on A's pebbles: the trial here is tan(alpha) + 0.4.  The 20 angles
# are illustrative readings around the paper's mu_c = 0.65 (33 degrees): replace them.
# Takes: a few minutes on 2 cores.  Run: `demrun scenarios/sliding/clast_clast.yaml`.
name: sliding_clast_clast
groups: [lower, upper]
gravity: [0.0, 0.0, -9.81]
local_damping: 0.7
fuse_steps: true  # many steps per kernel call (nothing acts between steps here)
particles:
  - {kind: clump, group: lower, template: ../templates/low_res_E34.clump.h5, size: 0.1,
     density: 2710.0, position: [0.0, 0.0, 0.0], face: up}
  - {kind: clump, group: upper, template: ../templates/low_res_E34.clump.h5, size: 0.05,
     density: 2710.0, position: [0.0, 0.0, 0.0], face: down}
contacts:
  - {type: linear_elastic, between: [[lower, upper]],
     params: {effective_modulus: 3.96e9, stiffness_ratio: 1.167, friction_coefficient: 0.65}}
protocol:
  type: sliding
  params: {slope_angle: 33.0, lower_group: lower, upper_group: upper, friction_step: 0.01,
           trial_margin: 0.4}
stages:
  - name: slide
    time: 60.0
    until_protocol: true
sweep:
  key: protocol.params.slope_angle
  values: [31.8, 34.2, 32.6, 35.1, 30.9, 33.4, 32.1, 34.7, 33.0, 31.5,
           35.6, 32.9, 30.4, 33.8, 32.3, 34.4, 31.2, 33.6, 32.7, 33.0]
