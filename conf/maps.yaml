# python -m oversight_rl.maps checkpoint=<best.pt> [oracle=<oracle solve folder>]
# python -m oversight_rl.maps policy=dgm policy.run_dir=<oracle solve folder>   # the oracle alone
defaults:
  - env: baseline
  - eval: default
  - maps: default
  - policy: pure_ai
  - _self_

checkpoint: null  # a training run folder or checkpoint file; replaces policy when set
oracle: null      # a solve folder of benchmark=oracle for the same env.params: its maps beside
                  # the policy's, their difference, and the shortfall on eval.paths paths
threads: 1        # torch intra-op threads: an integer, auto or null (README, "Threads")
kernel_threads: null

eval:
  paths: 1024     # per start: the paths of the shortfall against the oracle (and of the loads)

hydra:
  help:  # --help lists this command's groups and options only (not the internal schemas)
    template: |
      ${hydra.help.header}
      == Configuration groups ==
      Compose your configuration from those groups (group=option)

      ${oversight_rl.config_groups:}

      == Config ==
      Override anything in the config (foo.bar=value); a key that no schema knows is an error

      $CONFIG

      ${hydra.help.footer}
  job:
    name: maps  # the log file <run>/maps.log
    chdir: false
  # a folder of its own (<date>_2 if another run started in the same second); one that holds
  # another run is refused (oversight_rl/runs/folder.py)
  output_subdir: ${oversight_rl.output_subdir:null,${now:%Y-%m-%d_%H-%M-%S},${hydra:runtime.output_dir}}
  run:
    dir: ${oversight_rl.unique_folder:outputs/maps/${oversight_rl.evaluated_name:${checkpoint},${hydra:runtime.choices.policy}}/${now:%Y-%m-%d_%H-%M-%S}}
  sweep:
    dir: ${oversight_rl.unique_folder:outputs/multirun/maps/${now:%Y-%m-%d_%H-%M-%S}}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
