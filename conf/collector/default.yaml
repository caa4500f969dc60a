# 1,024 parallel paths (first half Human starts, second half AI starts), 32 decisions per rollout
defaults:
  - collector_schema
  - _self_
