# DDPG without filters (docs/model.md section 7.3): DDPG with the 40 filter inputs held at zero
defaults:
  - ddpg_schema
  - _self_

name: ddpg
label: DDPG
filters: false
