# CT-DDPG-anchored (docs/model.md section 7.4): Hawkes-CT-DDPG-anchored with the 40 filter inputs held at zero
defaults:
  - /schema/algo/ct_ddpg@_here_
  - _self_

name: ct_ddpg_anchored
label: CT-DDPG-anchored
filters: false
centre: batch_mean
penalty: 1.0
