# python -m oversight_rl.solve benchmark=pure_human|oracle [solve=smoke] [solve.updates=6000]
defaults:
  - env: baseline
  - eval: default
  - benchmark: pure_human
  - solve: default
  - _self_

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
    name: solve  # the log file <run>/solve.log
    chdir: false
  callbacks:  # a multirun never writes into another's folder (oversight_rl/runs/folder.py)
    sweep_folder:
      _target_: oversight_rl.runs.folder.SweepFolderCheck
  # a folder of its own (<date>_2 if another run started in the same second); one that holds
  # another run is refused (oversight_rl/runs/folder.py)
  output_subdir: ${oversight_rl.output_subdir:null,${now:%Y-%m-%d_%H-%M-%S},${hydra:runtime.output_dir}}
  run:
    dir: ${oversight_rl.unique_folder:outputs/solve/${hydra:runtime.choices.benchmark}/${now:%Y-%m-%d_%H-%M-%S}}
  sweep:
    dir: ${oversight_rl.unique_folder:outputs/multirun/solve/${now:%Y-%m-%d_%H-%M-%S}}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
