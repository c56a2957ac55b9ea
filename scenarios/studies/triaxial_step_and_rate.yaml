# Speed against accuracy on the README's triaxial test with the coarse templates (one
# confining pressure, 50 kPa): the time-step safety factor and the shear's strain rate
# (inertia number ~ rate), every combination, against the most expensive (0.15 of
# critical, 0.025 1/s).  Compares the peak stress ratio and the volumetric strain at the
# end of the shear; every variant also reports its energy balance.
# Takes: about 25 minutes on 2 cores.  Run: `demrun study scenarios/studies/triaxial_step_and_rate.yaml --out runs/study_triaxial`.
scenario: ../triaxial.yaml
# The specimen is the coarse templates' (6-15 pebbles a clast, designed at e = 0.56): the
# first three overrides, so that the figures in the README hold for the runs it reports.
overrides: ["protocol.params.clasts.templates=[templates/coarse_AAA.clump.h5, templates/coarse_E22.clump.h5, templates/coarse_E34.clump.h5]", "protocol.params.preparation.void_ratio=0.56", "max_overlap_ratio=0.9"]
knobs:
  safety_factor: [0.15, 0.3, 0.6]
  protocol.params.strain_rate: [0.025, 0.05, 0.1]
outputs: [peak_stress_ratio, final_volumetric_strain]
