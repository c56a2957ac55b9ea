# Speed against accuracy on the README's triaxial test (one confining pressure, 50 kPa):
# the time-step safety factor and the shear's strain rate (inertia number ~ rate), every
# combination, against the most expensive (0.15 of critical, 0.025 1/s).  Compares the
# peak stress ratio and the volumetric strain at the end of the shear; every variant also
# reports its energy balance.
# Takes: about 25 minutes on 2 cores.  Run: `demrun study scenarios/studies/triaxial_step_and_rate.yaml --out runs/study_triaxial`.
scenario: ../triaxial.yaml
knobs:
  safety_factor: [0.15, 0.3, 0.6]
  protocol.params.strain_rate: [0.025, 0.05, 0.1]
outputs: [peak_stress_ratio, final_volumetric_strain]
