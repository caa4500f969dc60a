# 1,024 parallel paths (first half Human starts, second half AI starts), 32 decisions per rollout
defaults:
  - /schema/collector/collector@_here_
  - _self_
