tolerance:
  contacts: 2
  relative: 1.0e-06
values:
  clump_deposition.yaml:
    contacts: 1
    kinetic_energy: 0.03643470451524957
    time: 0.019358763927223147
    wall_force_z: -0.014450383258862363
  gravity_deposition.yaml:
    contacts: 277
    kinetic_energy: 0.029482935131810117
    time: 0.05836481472408645
    wall_force_z: -8.483365206889394
  membrane_consolidation.yaml:
    contacts: 35809
    kinetic_energy: 0.006024062385954135
    time: 0.02946092220895754
    wall_force_z: 16.78994103231426
  servo_compression.yaml:
    contacts: 26
    kinetic_energy: 0.003101314420831264
    time: 0.029452466304685967
    wall_force_z: 24.620927918088935
  suspension.yaml:
    contacts: 2629
    kinetic_energy: 2.4792320729884622e-05
    time: 0.03857921853599221
    wall_force_z: 0.0
  tensile.yaml:
    contacts: 1643
    kinetic_energy: 1.7189721256856726e-17
    time: 0.03857921853599221
    wall_force_z: 0.0
  two_sphere_impact.yaml:
    contacts: 0
    kinetic_energy: 0.002617978776546332
    time: 0.015855555553256406
    wall_force_z: 0.0
