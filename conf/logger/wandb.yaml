# also Weights & Biases, offline by default (logger.mode=online to sync; wandb sync <run>/wandb later)
defaults:
  - /schema/logger/logger@_here_
  - _self_

backend: wandb
mode: offline
