# DDPG without filters (docs/model.md section 7.3): DDPG with the 40 filter inputs held at zero
defaults:
  - /schema/algo/ddpg@_here_
  - _self_

name: ddpg
label: DDPG
filters: false
