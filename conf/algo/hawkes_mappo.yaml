# Hawkes-MAPPO (docs/model.md section 7.7): per-agent PPO on TorchRL's MultiAgentMLP with shared parameters, a centralised critic and the network's reward; the Hawkes filter bank
defaults:
  - /schema/algo/marl_ppo@_here_
  - _self_

name: hawkes_mappo
label: Hawkes-MAPPO
critic: centralised
filters: true
