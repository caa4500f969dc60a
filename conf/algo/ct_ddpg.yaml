# CT-DDPG without filters (docs/model.md section 7.4): Hawkes-CT-DDPG with the 40 filter inputs held at zero
defaults:
  - /schema/algo/ct_ddpg@_here_
  - _self_

name: ct_ddpg
label: CT-DDPG
filters: false
