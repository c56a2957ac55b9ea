tolerance:
  contacts: 2
  relative: 1.0e-06
values:
  clump_deposition.yaml:
    contacts: 1
    kinetic_energy: 0.03643470451524959
    time: 0.019358763927223147
    wall_force_z: -0.014450383258656758
  gravity_deposition.yaml:
    contacts: 277
    kinetic_energy: 0.0294829351318103
    time: 0.05836481472408645
    wall_force_z: -8.483365210246674
  membrane_consolidation.yaml:
    contacts: 35796
    kinetic_energy: 0.006060819467482656
    time: 0.02946092220895754
    wall_force_z: 27.13874215836981
  servo_compression.yaml:
    contacts: 26
    kinetic_energy: 0.003101314422620796
    time: 0.029452466304685967
    wall_force_z: 24.6209280647974
  sliding.yaml:
    contacts: 1287
    kinetic_energy: 1.7732180316583211e-32
    time: 0.038605633615115424
    wall_force_z: -0.022016749360770492
  suspension.yaml:
    contacts: 2629
    kinetic_energy: 2.4792009563785703e-05
    time: 0.03857921853599221
    wall_force_z: 0.0
  tensile.yaml:
    contacts: 1643
    kinetic_energy: 7.692874058349406e-17
    time: 0.03857921853599221
    wall_force_z: 0.0
  two_sphere_impact.yaml:
    contacts: 0
    kinetic_energy: 0.0026179787765463363
    time: 0.015855555553256406
    wall_force_z: 0.0
