# @package _global_
# The sensitivity study of spec section 3 as one Hydra multirun: the 11 configurations of the
# `sensitivity` group (baseline, the one-factor changes and the four crossings), each trained at
# the paper budget (taken from experiment/paper.yaml: one source of the budget numbers) with the
# same training seed and evaluated on the same common-noise paths (eval.seed), so every
# configuration can be contrasted with the baseline path by path.
#
#   python -m oversight_rl.train --multirun experiment=sensitivity                 # all 11
#   python -m oversight_rl.train --multirun experiment=sensitivity sensitivity=baseline,excitation_1.5
#   python -m oversight_rl.train --multirun experiment=sensitivity hydra/launcher=local   # 2 at a time
#   python -m oversight_rl.study outputs/multirun/train/<date>                     # table 2, contrasts
#   ... resume=auto hydra.sweep.dir=<folder>   # re-run the same command: jobs continue or are skipped
#
# A `sensitivity=...` on the command line replaces the sweep below (the command line wins).
defaults:
  - paper
  - _self_

hydra:
  sweep:  # short job folders: <num>_<configuration>_seed<training seed> (config.yaml has the rest)
    subdir: ${hydra.job.num}_${hydra.runtime.choices.sensitivity}_seed${seed}
  sweeper:
    params:
      sensitivity: glob(*)
