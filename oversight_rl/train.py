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

from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from oversight_rl.app.store import register_configs
from oversight_rl.runs.cli import entry_point, hydra_errors
from oversight_rl.training.run import train

register_configs()


@hydra_errors
@hydra.main(version_base="1.3", config_path="pkg://oversight_rl.conf", config_name="train")
@entry_point
def main(cfg: DictConfig) -> None:
    train(cfg, Path(HydraConfig.get().runtime.output_dir))


if __name__ == "__main__":
    main()
