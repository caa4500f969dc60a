# metrics only in the run folder: metrics/train.csv, metrics/eval.csv, metrics/time.csv
defaults:
  - logger_schema
  - _self_

backend: csv
