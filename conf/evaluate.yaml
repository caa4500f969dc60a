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
    name: evaluate  # the log file <run>/evaluate.log
    chdir: false
  callbacks:  # a multirun never writes into another's folder (oversight_rl/runs/folder.py)
    sweep_folder:
      _target_: oversight_rl.runs.folder.SweepFolderCheck
  # a folder of its own (<date>_2 if another run started in the same second); one that holds
  # another run is refused (oversight_rl/runs/folder.py)
  output_subdir: ${oversight_rl.output_subdir:null,${now:%Y-%m-%d_%H-%M-%S},${hydra:runtime.output_dir}}
  run:
    # named after the evaluated policy: outputs/evaluate/checkpoint/<date> for checkpoint=...
    dir: ${oversight_rl.unique_folder:outputs/evaluate/${oversight_rl.evaluated_name:${checkpoint},${hydra:runtime.choices.policy}}/${now:%Y-%m-%d_%H-%M-%S}}
  sweep:
    dir: ${oversight_rl.unique_folder:outputs/multirun/evaluate/${now:%Y-%m-%d_%H-%M-%S}}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
