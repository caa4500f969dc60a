# PPO without filters (docs/model.md section 7.2): Hawkes-PPO with the 40 filter inputs held at zero
defaults:
  - /schema/algo/ppo@_here_
  - _self_

name: ppo
label: PPO
filters: false
