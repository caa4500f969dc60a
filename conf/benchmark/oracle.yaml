# Full-information oracle: coupled V_0, V_1 (t, x, z, zeta) with switching, ansatz constant -8
defaults:
  - /schema/benchmark/benchmark@_here_
  - _self_
name: oracle
offset: -8.0
collocation:
  project_drift: 0.6
  project_spread: 0.7
