# Speed against accuracy of the clast shape's resolution: the README's triaxial at 50 kPa
# with the same three scanned stones as clump templates of 1 pebble (the sphere of equal
# volume: `demrun clump --sphere`), about 10 (distance 60, ratio 0.4: the README's),
# 23 (80, 0.3) and 53 (100, 0.2: the reference) pebbles, all built by `demrun clump` from
# tests/data/stones.  Each variant makes its own specimen (the clasts build the scene), so
# the errors hold the preparation's scatter as well as the shape's effect.
# Compares the peak stress ratio, the volumetric strain at the end of the shear and the
# whole q/p curve (its RMS deviation from the reference's); reports the void ratio before
# shear, the inertia number and the energy balance.
# Takes: about 40 minutes on 2 cores.  Run: `demrun study scenarios/studies/triaxial_clast_resolution.yaml --out runs/study_clasts`.
scenario: ../triaxial.yaml
overrides: []
presets:
  clasts:
    sphere: {protocol.params.clasts.templates: [templates/sphere_AAA.clump.h5, templates/sphere_E22.clump.h5,
                                                templates/sphere_E34.clump.h5]}
    coarse: {protocol.params.clasts.templates: [templates/coarse_AAA.clump.h5, templates/coarse_E22.clump.h5,
                                                templates/coarse_E34.clump.h5]}
    medium: {protocol.params.clasts.templates: [templates/medium_AAA.clump.h5, templates/medium_E22.clump.h5,
                                                templates/medium_E34.clump.h5]}
    fine: {protocol.params.clasts.templates: [templates/low_res_AAA.clump.h5, templates/low_res_E22.clump.h5,
                                              templates/low_res_E34.clump.h5]}
knobs:
  clasts: [sphere, coarse, medium, fine]
outputs: [peak_stress_ratio, final_volumetric_strain, time_series/stress_ratio@axial_strain]
report: [pre_shear_void_ratio, inertia_number]
reference: {clasts: fine}
