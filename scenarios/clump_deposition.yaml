# Clump deposition: the three real scanned stones of ../shared/data/stones as clump
# templates (bubble pack, distance 100, ratio 0.2: `demrun clump ../shared/data/stones
# --out scenarios/templates`), scaled to the paper's AREMA No. 3 gradation (largest clast
# 50 mm) and placed without overlap in a rigid cylinder (R = 75 mm), then settled under
# gravity onto the base plate.  The clast density (2710 kg/m^3) applies to each stone's
# mesh volume.
# Shows: clumps from template files, a gradation, pebble-level placement, rigid clumps
# in contact with walls and each other.
# Takes: about a minute.  Run: `demrun scenarios/clump_deposition.yaml`.
name: clump_deposition
groups: [clasts, steel]
gravity: [0.0, 0.0, -9.81]
local_damping: 0.3
time_step: auto
safety_factor: 0.2
# the smallest pebbles (0.2 x the largest of a clast) at a clast's tips indent more than
# half their radius when a clast lands at up to 2.4 m/s (at the default limit, 0.5, the
# monitor stopped the run at t = 0.14 s)
max_overlap_ratio: 0.9
particles:
  - kind: clumps
    group: clasts
    templates: [templates/low_res_AAA.clump.h5, templates/low_res_E22.clump.h5,
                templates/low_res_E34.clump.h5]
    density: 2710.0
    gradation: arema_no3
    solid_volume: 1.5e-3
    container: {shape: cylinder, center: [0.0, 0.0], radius: 0.075, z_min: 0.0, z_max: 0.3}
    seed: 1
boundaries:
  - {type: rigid_wall, params: {shape: plane, point: [0, 0, 0], normal: [0, 0, 1], group: steel}}
  - {type: rigid_wall, params: {shape: cylinder, point: [0, 0, 0], normal: [0, 0, 1],
                                radius: 0.075, group: steel}}
contacts:
  - type: linear_elastic
    between: all
    params:
      effective_modulus: 1.0e8
      stiffness_ratio: 1.167
      friction_coefficient: 0.5
      restitution_coefficient: 0.3
stages:
  - name: settle
    time: 0.6
    unbalanced_force_ratio: 1.0e-3
