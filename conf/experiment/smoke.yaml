# @package _global_
# A first look in well under two minutes: 4 rollouts of 64 paths x 8 decisions, development
# evaluation every 2 rollouts on 32 paths per start, final report on 64 paths per start.
collector:
  envs: 64
  decisions_per_rollout: 8
  total_transitions: 2048
eval:
  paths: 64
  dev_paths: 32
  dev_interval: 1024
algo:
  minibatch_size: 256
report:
  path_candidates: 16
