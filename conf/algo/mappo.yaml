# MAPPO (docs/model.md section 7.7): Hawkes-MAPPO with the 40 filter inputs held at zero
defaults:
  - /schema/algo/marl_ppo@_here_
  - _self_

name: mappo
label: MAPPO
critic: centralised
filters: false
