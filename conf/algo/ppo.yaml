# PPO without filters (docs/model.md section 7.2): Hawkes-PPO with the 40 filter inputs held at zero
defaults:
  - ppo_schema
  - _self_

name: ppo
label: PPO
filters: false
