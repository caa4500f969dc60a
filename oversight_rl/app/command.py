"""A Hydra command's ``main``: the project's schemas registered, Hydra's job with the command's
config, Hydra's own mistakes and the command's errors on one line (:mod:`oversight_rl.runs.cli`)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from oversight_rl.app.store import register_configs
from oversight_rl.runs.cli import entry_point, hydra_errors


def hydra_command(config_name: str, task: Callable[[DictConfig, Path], Any]) -> Callable[[], None]:
    """The ``main`` of a command that runs ``task(cfg, run_dir)`` on the composed config
    ``conf/<config_name>.yaml``, in the run folder Hydra made for it."""
    register_configs()

    def main(cfg: DictConfig) -> None:
        task(cfg, Path(HydraConfig.get().runtime.output_dir))

    main.__doc__ = task.__doc__
    return hydra_errors(hydra.main(version_base="1.3", config_path="pkg://oversight_rl.conf",
                                   config_name=config_name)(entry_point(main)))
