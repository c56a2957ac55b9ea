# Speed against accuracy of local damping: the README's triaxial at 50 kPa with the
# coarse templates, prepared once (from_stage: every variant consolidates and shears the
# same compacted specimen), with the local damping coefficient of the consolidation and
# shear at 0.1, 0.3, 0.5 (the paper's and the shipped) and 0.7, against 0.1 (the least
# non-physical dissipation: a quasi-static test should not depend on it).  Local damping
# removes a fraction of the unbalanced force of every body; it changes the cost only
# through the consolidation's stop criterion (an unbalanced-force ratio below 1e-5 takes
# longer with less damping).
# Compares the peak stress ratio, the volumetric strain at the end of the shear and the
# whole q/p curve; reports the energy balance and the inertia
# number.
# Takes: about 15 minutes on 2 cores.  Run: `demrun study scenarios/studies/triaxial_damping.yaml --out runs/study_damping`.
scenario: ../triaxial.yaml
from_stage: consolidate
# The specimen is the coarse templates' (6-15 pebbles a clast, designed at e = 0.56): the
# first three overrides, so that the figures in the README hold for the runs it reports.
overrides: ["protocol.params.clasts.templates=[templates/coarse_AAA.clump.h5, templates/coarse_E22.clump.h5, templates/coarse_E34.clump.h5]", "protocol.params.preparation.void_ratio=0.56", "max_overlap_ratio=0.9"]
knobs:
  local_damping: [0.1, 0.3, 0.5, 0.7]
outputs: [peak_stress_ratio, final_volumetric_strain, time_series/stress_ratio@axial_strain]
report: [inertia_number, energy_balance_error]
reference: {local_damping: 0.1}
