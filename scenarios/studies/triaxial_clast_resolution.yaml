# Speed against accuracy of the clast shape's resolution: the README's triaxial at 50 kPa
# with the same three scanned stones as clump templates of about 10 (distance 60, ratio
# 0.4: the other studies'), 23 (80, 0.3) and 53 (100, 0.2: the reference and the
# main job's) pebbles and of 1 (the
# sphere of equal volume: `demrun clump --sphere`), all built by `demrun clump` from
# tests/data/stones.  Each variant makes its own specimen (the clasts build the scene), so
# the errors hold the preparation's scatter as well as the shape's effect.
# The void ratio is that of the clasts' mesh volume (the paper's convention), and the
# pebbles fill 57 %, 74 % and 80 % of it in the three resolutions (their union's volume):
# the coarser the template, the more room its pebbles leave.  The coarse specimen's 0.56 is
# out of the fine templates' reach in this 70 mm cylinder (measured: at 0.56 the compaction
# pressed a pebble to 0.9 of its radius; at 0.65 every compaction rebounded by more than
# the 5 mm tolerance, four specimens in a row), so the study designs every template's
# layers at 0.75 (the specimens came out at 0.62 fine, 0.53 medium and 0.25 coarse: the
# coarse clasts' meshes nest into each other) and spheres at 1.2 (which fill all their
# volume and settled to 0.70), and lets pebbles overlap to 1.5 of their radius before the blow-up monitor stops
# a run (the fine templates' 1-1.5 mm pebbles reach 0.9 of it where a falling clast lands
# on them: E_c = 0.1 GPa is soft on such a pebble).
# Compares the peak stress ratio, the volumetric strain at the end of the shear and the
# whole q/p curve (its RMS deviation from the reference's); reports the void ratio before
# shear, the inertia number and the energy balance.
# Takes: about 6 minutes on 2 cores.  Run: `demrun study scenarios/studies/triaxial_clast_resolution.yaml --out runs/study_clasts`.
scenario: ../triaxial.yaml
overrides: ["protocol.params.preparation.void_ratio=0.75", "max_overlap_ratio=1.5"]
presets:
  clasts:
    sphere: {protocol.params.clasts.templates: [templates/sphere_AAA.clump.h5, templates/sphere_E22.clump.h5,
                                                templates/sphere_E34.clump.h5],
             protocol.params.preparation.void_ratio: 1.2}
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
