# Speed against accuracy of the shear, on one specimen: the README's triaxial at 50 kPa,
# prepared once (from_stage: the consolidation and shear of every variant start from the
# same compacted specimen), over the time-step safety factor and selective mass scaling
# (dem_core.mass_scaling: the critical step sought, as a multiple of the real masses' one;
# clasts and membrane particles alike, whichever hold the step), against the most
# expensive (0.15 of critical, real masses).
# Compares the peak stress ratio and the volumetric strain at the end of the shear; every
# variant also reports its energy balance and the inertia number of its shear.
# Takes: about 20 minutes on 2 cores.  Run: `demrun study scenarios/studies/triaxial_shear_step.yaml --out runs/study_shear`.
scenario: ../triaxial.yaml
from_stage: consolidate
overrides: ["mass_scaling.time_step_gain=1.0"]
knobs:
  safety_factor: [0.15, 0.3, 0.6]
  mass_scaling.time_step_gain: [1.0, 2.0, 4.0]
outputs: [peak_stress_ratio, final_volumetric_strain, inertia_number, mass_scaling_time_step_gain]
reference: {safety_factor: 0.15, mass_scaling.time_step_gain: 1.0}
