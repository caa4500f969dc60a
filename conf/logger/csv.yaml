# metrics only in the run folder: metrics/train.csv, metrics/eval.csv, metrics/time.csv
defaults:
  - /schema/logger/logger@_here_
  - _self_

backend: csv
