# Triaxial test of rock clasts (the paper's sections 3.4 and 5), reduced: a specimen of
# 70 mm diameter and 140 mm height made of three scanned ballast stones as fine clump
# templates (templates/low_res_*.clump.h5, `demrun clump STONES --distance 100 --ratio 0.2`:
# 39-75 pebbles each) at 22 mm, in two layers compacted in a rigid cylinder towards a
# designed void ratio of 0.75 (of the stones' mesh volume; the specimen settles to about
# 0.6, near the paper's 0.56, which these clasts cannot be pressed to in a 70 mm cylinder);
# then, for each confining pressure, the cylinder replaced by the bonded-particle membrane
# (5 mm particles, the paper's bond stiffnesses), isotropic consolidation without gravity
# and a drained shear at 0.05 1/s to 15 % axial strain.  The specimen is prepared once
# (OUT/shared) and every pressure starts from it (sweep.from_stage), two pressures at a
# time on two cores.
# Shows: the whole test, Fig. 23 (q/p and eps_v against eps_1 per pressure) and the
# Mohr-Coulomb envelope in OUT/triaxial.png and OUT/results.h5; snapshots with the contact
# forces through the shear, for `demrun analyze OUT` (Figs. 21, 24-27) and `demrun export`.
# The rigid servo-controlled cylinder instead of the membrane: --set protocol.params.boundary=rigid
# The coarse templates (6-15 pebbles, templates/coarse_*.clump.h5, the studies' specimen):
# --set 'protocol.params.clasts.templates=[templates/coarse_AAA.clump.h5, templates/coarse_E22.clump.h5, templates/coarse_E34.clump.h5]'
#       --set protocol.params.preparation.void_ratio=0.56 --set max_overlap_ratio=0.9
# Takes: about 6 minutes on 2 cores.  Run: `demrun scenarios/triaxial.yaml`.
name: triaxial
groups: [clasts, membrane, steel]
gravity: [0.0, 0.0, -9.7915]
local_damping: 0.5
time_step: auto
safety_factor: 0.3
max_overlap_ratio: 1.5  # E_c = 0.1 GPa is soft on the fine templates' 1-1.5 mm pebbles: a falling clast
                        # presses one to 0.9 of its radius where it lands
boundaries:
  - {type: rigid_wall, params: {shape: plane, point: [0, 0, 0], normal: [0, 0, 1], group: steel}}
  - {type: rigid_wall, params: {shape: cylinder, point: [0, 0, 0], normal: [0, 0, 1],
                                radius: 0.035, group: steel}}
  - {type: rigid_wall, params: {shape: disk, point: [0, 0, 0.6], normal: [0, 0, -1],
                                radius: 0.05, group: steel}}
  - {type: rigid_wall, params: {shape: disk, point: [0, 0, 0.62], normal: [0, 0, -1],
                                radius: 0.05, group: steel}}
contacts:
  - {type: linear_elastic, between: [[clasts, clasts]],
     params: {effective_modulus: 1.0e8, stiffness_ratio: 1.167, friction_coefficient: 0.6}}
  - {type: linear_elastic, between: [[clasts, steel]],
     params: {effective_modulus: 1.0e8, stiffness_ratio: 1.167, friction_coefficient: 0.43}}
  # E_cm: 3 x Eq. 25's 2.12 MPa, set for the coarse templates, whose pebbles (r >= 2.3 mm)
  # are the size of the membrane particles: the rubber spanning a void presses on a few
  # contacts at the pebbles' tips, and at 2.12 MPa they indent 0.9 r at 100 kPa and the
  # membrane folds under the plate; at 6.36 MPa they stay below 0.6 r (the time step 16 %
  # shorter).  The fine templates are run with the same value
  - {type: linear_elastic, between: [[clasts, membrane]],
     params: {effective_modulus: 6.36e6, stiffness_ratio: 1.46, friction_coefficient: 0.5}}
  - {type: linear_elastic, between: [[membrane, membrane]],
     params: {effective_modulus: 1.06e6, stiffness_ratio: 1.46, friction_coefficient: 0.5}}
  - {type: linear_elastic, between: [[membrane, steel]],
     params: {effective_modulus: 1.06e6, stiffness_ratio: 1.46, friction_coefficient: 0.5}}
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
      size: 0.022
    preparation:
      radius: 0.035
      height: 0.14
      layers: 2
      void_ratio: 0.75
      compaction_friction: 0.1
      friction_factor: 0.5
      plate_speed: 0.2
      rebound_tolerance: 0.005
      seed: 1
    # Table 1's bonds on 5 mm particles: a sheet 4x as stiff in tension as the paper's
    # 2.5 mm rubber (sheet_thickness: 0.0025 makes it the paper's rubber).  With the
    # paper's rubber the coarse specimen (D/d = 3.2) shows no dilation at any pressure
    # (eps_v at 15 % +2.6 to +5.9 %, measured): the softer sheet sinks into the surface
    # voids as they open (membrane penetration) and hides the dilation; the stiffer one
    # bridges them, as the paper's rubber bridges the finer voids of its 300 mm specimen
    membrane: {thickness: 0.005, normal_stiffness: 3.4e8, shear_stiffness: 2.4e8,
               expected_stretch: 0.15}
    membrane_group: membrane
    membrane_end_group: steel  # the end rings, fixed to the plates, are the plates' rims
    strain_rate: 0.05
    axial_strain: 0.15
    unbalanced_ratio: 1.0e-5
stages:
  - {name: prepare, time: 20.0, until_protocol: true}
  - {name: consolidate, time: 5.0, until_protocol: true, gravity: [0.0, 0.0, 0.0]}
  # a snapshot (with every contact force) about every 0.7 % of axial strain: what
  # `demrun analyze` reads
  - {name: shear, time: 4.0, until_protocol: true, snapshot_every: 8000}
outputs:
  record_every: 500
  checkpoint_every: 20000
  contact_forces: true
sweep:
  key: protocol.params.confining_pressure
  values: [1.25e4, 2.5e4, 5.0e4, 1.0e5]
  from_stage: consolidate
