hydra:
  run:
    dir: outputs/reports/network/benchmarks/dev/N2_m1_c0.5/index_lambda1.625_threshold0
  sweep:
    dir: ${oversight_rl.unique_folder:outputs/multirun/evaluate/${now:%Y-%m-%d_%H-%M-%S}}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  launcher:
    _target_: hydra._internal.core_plugins.basic_launcher.BasicLauncher
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params: null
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


      ${oversight_rl.config_groups:}


      == Config ==

      Override anything in the config (foo.bar=value); a key that no schema knows
      is an error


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
  mode: RUN
  searchpath: []
  callbacks:
    sweep_folder:
      _target_: oversight_rl.runs.folder.SweepFolderCheck
  output_subdir: ${oversight_rl.output_subdir:null,${now:%Y-%m-%d_%H-%M-%S},${hydra:runtime.output_dir}}
  overrides:
    hydra:
    - hydra.run.dir=outputs/reports/network/benchmarks/dev/N2_m1_c0.5/index_lambda1.625_threshold0
    - hydra.mode=RUN
    task:
    - env=network
    - env.agents=2
    - env.supervisors=1
    - env.coupling=0.5
    - policy=index
    - policy.oracle=outputs/reports/network/oracles/human_cost_1.5
    - policy.threshold=0
    - eval.paths=256
    - eval.seed=1
    - eval.progress=false
    - threads=1
  job:
    name: evaluate
    chdir: false
    override_dirname: env.agents=2,env.coupling=0.5,env.supervisors=1,env=network,eval.paths=256,eval.progress=false,eval.seed=1,policy.oracle=outputs/reports/network/oracles/human_cost_1.5,policy.threshold=0,policy=index,threads=1
    id: ???
    num: ???
    config_name: evaluate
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
    cwd: /tmp/benchtree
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
    output_dir: /tmp/benchtree/outputs/reports/network/benchmarks/dev/N2_m1_c0.5/index_lambda1.625_threshold0
    choices:
      policy: index
      eval: default
      env: network
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: basic
      hydra/output: default
  verbose: false
