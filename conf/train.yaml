# python -m oversight_rl.train [algo=hawkes_ppo|ppo|hawkes_sac|sac|hawkes_ddpg|ddpg|...] [experiment=paper|smoke] [logger=csv|wandb|tensorboard]
#   algo=network_hawkes_ppo|hawkes_mappo|mappo|hawkes_ippo|ippo env=network: a network of agents
#   resume=<run folder>   continue an interrupted run where its last checkpoint stopped
#   resume=auto           (with a fixed hydra.sweep.dir) continue, skip or start each job
defaults:
  - env: baseline
  - eval: training
  - algo: hawkes_ppo
  - model: mlp
  - collector: default
  - logger: csv
  - report: default
  - sensitivity: baseline
  - _self_
  - experiment: paper

seed: 0                         # training seed: initial weights, exploration, training paths
resume: null                    # a run folder (or checkpoint file) to continue; `auto`: the
                                # job's own folder continues from its checkpoint, is skipped
                                # if finished, or starts (multiruns that span sessions)
stop_after_transitions: null    # stop (resumably) after this many transitions in total
checkpoint_interval: 786432     # transitions between resumable checkpoints (checkpoints/last.pt;
                                # also written at the end, at a stop and at a Ctrl-C)
log_episodes: 1                 # whole episodes of every path between logged training metrics
                                # (their averages: comparable from point to point)
progress: true
threads: 1                      # torch intra-op threads: an integer, auto (every usable core)
                                # or null (torch's default). The committed reports used 1; the
                                # thread count changes the last bits of the updates, so a run
                                # reproduces at the same count only (README, "Threads").
kernel_threads: null            # threads of the compiled microsteps (env.microstep=compiled;
                                # null: as torch; README, "Threads")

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
    name: train  # the log file <run>/train.log
    chdir: false
  callbacks:  # a multirun never writes into another's folder (oversight_rl/runs/folder.py)
    sweep_folder:
      _target_: oversight_rl.runs.folder.SweepFolderCheck
  # resume=<run> writes into that run's folder (this attempt's composed config and overrides
  # go to <run>/.hydra/resume-<date>/; the log appends to <run>/train.log); a fresh run gets a
  # folder of its own (<date>_2 if another run started in the same second) and refuses one
  # that holds another run (oversight_rl/runs/folder.py)
  output_subdir: ${oversight_rl.output_subdir:${resume},${now:%Y-%m-%d_%H-%M-%S},${hydra:runtime.output_dir}}
  run:
    dir: ${oversight_rl.resume_folder:${resume},outputs/train/${algo.name}/${now:%Y-%m-%d_%H-%M-%S}}
  sweep:
    dir: ${oversight_rl.unique_folder:outputs/multirun/train/${now:%Y-%m-%d_%H-%M-%S}}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
