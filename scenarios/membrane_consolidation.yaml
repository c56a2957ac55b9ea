# Membrane consolidation: 550 spheres (r = 4-5 mm) inside the bonded-particle rubber
# membrane (R = 50 mm, H = 100 mm, t = 2.5 mm, the paper's bond stiffnesses of Table 1),
# between a fixed base and a servo-controlled top plate; the membrane's end rings are fixed
# to the plates; confining pressure 20 kPa from the deformed triangles (Eq. 16-17), the
# top plate servoed to 20 kPa (isotropic consolidation, the paper's section 3.4 step 2).
# Shows: the membrane boundary, its specimen volume time series (Eq. 18), the plate servo,
# the consolidation protocol's stop (measured confining pressure within 0.1 % of the
# target, by the membrane servo, and equilibrium; the paper's 1e-5 ratio is relaxed to
# 1e-3 here to keep the run short).
# Takes: a couple of minutes.  Run: `demrun scenarios/membrane_consolidation.yaml`.
name: membrane_consolidation
groups: [spheres, membrane, steel]
local_damping: 0.7
time_step: auto
particles:
  - kind: random_cylinder
    group: spheres
    count: 550
    radius_min: 0.004
    radius_max: 0.005
    cylinder_radius: 0.0475
    z_min: 0.0005
    z_max: 0.0995
    density: 2710.0
    seed: 3
boundaries:
  - {type: rigid_wall, params: {shape: plane, point: [0, 0, 0], normal: [0, 0, 1], group: steel}}
  - type: rigid_wall
    params:
      shape: disk
      point: [0.0, 0.0, 0.1]
      normal: [0.0, 0.0, -1.0]
      radius: 0.06
      group: steel
      servo: {target_stress: 2.0e4, max_speed: 0.05, tolerance: 1.0e-3, area: 7.853981633974483e-3}
  - type: membrane
    params:
      radius: 0.05
      height: 0.1
      z_bottom: 0.0
      thickness: 0.0025
      normal_stiffness: 3.4e8
      shear_stiffness: 2.4e8
      confining_pressure: 2.0e4
      group: membrane
      bottom_plate: 0
      top_plate: 1
contacts:
  - {type: linear_elastic, between: [[spheres, spheres]],
     params: {effective_modulus: 5.0e7, stiffness_ratio: 1.167, friction_coefficient: 0.5}}
  - {type: linear_elastic, between: [[spheres, steel]],
     params: {effective_modulus: 5.0e7, stiffness_ratio: 1.167, friction_coefficient: 0.5}}
  - {type: linear_elastic, between: [[spheres, membrane]],
     params: {effective_modulus: 2.12e6, stiffness_ratio: 1.46, friction_coefficient: 0.5}}
  - {type: linear_elastic, between: [[membrane, membrane]],
     params: {effective_modulus: 1.06e6, stiffness_ratio: 1.46, friction_coefficient: 0.5}}
  - {type: linear_elastic, between: [[membrane, steel]],
     params: {effective_modulus: 1.06e6, stiffness_ratio: 1.46, friction_coefficient: 0.5}}
protocol:
  type: consolidation
  params: {check_every: 500, hold_checks: 2, unbalanced_ratio: 1.0e-3, pressure_tolerance: 1.0e-3}
stages:
  - name: consolidate
    steps: 60000
    until_protocol: true
