# also Weights & Biases, offline by default (logger.mode=online to sync; wandb sync <run>/wandb later)
defaults:
  - logger_schema
  - _self_

backend: wandb
mode: offline
