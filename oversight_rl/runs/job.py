"""The Hydra job that runs the current command, read once when its task function starts and
forgotten when it ends.

Hydra keeps its last job's settings in a global (``HydraConfig``) after the job has ended; a
library call later in the same process (``train(cfg, run_dir)`` after a Hydra command) must not
take that job's overrides, folder or mode for its own. :func:`running` reads the global while
it is live (the entry point of a Hydra command calls it) and :func:`current` is what everything
else reads: None outside a command's Hydra job.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class HydraJob:
    """What the live Hydra job says of itself."""

    name: str  # the command (train, evaluate, solve)
    output_dir: Path  # the run folder
    hydra_dir: Path  # its output subfolder (.hydra, .hydra/resume-<date>, ...)
    overrides: tuple[str, ...]  # the command line's overrides
    choices: dict[str, str]  # the group choices (algo: hawkes_ppo, ...)
    multirun: bool  # one job of a multirun


_current: list[HydraJob] = []


def _live() -> HydraJob | None:
    """The job from Hydra's global, None when Hydra has none."""
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        if not HydraConfig.initialized():
            return None
        hc = HydraConfig.get()
        out = Path(hc.runtime.output_dir)
        return HydraJob(
            name=hc.job.name, output_dir=out, hydra_dir=out / (hc.output_subdir or ".hydra"),
            overrides=tuple(hc.overrides.task), choices=dict(hc.runtime.choices),
            multirun=hc.mode == RunMode.MULTIRUN,
        )
    except Exception:  # noqa: BLE001 - no Hydra job (or one without a run folder)
        return None


@contextlib.contextmanager
def running(hydra_task: bool) -> Iterator[HydraJob | None]:
    """While inside, :func:`current` is the Hydra job that called the task function
    (``hydra_task``: the function was called by Hydra with its config), else None."""
    job = _live() if hydra_task else None
    outer = list(_current)
    _current[:] = [job] if job is not None else []
    try:
        yield job
    finally:
        _current[:] = outer


def current() -> HydraJob | None:
    """The Hydra job of the command that runs now, None outside one (a library call)."""
    return _current[0] if _current else None
