# Hawkes-PPO (docs/model.md section 7.1): PPO on the 46-number observation with the Hawkes filter bank
defaults:
  - /schema/algo/ppo@_here_
  - _self_

name: hawkes_ppo
label: Hawkes-PPO
filters: true
