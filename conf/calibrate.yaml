# python -m oversight_rl.calibrate data=<incident log.csv> [env.params.ai_effort=0.01] [calibration.level=0.9]
# python -m oversight_rl.calibrate example=incidents.csv   (writes the example log)
defaults:
  - env: baseline
  - calibration: default
  - _self_

data: null       # the incident log (CSV; docs/calibration.md)
example: null    # a path: write the package's example log there and exit (no fit)
threads: 1       # torch intra-op threads: an integer, auto (every usable core) or null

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
    name: calibrate  # the log file <run>/calibrate.log
    chdir: false
  # a folder of its own (<date>_2 if another run started in the same second); one that holds
  # another run is refused (oversight_rl/runs/folder.py)
  output_subdir: ${oversight_rl.output_subdir:null,${now:%Y-%m-%d_%H-%M-%S},${hydra:runtime.output_dir}}
  run:
    dir: ${oversight_rl.unique_folder:outputs/calibrate/${now:%Y-%m-%d_%H-%M-%S}}
  sweep:
    dir: outputs/multirun/calibrate/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
