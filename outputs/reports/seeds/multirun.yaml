hydra:
  run:
    dir: ${oversight_rl.resume_folder:${resume},outputs/train/${algo.name}/${now:%Y-%m-%d_%H-%M-%S}}
  sweep:
    dir: /work/runs/seeds
    subdir: ${hydra.job.num}_${hydra.runtime.choices.sensitivity}_seed${seed}
  launcher:
    _target_: hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher
    n_jobs: 1
    backend: null
    prefer: processes
    require: null
    verbose: 0
    timeout: null
    pre_dispatch: 2*n_jobs
    batch_size: auto
    temp_folder: null
    max_nbytes: null
    mmap_mode: r
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params:
      seed: 10,11,12,13,14
  help:
    app_name: ${hydra.job.name}
    header: '${hydra.help.app_name} is powered by Hydra.

      '
    footer: 'Powered by Hydra (https://hydra.cc)

      Use --hydra-help to view Hydra specific help

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][HYDRA] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
    root:
      level: INFO
      handlers:
      - console
    loggers:
      logging_example:
        level: DEBUG
    disable_existing_loggers: false
  job_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
      file:
        class: logging.FileHandler
        formatter: simple
        filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
    root:
      level: INFO
      handlers:
      - console
      - file
    disable_existing_loggers: false
  env: {}
  mode: MULTIRUN
  searchpath: []
  callbacks: {}
  output_subdir: ${oversight_rl.resume_subdir:${resume},${now:%Y-%m-%d_%H-%M-%S},${hydra:runtime.output_dir}}
  overrides:
    hydra:
    - hydra/launcher=local
    - hydra.launcher.n_jobs=1
    - hydra.sweep.dir=/work/runs/seeds
    - hydra.mode=MULTIRUN
    task:
    - experiment=seeds
    - seed=10,11,12
    - resume=auto
    - progress=false
    - eval.progress=false
  job:
    name: train
    chdir: false
    override_dirname: eval.progress=false,experiment=seeds,progress=false,resume=auto,seed=10,11,12
    id: ???
    num: ???
    config_name: train
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys: []
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: /work/study_wt
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: oversight_rl.conf
      schema: pkg
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: ???
    choices:
      experiment: seeds
      sensitivity: baseline
      report: default
      logger: csv
      collector: default
      model: mlp
      algo: hawkes_ppo
      eval: training
      env: baseline
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: local
      hydra/output: default
  verbose: false
env:
  params:
    horizon: 8.0
    decision_interval: 0.05
    microstep: 0.01
    x0: 0.0
    r0: 0.0
    action_max: 1.0
    effort_max: 1.0
    switch_rate_max: 4.0
    ai_effort: 0.01
    delta: 0.18
    sigma0: 0.16
    sigma1: 0.04
    gamma0: 0.1
    gamma1: 1.1
    running_linear: 0.1
    running_tanh: 0.05
    terminal_linear: 1.2
    terminal_tanh: 0.6
    tanh_center: 1.0
    human_fixed_cost: 3.25
    human_action_cost: 0.75
    human_effort_cost: 1.25
    ai_fixed_cost: 1.5
    qv_penalty: 50.0
    switch_rate_cost: 0.3
    switch_fee: 0.2
    baseline_state: 0.35
    baseline_action: 0.25
    excitation_ss: 0.4
    excitation_sa: 0.1
    excitation_as: 0.1
    excitation_aa: 0.4
    kernel_rho: 2.0
    kernel_beta: 1.5
    kernel_fit_step: 0.05
    state_mark_low: 0.1
    state_mark_high: 0.45
    action_mark_low: 0.35
    action_mark_high: 0.85
    error_reversion: 2.0
    error_vol_scale: 2.0
    error_vol_base: 0.0125
    error_vol_gain: 0.0775
    error_vol_half: 0.75
    n_filters: 20
    filter_rate_step: 0.25
    incident_thinning_bound: 32.0
    switch_thinning_bound: 4.0
    candidate_capacity: 10
    excitation_scale: 1.0
    human_cost_scale: 1.0
    switch_fee_scale: 1.0
  dtype: float32
  device: cpu
  max_reported_incidents: 8
  microstep: eager
eval:
  paths: 4096
  seed: 2024
  starts:
  - ai_start
  - human_start
  progress: false
  max_invalid_fraction: 0.0
  dev_paths: 1024
  dev_seed: 1
  dev_interval: 786432
algo:
  name: hawkes_ppo
  label: Hawkes-PPO
  learner: ppo
  filters: true
  reward_scale: 50.0
  rollout_decisions: 32
  minibatch_size: 4096
  actor_lr: 0.0003
  critic_lr: 0.0005
  lr_decay_start: 3932160
  lr_decay_end: 11796480
  lr_final_factor: 0.1
  clip_epsilon: 0.2
  entropy_coeff: 0.003
  critic_coeff: 0.5
  gamma: 1.0
  lmbda: 0.95
  standardize_advantage: true
  epochs: 4
  actor_max_grad_norm: 1.0
  critic_max_grad_norm: 5.0
model:
  hidden:
  - 128
  - 128
  activation: silu
  hidden_gain: 1.4142135623730951
  actor_output_gain: 0.01
  value_output_gain: 1.0
  log_std_init: -0.7
  log_std_min: -5.0
  log_std_max: 1.0
  action_init: 0.5
  effort_init: 0.5
  switch_rate_init: 0.1
collector:
  envs: 1024
  total_transitions: 15728640
logger:
  backend: csv
  project: oversight_rl
  mode: offline
  entity: null
  group: null
  tags: []
report:
  figures: true
  benchmarks:
  - pure_ai
  compare: []
  path_start: ai_start
  path_candidates: 64
seed: 0
resume: auto
stop_after_transitions: null
checkpoint_interval: 786432
log_interval: 32768
progress: false
threads: 1
kernel_threads: null
