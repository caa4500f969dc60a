# @package hydra.launcher
# Slurm multirun (hydra-submitit-launcher): `hydra/launcher=slurm`, one Slurm job per
# configuration (an array job). One training run at the paper budget takes about 12 minutes on one
# core alone (README); each job uses threads=1, hence one CPU. Set the partition (and account,
# qos, ... of your cluster) on the command line, e.g.
#   python -m oversight_rl.train --multirun experiment=sensitivity hydra/launcher=slurm \
#       hydra.launcher.partition=cpu hydra.launcher.timeout_min=120
# submitit's logs go to <sweep dir>/.submitit/<job id>/; the run folders are where a local
# multirun puts them (<sweep dir>/<num>_<overrides>/).
defaults:
  - submitit_slurm

partition: null
cpus_per_task: 1
mem_gb: 8
timeout_min: 120
