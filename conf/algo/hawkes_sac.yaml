# Hawkes-SAC (docs/model.md section 7.3): SAC on the 46-number observation with the Hawkes filter bank
defaults:
  - sac_schema
  - _self_

name: hawkes_sac
label: Hawkes-SAC
filters: true
