# @package hydra.launcher
# Local parallel multirun (hydra-joblib-launcher): `hydra/launcher=local`. Two jobs at a time,
# each in its own process; every training job runs with threads=1 (conf/train.yaml), so 2 jobs x 1
# torch thread fit a 2-core machine. On a machine with more cores raise n_jobs (hydra.launcher.n_jobs=8),
# keeping n_jobs x threads <= the cores.
defaults:
  - joblib

n_jobs: 2
