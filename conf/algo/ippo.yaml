# IPPO (docs/model.md section 7.7): Hawkes-IPPO with the 40 filter inputs held at zero
defaults:
  - /schema/algo/marl_ppo@_here_
  - _self_

name: ippo
label: IPPO
critic: local
filters: false
