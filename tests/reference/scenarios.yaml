method: 10 runs of 3000 steps (the scene as given and free bodies moved by 1e-13 m,
  protocol seeds +1..+9); tolerance = max(8.0 std, 1e-09 x scale; contacts 2)
values:
  clump_deposition.yaml:
    contacts:
      mean: 0.06666666666666667
      std: 0.0
      tolerance: 2.0
    kinetic_energy:
      mean: 0.011441504842327812
      std: 5.489113909287012e-16
      tolerance: 1.8721508613765086e-11
    members: 10
    time:
      mean: 0.013816542088253989
    wall_force_z:
      mean: -0.003261431866429717
      std: 3.871039812713598e-10
      tolerance: 3.0968318501708783e-09
  gravity_deposition.yaml:
    contacts:
      mean: 34.60000000000001
      std: 7.489778066296963e-15
      tolerance: 2.0
    kinetic_energy:
      mean: 0.028830103537686898
      std: 3.7313062617445034e-12
      tolerance: 4.050765781644361e-11
    members: 10
    time:
      mean: 0.03616066472791025
    wall_force_z:
      mean: -6.7001174429126475
      std: 9.38933346912907e-08
      tolerance: 7.511466775303256e-07
  membrane_consolidation.yaml:
    contacts:
      mean: 35680.6
      std: 8.447426374089632
      tolerance: 67.57941099271706
    kinetic_energy:
      mean: 0.01354082917073672
      std: 0.0002890857188783119
      tolerance: 0.002312685751026495
    members: 10
    time:
      mean: 0.02946092220895754
    wall_force_z:
      mean: 17.710866581040015
      std: 1.0478419000321806
      tolerance: 8.382735200257445
  servo_compression.yaml:
    contacts:
      mean: 5.4
      std: 0.0
      tolerance: 2.0
    kinetic_energy:
      mean: 0.0016886559913940995
      std: 5.784410947460816e-09
      tolerance: 4.627528757968653e-08
    members: 10
    time:
      mean: 0.029452466304685967
    wall_force_z:
      mean: 10.189931707183408
      std: 7.320743309371209e-05
      tolerance: 0.0005856594647496967
  sliding.yaml:
    contacts:
      mean: 1287.0
      std: 0.0
      tolerance: 2.0
    kinetic_energy:
      mean: 9.350119092084913e-33
      std: 8.850425301477693e-33
      tolerance: 9.129070217332509e-26
    members: 10
    time:
      mean: 0.038605633615115424
    wall_force_z:
      mean: -0.022016749360558457
      std: 4.8820495234610584e-15
      tolerance: 2.2024055136104686e-11
  suspension.yaml:
    contacts:
      mean: 2629.0
      std: 0.0
      tolerance: 2.0
    kinetic_energy:
      mean: 1.5666911093122254e-05
      std: 6.650744752320927e-11
      tolerance: 5.320595801856741e-10
    members: 10
    time:
      mean: 0.03857921853599221
    wall_force_z:
      mean: 0.0
      std: 0.0
      tolerance: 0.0
  tensile.yaml:
    contacts:
      mean: 1643.0
      std: 0.0
      tolerance: 2.0
    kinetic_energy:
      mean: 5.01442944286856e-10
      std: 1.6795595214147293e-12
      tolerance: 1.3436476171317835e-11
    members: 10
    time:
      mean: 0.03857921853599221
    wall_force_z:
      mean: 0.0
      std: 0.0
      tolerance: 0.0
  triaxial.yaml:
    contacts:
      mean: 19404.0
      std: 1.2909944487358056
      tolerance: 10.327955589886445
    kinetic_energy:
      mean: 0.02907398974962159
      std: 0.002481067828497672
      tolerance: 0.019848542627981376
    members: 10
    time:
      mean: 0.08387665434153227
    wall_force_z:
      mean: 10.6042687295235
      std: 1.2734173084548508
      tolerance: 10.187338467638806
  triaxial_box.yaml:
    contacts:
      mean: 1.0
      std: 0.0
      tolerance: 2.0
    kinetic_energy:
      mean: 0.00023168795838852838
      std: 1.809444788215266e-11
      tolerance: 1.4475558305722127e-10
    members: 10
    time:
      mean: 0.021979762146803517
    wall_force_z:
      mean: 0.15482270039379786
      std: 1.611559834537696e-08
      tolerance: 1.2892478676301569e-07
  two_sphere_impact.yaml:
    contacts:
      mean: 0.0
      std: 0.0
      tolerance: 2.0
    kinetic_energy:
      mean: 0.002617978776546484
      std: 1.0845448033315296e-15
      tolerance: 2.617978776548053e-12
    members: 10
    time:
      mean: 0.015855555553256406
    wall_force_z:
      mean: 0.0
      std: 0.0
      tolerance: 0.0
