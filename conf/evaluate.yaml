# python -m oversight_rl.evaluate policy=pure_ai [eval.paths=4096] [env.params.excitation_scale=1.5]
defaults:
  - env: baseline
  - eval: default
  - policy: pure_ai
  - _self_

checkpoint: null  # a training run folder or checkpoint file; replaces policy when set
threads: 1        # torch intra-op threads: an integer, auto (every usable core) or null
                  # (torch's default); README, "Threads"
kernel_threads: null  # threads of the compiled microsteps (env.microstep=compiled; null: as torch)

hydra:
  job:
    chdir: false
  run:
    # named after the evaluated policy: outputs/evaluate/checkpoint/<date> for checkpoint=...
    dir: outputs/evaluate/${oversight_rl.evaluated_name:${checkpoint},${hydra:runtime.choices.policy}}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/multirun/evaluate/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
