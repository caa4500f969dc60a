# python -m oversight_rl.solve benchmark=pure_human|oracle [solve=smoke] [solve.updates=6000]
defaults:
  - env: baseline
  - eval: default
  - benchmark: pure_human
  - solve: default
  - _self_

hydra:
  job:
    chdir: false
  run:
    dir: outputs/solve/${hydra:runtime.choices.benchmark}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/multirun/solve/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
