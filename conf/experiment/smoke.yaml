# @package _global_
# A first look in about a minute, for every learner: 8,192 transitions of 64 paths (PPO: 4
# rollouts of 32 decisions; the off-policy learners: 128 vector steps, the first 32 uniform),
# development evaluation every 4,096 transitions on 32 paths per start, final report on 64 paths
# per start, minibatches of 256.
collector:
  envs: 64
  total_transitions: 8192
eval:
  paths: 64
  dev_paths: 32
  dev_interval: 4096
algo:
  minibatch_size: 256
report:
  path_candidates: 16
