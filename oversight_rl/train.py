"""Command line: train a learner, select its checkpoint, evaluate it and write its report.

    python -m oversight_rl.train                                  # Hawkes-PPO, paper budget
    python -m oversight_rl.train algo=ppo                         # PPO without filters
    python -m oversight_rl.train experiment=smoke                 # a first look (seconds)
    python -m oversight_rl.train logger=wandb                     # also W&B (offline)
    python -m oversight_rl.train resume=outputs/train/hawkes_ppo/<date>   # continue a run

The run folder is Hydra's output directory (or the resumed run's folder); what it receives is
listed in :mod:`oversight_rl.training.run`. Ctrl-C (exit code 130) and SIGTERM (143) stop at the
end of the round with one line saying where and how to resume; see :mod:`oversight_rl.runs.cli` for
errors.
"""

from __future__ import annotations

if __name__ == "__main__":  # before the imports below, which take seconds
    from oversight_rl.common.console import starting

    starting("train")

from oversight_rl.app.command import hydra_command
from oversight_rl.training.run import train

main = hydra_command("train", train)


if __name__ == "__main__":
    main()
