# @package _global_
# The paper budget for every learner (docs/model.md sections 7 and 8): 15,728,640 transitions of
# 1,024 parallel paths (PPO: 480 rollouts of 32 decisions; the off-policy learners: 15,360 vector
# steps); development evaluation every 786,432 transitions on 1,024 paths per start; final report
# on 4,096 fresh common-noise paths per start; minibatches of 4,096.
collector:
  envs: 1024
  total_transitions: 15728640
eval:
  paths: 4096
  dev_paths: 1024
  dev_interval: 786432
algo:
  minibatch_size: 4096
