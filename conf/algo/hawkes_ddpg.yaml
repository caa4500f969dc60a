# Hawkes-DDPG (docs/model.md section 7.3): DDPG on the 46-number observation with the Hawkes filter bank
defaults:
  - /schema/algo/ddpg@_here_
  - _self_

name: hawkes_ddpg
label: Hawkes-DDPG
filters: true
