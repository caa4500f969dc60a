# @package _global_
# The paper budget (docs/model.md section 7.1): 480 rollouts of 1,024 paths x 32 decisions = 15,728,640
# transitions; development evaluation every 786,432 transitions on 1,024 paths per start; final
# report on 4,096 fresh common-noise paths per start.
collector:
  envs: 1024
  decisions_per_rollout: 32
  total_transitions: 15728640
eval:
  paths: 4096
  dev_paths: 1024
  dev_interval: 786432
algo:
  minibatch_size: 4096
