# also TensorBoard event files in <run>/tensorboard (needs: pip install -e '.[tensorboard]')
defaults:
  - logger_schema
  - _self_

backend: tensorboard
