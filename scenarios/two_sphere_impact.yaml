# Two-sphere impact: two 10 mm steel-like spheres approach at 0.5 m/s each and rebound.
# Shows: the undamped linear contact (duration pi sqrt(m*/kn), rebound = approach speed).
# Takes: under a second.  Validate with `demrun scenarios/two_sphere_impact.yaml --check`.
name: two_sphere_impact
groups: [spheres]
time_step: auto
safety_factor: 0.02
particles:
  - kind: explicit
    group: spheres
    radius: 0.01
    density: 2500.0
    positions: [[0.0, 0.0, 0.0], [0.0201, 0.0, 0.0]]
    velocities: [[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]]
contacts:
  - type: linear_elastic
    between: all
    params:
      normal_stiffness: 1.0e5
      shear_stiffness: 8.569e4
      friction_coefficient: 0.5
stages:
  - name: impact
    time: 0.002
