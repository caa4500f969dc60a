# Hawkes-CT-DDPG (docs/model.md section 7.4): the continuous-time value / advantage-rate learner on the 46-number observation with the Hawkes filter bank
defaults:
  - /schema/algo/ct_ddpg@_here_
  - _self_

name: hawkes_ct_ddpg
label: Hawkes-CT-DDPG
filters: true
