# Network Hawkes-PPO (docs/model.md section 7.6): one centralised policy shared by the agents of a network (env.agents, env.supervisors), a critic of the network state; Hawkes-PPO's settings otherwise
defaults:
  - /schema/algo/ppo@_here_
  - _self_

name: network_hawkes_ppo
label: Network-Hawkes-PPO
learner: network_ppo
filters: true
