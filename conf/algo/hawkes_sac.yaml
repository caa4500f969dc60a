# Hawkes-SAC (docs/model.md section 7.3): SAC on the 46-number observation with the Hawkes filter bank
defaults:
  - /schema/algo/sac@_here_
  - _self_

name: hawkes_sac
label: Hawkes-SAC
filters: true
