# Hawkes-IPPO (docs/model.md section 7.7): per-agent PPO on TorchRL's MultiAgentMLP with shared parameters, a local critic and each agent's own reward; the Hawkes filter bank
defaults:
  - /schema/algo/marl_ppo@_here_
  - _self_

name: hawkes_ippo
label: Hawkes-IPPO
critic: local
filters: true
