# Membrane suspension test (the paper's section 4.2): a 22 mm wide strip of the bonded-
# particle membrane (t = 2.5 mm, Table 1 bonds) clamped horizontally over its first 20 mm
# (13 rows) with 100 mm hanging under gravity, relaxed to an unbalanced-force ratio below
# 1e-10; /results/displacement holds the vertical displacement at ten points along the
# free length (/results/position).  At the paper's stiffness the strip hangs far beyond
# small deflections (compare with the heavy elastica, tests/test_suspension.py).
# Shows: the membrane_strip boundary clamped at one end and the suspension protocol.
# Takes: a minute or two.  Run: `demrun scenarios/suspension.yaml`.
name: suspension
groups: [membrane]
gravity: [0.0, 0.0, -9.81]
local_damping: 0.7
boundaries:
  - type: membrane_strip
    params: {length: 0.12, width: 0.022, thickness: 0.0025, normal_stiffness: 3.4e8,
             shear_stiffness: 2.4e8, group: membrane, clamp: near, clamp_rows: 13}
contacts:
  - {type: linear_elastic, between: [[membrane, membrane]],
     params: {effective_modulus: 1.06e6, stiffness_ratio: 1.46, friction_coefficient: 0.5}}
protocol:
  type: suspension
  params: {points: 10, unbalanced_ratio: 1.0e-10}
stages:
  - name: hang
    steps: 3000000
    until_protocol: true
