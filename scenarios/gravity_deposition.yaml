# Gravity deposition: 640 spheres (r = 5 mm) on a jittered lattice fall into an open box
# and settle; the stage ends when the unbalanced-force ratio drops below 1e-3.
# Shows: walls, gravity, the restitution dashpot, a stage stopped by a criterion.
# Takes: a few seconds.  Run: `demrun scenarios/gravity_deposition.yaml`.
name: gravity_deposition
groups: [spheres, walls]
gravity: [0.0, 0.0, -9.81]
time_step: auto
safety_factor: 0.2
particles:
  - kind: lattice
    group: spheres
    counts: [8, 8, 10]
    spacing: 0.0115
    origin: [0.0075, 0.0075, 0.0075]
    radius: 0.005
    jitter: 0.0005
    seed: 1
    density: 2710.0
boundaries:
  - {type: rigid_wall, params: {shape: plane, point: [0, 0, 0], normal: [0, 0, 1], group: walls}}
  - {type: rigid_wall, params: {shape: plane, point: [0, 0, 0], normal: [1, 0, 0], group: walls}}
  - {type: rigid_wall, params: {shape: plane, point: [0.095, 0, 0], normal: [-1, 0, 0], group: walls}}
  - {type: rigid_wall, params: {shape: plane, point: [0, 0, 0], normal: [0, 1, 0], group: walls}}
  - {type: rigid_wall, params: {shape: plane, point: [0, 0.095, 0], normal: [0, -1, 0], group: walls}}
contacts:
  - type: linear_elastic
    between: all
    params:
      normal_stiffness: 1.0e5
      shear_stiffness: 8.569e4
      friction_coefficient: 0.5
      restitution_coefficient: 0.3
stages:
  - name: settle
    time: 1.0
    unbalanced_force_ratio: 1.0e-3
