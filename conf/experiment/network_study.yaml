# @package _global_
# The network study as one Hydra multirun (docs/model.md section 11.10): the seven
# configurations of the `network` group (N in {2, 4, 8} at m = 1 with c in {0, 0.5 / (N - 1)},
# and the heterogeneous N = 4), each trained with network Hawkes-PPO at the paper budget with
# the same training seed, evaluated on the same common-noise paths (eval.seed) with every
# path's objective saved, so each configuration pairs with its benchmarks
# (outputs/reports/network/benchmarks/run.sh) path by path.
#
#   python -m oversight_rl.train --multirun experiment=network_study                 # all 7
#   python -m oversight_rl.train --multirun experiment=network_study network=N2_m1_c0,N2_m1_c0.5
#   ... hydra/launcher=local | hydra/launcher=slurm; resume=auto hydra.sweep.dir=<folder>
#   python outputs/reports/network/learners/compare.py <folder>/*                    # contrasts
defaults:
  - paper
  - override /env: network
  - override /algo: network_hawkes_ppo
  - _self_

eval:
  save_paths: true

hydra:
  sweep:
    subdir: ${hydra.job.num}_${hydra.runtime.choices.network}_seed${seed}
  sweeper:
    params:
      +network: glob(*)
