# also TensorBoard event files in <run>/tensorboard (needs: pip install tensorboard)
defaults:
  - logger_schema
  - _self_

backend: tensorboard
