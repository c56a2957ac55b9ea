# Servo compression: 360 spheres in a rigid cylinder (R = 45 mm) between a fixed base and
# a servo-controlled top plate driven to 20 kPa, no gravity, local damping 0.5.
# Shows: the rigid_wall servo (disk plate) and a stage ended by the servo_compression
# protocol's own criterion (stress within 0.1 % of the target and unbalanced-force ratio
# below 1e-3, held for 3 checks); /results gets the final stress and steps to converge.
# Takes: a few seconds.  Run: `demrun scenarios/servo_compression.yaml`.
name: servo_compression
groups: [spheres, steel]
local_damping: 0.5
time_step: auto
safety_factor: 0.2
particles:
  - kind: lattice
    group: spheres
    counts: [6, 6, 10]
    spacing: 0.0105
    origin: [-0.02625, -0.02625, 0.006]
    radius: 0.005
    jitter: 0.0002
    density: 2710.0
boundaries:
  - {type: rigid_wall, params: {shape: plane, point: [0, 0, 0], normal: [0, 0, 1], group: steel}}
  - {type: rigid_wall, params: {shape: cylinder, point: [0, 0, 0], normal: [0, 0, 1], radius: 0.045,
                                group: steel}}
  - type: rigid_wall
    params:
      shape: disk
      point: [0.0, 0.0, 0.11]
      normal: [0.0, 0.0, -1.0]
      radius: 0.045
      group: steel
      servo: {target_stress: 2.0e4, max_speed: 0.2, tolerance: 1.0e-3}
contacts:
  - type: linear_elastic
    between: all
    params:
      effective_modulus: 5.0e7
      stiffness_ratio: 1.167
      friction_coefficient: 0.3
protocol:
  type: servo_compression
  params: {check_every: 200, hold_checks: 3, unbalanced_ratio: 1.0e-3}
stages:
  - name: compress
    steps: 60000
    until_protocol: true
