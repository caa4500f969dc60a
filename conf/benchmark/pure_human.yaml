# Pure Human (I = 0, nu = 0 forever, (a, e) optimised): W(t, x, z), ansatz constant -12
defaults:
  - /schema/benchmark/benchmark@_here_
  - _self_
name: pure_human
offset: -12.0
collocation:
  project_drift: 2.5
  project_spread: 0.6
