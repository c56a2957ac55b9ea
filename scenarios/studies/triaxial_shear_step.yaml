# Speed against accuracy of the shear, on one specimen: the README's triaxial at 50 kPa
# with the coarse templates, prepared once (from_stage: the consolidation and shear of
# every variant start from the same compacted specimen), over the time-step safety factor
# and selective mass scaling (dem_core.mass_scaling: the critical step sought, as a
# multiple of the real masses' one; clasts and membrane particles alike, whichever hold
# the step), against the most expensive (0.15 of critical, real masses).
# Compares the peak stress ratio and the volumetric strain at the end of the shear; every
# variant also reports its energy balance and the inertia number of its shear.
# Takes: about 15 minutes on 2 cores.  Run: `demrun study scenarios/studies/triaxial_shear_step.yaml --out runs/study_shear`.
scenario: ../triaxial.yaml
from_stage: consolidate
# The membrane is the paper's 2.5 mm rubber sheet on the 5 mm particles (sheet_thickness).
# The specimen is the coarse templates' (6-15 pebbles a clast, designed at e = 0.56): the
# first three overrides, so that the figures in the README hold for the runs it reports.
overrides: ["protocol.params.clasts.templates=[templates/coarse_AAA.clump.h5, templates/coarse_E22.clump.h5, templates/coarse_E34.clump.h5]", "protocol.params.preparation.void_ratio=0.56", "max_overlap_ratio=0.9", "mass_scaling.time_step_gain=1.0", "protocol.params.membrane.sheet_thickness=0.0025"]
knobs:
  safety_factor: [0.15, 0.3, 0.6]
  mass_scaling.time_step_gain: [1.0, 2.0, 4.0]
outputs: [peak_stress_ratio, final_volumetric_strain]
report: [inertia_number, mass_scaling_time_step_gain, mass_scaling_added_mass_fraction, energy_balance_error]
reference: {safety_factor: 0.15, mass_scaling.time_step_gain: 1.0}
