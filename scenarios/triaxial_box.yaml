# Rigid-wall triaxial on a cuboid: 1,000 spheres (r = 4-6 mm) consolidated isotropically
# to 50 kPa by six servo-controlled walls, then sheared at a constant true strain rate
# (0.1 1/s, inertia number 2.3e-4) with the four side walls held at 50 kPa.
# Shows: stages[].walls (the end walls turned from servo to strain rate, the side walls
# kept servo-held on their current area, 'area: box'), the triaxial_box protocol (h, V,
# eps_1, eps_v, sigma_1..3, p, q and q/p from the walls, Eq. 20-23), wall time series.
# Takes: about a minute and a half on one core.  Run: `demrun scenarios/triaxial_box.yaml`.
name: triaxial_box
groups: [spheres, walls]
local_damping: 0.3
time_step: auto
safety_factor: 0.25
particles:
  - kind: random_box
    group: spheres
    count: 1000
    radius_min: 0.004
    radius_max: 0.006
    box_min: [0.0005, 0.0005, 0.0005]
    box_max: [0.1195, 0.1195, 0.1795]
    density: 2650.0
    seed: 3
# The servos' integral gain at its no-oscillation bound (integral = relaxation / 4: critically
# damped on a spring) holds a wall through a shear: sigma_2 and sigma_3 within 0.2 % in 99.99 %
# of the steps (the rest: impacts of single spheres, a few steps long), std 0.01 %; the
# default integral (0.01, for targets that change in steps) lets them wander 3x as far.
boundaries:  # 0-5: x_low, x_high, y_low, y_high, bottom, top; each servo-held at 50 kPa
  - {type: rigid_wall, params: {shape: plane, point: [0.0, 0.0, 0.0], normal: [1.0, 0.0, 0.0], group: walls, area: box,
                               servo: {target_stress: 5.0e4, max_speed: 0.05, tolerance: 2.0e-3, relaxation: 0.6, integral: 0.15}}}
  - {type: rigid_wall, params: {shape: plane, point: [0.12, 0.0, 0.0], normal: [-1.0, 0.0, 0.0], group: walls, area: box,
                               servo: {target_stress: 5.0e4, max_speed: 0.05, tolerance: 2.0e-3, relaxation: 0.6, integral: 0.15}}}
  - {type: rigid_wall, params: {shape: plane, point: [0.0, 0.0, 0.0], normal: [0.0, 1.0, 0.0], group: walls, area: box,
                               servo: {target_stress: 5.0e4, max_speed: 0.05, tolerance: 2.0e-3, relaxation: 0.6, integral: 0.15}}}
  - {type: rigid_wall, params: {shape: plane, point: [0.0, 0.12, 0.0], normal: [0.0, -1.0, 0.0], group: walls, area: box,
                               servo: {target_stress: 5.0e4, max_speed: 0.05, tolerance: 2.0e-3, relaxation: 0.6, integral: 0.15}}}
  - {type: rigid_wall, params: {shape: plane, point: [0.0, 0.0, 0.0], normal: [0.0, 0.0, 1.0], group: walls, area: box,
                               servo: {target_stress: 5.0e4, max_speed: 0.05, tolerance: 2.0e-3, relaxation: 0.6, integral: 0.15}}}
  - {type: rigid_wall, params: {shape: plane, point: [0.0, 0.0, 0.18], normal: [0.0, 0.0, -1.0], group: walls, area: box,
                               servo: {target_stress: 5.0e4, max_speed: 0.05, tolerance: 2.0e-3, relaxation: 0.6, integral: 0.15}}}
contacts:
  - type: linear_elastic
    between: [[spheres, spheres]]
    params:
      effective_modulus: 1.0e8
      stiffness_ratio: 1.167
      friction_coefficient: 0.1  # a dense specimen; 0.5 for the shear (stages.1)
  - type: linear_elastic  # smooth walls (no platen friction), a wall contact as stiff as a
    between: [[spheres, walls]]  # sphere pair (Eq. 10 gives a wall twice the stiffness)
    params:
      effective_modulus: 5.0e7
      stiffness_ratio: 1.167
      friction_coefficient: 0.0
protocol:
  type: triaxial_box
  params: {x_low: 0, x_high: 1, y_low: 2, y_high: 3, bottom: 4, top: 5, shear_stage: shear,
           axial_strain: 0.15, check_every: 200, unbalanced_ratio: 1.0e-3}
stages:
  - name: consolidate
    steps: 300000
    until_protocol: true
  - name: shear
    steps: 600000
    until_protocol: true
    contact_params: {0: {friction_coefficient: 0.5}}
    walls:
      4: {strain_rate: 0.05, against: 5}  # each end wall half of the 0.1 1/s
      5: {strain_rate: 0.05, against: 4}
outputs:
  record_every: 500
  checkpoint_every: 50000
