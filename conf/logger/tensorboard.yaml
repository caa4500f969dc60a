# also TensorBoard event files in <run>/tensorboard (needs: pip install -e '.[tensorboard]')
defaults:
  - /schema/logger/logger@_here_
  - _self_

backend: tensorboard
