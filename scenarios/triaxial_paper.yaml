# The paper's triaxial test at its own scale (sections 3.4 and 5, Table 1): a specimen of
# 300 mm diameter and 600 mm height of three scanned ballast stones as
# the paper's clump templates ('distance' 100, 'ratio' 0.2: 39-75 pebbles, N_p 53; the
# paper's 59.7), sized to AREMA No. 3 (9.5-50 mm), made in three layers of 200 mm compacted
# to a void ratio of 0.56 (mu_0 = 0.1) under 9.7915 m/s^2; then, for each confining
# pressure, the rigid cylinder replaced by the bonded-particle membrane (2.5 mm particles at
# 0.72 d, Table 1 bonds), isotropic consolidation without gravity (unbalanced-force ratio
# 1e-5, pressure within 0.1 %) and a drained shear at 0.05 1/s to 15 % axial strain.
# Table 1's moduli, stiffness ratios and frictions (`demrun derive
# scenarios/parameters/paper_table1.yaml` prints them).
# Shows: the paper's Fig. 22-23 at its scale.  The rigid servo-controlled cylinder instead of
# the membrane: --set protocol.params.boundary=rigid
# Takes: hours (2,245 clasts and 2e5 membrane particles): about 6.5 per pressure on 2
# cores (`python benchmarks/triaxial_cost.py` projects it).
# Run: `demrun scenarios/triaxial_paper.yaml` (one pressure:
# --set sweep=null --set protocol.params.confining_pressure=5e4).
name: triaxial_paper
groups: [clasts, membrane, steel]
gravity: [0.0, 0.0, -9.7915]
local_damping: 0.5
time_step: auto
safety_factor: 0.3
max_overlap_ratio: 0.9  # the soft clast-membrane contacts (E_cm = 2.12 MPa) indent the rubber deeply
boundaries:
  - {type: rigid_wall, params: {shape: plane, point: [0, 0, 0], normal: [0, 0, 1], group: steel}}
  - {type: rigid_wall, params: {shape: cylinder, point: [0, 0, 0], normal: [0, 0, 1],
                                radius: 0.15, group: steel}}
  - {type: rigid_wall, params: {shape: disk, point: [0, 0, 1.3], normal: [0, 0, -1],
                                radius: 0.2, group: steel}}
  - {type: rigid_wall, params: {shape: disk, point: [0, 0, 1.35], normal: [0, 0, -1],
                                radius: 0.2, group: steel}}
contacts:
  - {type: linear_elastic, between: [[clasts, clasts]],
     params: {effective_modulus: 2.0e9, stiffness_ratio: 1.167, friction_coefficient: 0.65}}
  - {type: linear_elastic, between: [[clasts, steel]],
     params: {effective_modulus: 1.98e9, stiffness_ratio: 1.167, friction_coefficient: 0.43}}
  - {type: linear_elastic, between: [[clasts, membrane]],
     params: {effective_modulus: 2.12e6, stiffness_ratio: 1.46, friction_coefficient: 0.97}}
  - {type: linear_elastic, between: [[membrane, membrane]],
     params: {effective_modulus: 1.06e6, stiffness_ratio: 1.46, friction_coefficient: 0.9}}
  - {type: linear_elastic, between: [[membrane, steel]],
     params: {effective_modulus: 1.06e6, stiffness_ratio: 1.46, friction_coefficient: 0.64}}
protocol:
  type: triaxial
  params:
    confining_pressure: 5.0e4
    boundary: membrane
    base: 0
    cylinder: 1
    compaction_plate: 2
    loading_plate: 3
    clast_group: clasts
    clasts:
      templates: [templates/low_res_AAA.clump.h5, templates/low_res_E22.clump.h5,
                  templates/low_res_E34.clump.h5]
      density: 2710.0
      gradation: arema_no3
      max_size: 0.05
    preparation:
      radius: 0.15
      height: 0.6
      layers: 3
      void_ratio: 0.56
      compaction_friction: 0.1
      friction_factor: 0.5
      plate_speed: 0.2
      rebound_tolerance: 0.01
      seed: 1
    membrane: {thickness: 0.0025, spacing_factor: 0.72, rubber_density: 941.0,
               normal_stiffness: 3.4e8, shear_stiffness: 2.4e8, expected_stretch: 0.15}
    membrane_group: membrane
    membrane_end_group: steel  # the end rings, fixed to the plates, are the plates' rims
    strain_rate: 0.05
    axial_strain: 0.15
    unbalanced_ratio: 1.0e-5
    pressure_tolerance: 1.0e-3
stages:
  - {name: prepare, time: 60.0, until_protocol: true}
  # selective mass scaling from the consolidation on (no gravity there): the smaller
  # clasts, which hold the step, made heavier until it is 4x the real masses' (1,904 of
  # the 2,245 clasts, up to 16x, 63 % of the mass added; the shear's inertia number rises
  # by 28 %, to 6.8e-4 at 12.5 kPa): the 15 % shear in 0.3 million steps instead of 1.2
  # (the README's shear study measures the trade); --set stages.1.mass_scaling=null for
  # the real masses
  - {name: consolidate, time: 10.0, until_protocol: true, gravity: [0.0, 0.0, 0.0],
     mass_scaling: {time_step_gain: 4.0, groups: [clasts]}}
  - {name: shear, time: 4.0, until_protocol: true}
outputs:
  record_every: 2000
  snapshot_every: 100000
  contact_forces: true
  checkpoint_every: 20000
sweep:
  key: protocol.params.confining_pressure
  values: [1.25e4, 2.5e4, 5.0e4, 1.0e5]
  from_stage: consolidate
