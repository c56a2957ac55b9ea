# Speed against accuracy of local damping: the README's triaxial at 50 kPa, prepared once
# (from_stage: every variant consolidates and shears the same compacted specimen), with
# the local damping coefficient of the consolidation and shear at 0.1, 0.3, 0.5 (the
# paper's and the shipped) and 0.7, against 0.1 (the least non-physical dissipation: a
# quasi-static test should not depend on it).  Local damping removes a fraction of the
# unbalanced force of every body; it changes the cost only through the consolidation's
# stop criterion (an unbalanced-force ratio below 1e-5 takes longer with less damping).
# Compares the peak stress ratio, the volumetric strain at the end of the shear and the
# whole q/p curve; reports the energy balance and the inertia
# number.
# Takes: about 15 minutes on 2 cores.  Run: `demrun study scenarios/studies/triaxial_damping.yaml --out runs/study_damping`.
scenario: ../triaxial.yaml
from_stage: consolidate
knobs:
  local_damping: [0.1, 0.3, 0.5, 0.7]
outputs: [peak_stress_ratio, final_volumetric_strain, time_series/stress_ratio@axial_strain]
report: [inertia_number, energy_balance_error]
reference: {local_damping: 0.1}
