# @package _global_
# Across-seed variability: the same configuration trained with five training seeds at the paper
# budget (taken from experiment/paper.yaml), every run evaluated on the same common-noise paths.
# The training seeds must differ from the development and final evaluation seeds (eval.dev_seed
# = 1 and eval.seed = 2024 by default; the training config refuses a training seed equal to
# either), so the five runs share their evaluation noise and nothing else.
#
#   python -m oversight_rl.train --multirun experiment=seeds                        # baseline, 5 seeds
#   python -m oversight_rl.train --multirun experiment=seeds sensitivity=baseline,excitation_1.5
#   python -m oversight_rl.study outputs/multirun/train/<date>                     # seeds.md
defaults:
  - paper
  - _self_

hydra:
  sweep:  # short job folders: <num>_<configuration>_seed<training seed> (config.yaml has the rest)
    subdir: ${hydra.job.num}_${hydra.runtime.choices.sensitivity}_seed${seed}
  sweeper:
    params:
      seed: 10,11,12,13,14
