# python -m oversight_rl.evaluate policy=pure_ai [eval.paths=4096] [env.params.excitation_scale=1.5]
defaults:
  - env: baseline
  - eval: default
  - policy: pure_ai
  - _self_

checkpoint: null  # a training run folder or checkpoint file; replaces policy when set

hydra:
  job:
    chdir: false
  run:
    dir: outputs/evaluate/${hydra:runtime.choices.policy}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/multirun/evaluate/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
