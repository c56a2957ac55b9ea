# Speed against accuracy of the membrane's resolution: the README's triaxial at 50 kPa
# with the coarse templates, prepared once (from_stage), its membrane made of particles
# of 2.5 mm (the paper's, the reference), 3.5 mm, 5 mm (the README's) and 7 mm (the
# thickest the 70 mm specimen takes: a fifth of its radius).  Every variant stands for
# the same rubber sheet (sheet_thickness 5 mm: the README's membrane), so that its bond
# stiffnesses and density are rescaled with the particle diameter and the sheet's tensile
# modulus and mass per area stay those of the tensile test
# (membrane_lattice.sheet_bonds).
# Compares the peak stress ratio, the volumetric strain at the end of the shear and the
# whole q/p curve; reports the energy balance and the
# inertia number.
# Takes: about 19 minutes on 2 cores (the 2.5 mm reference alone).  Run: `demrun study scenarios/studies/triaxial_membrane_resolution.yaml --out runs/study_membrane`.
scenario: ../triaxial.yaml
from_stage: consolidate
# The specimen is the coarse templates' (6-15 pebbles a clast, designed at e = 0.56): the
# first three overrides, so that the figures in the README hold for the runs it reports.
overrides: ["protocol.params.clasts.templates=[templates/coarse_AAA.clump.h5, templates/coarse_E22.clump.h5, templates/coarse_E34.clump.h5]", "protocol.params.preparation.void_ratio=0.56", "max_overlap_ratio=0.9", "protocol.params.membrane.sheet_thickness=0.005"]
knobs:
  protocol.params.membrane.thickness: [0.0025, 0.0035, 0.005, 0.007]
outputs: [peak_stress_ratio, final_volumetric_strain, time_series/stress_ratio@axial_strain]
report: [inertia_number, energy_balance_error]
reference: {protocol.params.membrane.thickness: 0.0025}
