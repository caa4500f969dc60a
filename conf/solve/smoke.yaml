# @package _global_
# CI budget: python -m oversight_rl.solve benchmark=oracle solve=smoke (well under a minute)
defaults:
  - default@solve
  - _self_
solve:
  updates: 50
  batch_size: 128
  dev_interval: 25
  dev_paths: 16
  audit_points: 256
  progress: false
eval:
  paths: 32
  progress: false
