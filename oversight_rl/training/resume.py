"""Resuming a training run: its saved config and checkpoint, the overrides it ignores, and
``resume=auto`` (continue, skip or start the run in the job's own folder)."""

from __future__ import annotations

import logging
import shlex
import sys
import warnings
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from oversight_rl.evaluation.summary import read_summary
from oversight_rl.runs.folder import run_of
from oversight_rl.runs.job import current as command_job
from oversight_rl.runs.record import RunRecord
from oversight_rl.training.checkpoint import load_checkpoint, resolve_checkpoint

RESUME_OVERRIDABLE = ("resume", "stop_after_transitions", "progress", "threads", "kernel_threads")
log = logging.getLogger(__name__)


def resume_command(run_dir: Path | str) -> str:
    """The command that continues ``run_dir``, with the interpreter that runs this one."""
    return shlex.join([sys.executable, "-m", "oversight_rl.train", f"resume={run_dir}"])


def _saved_choices(run_dir: Path) -> dict[str, str] | None:
    """The group choices the run was started with (its ``.hydra/hydra.yaml``), if known."""
    path = run_dir / ".hydra" / "hydra.yaml"
    if not path.is_file():
        return None
    choices = OmegaConf.select(OmegaConf.load(path), "hydra.runtime.choices")
    return None if choices is None else dict(choices)


def resume_conflicts(
    cfg: DictConfig,
    saved: dict,
    overrides: list[str],
    choices: dict[str, str] | None = None,
    saved_choices: dict[str, str] | None = None,
) -> list[str]:
    """The command-line overrides of a resume that differ from the run's saved config.

    Args:
        cfg: the composed config of the resume command.
        saved: the run's saved config.
        overrides: the overrides the user typed (Hydra's ``overrides.task``).
        choices: the resume command's group choices (``experiment``: ``smoke``, ...).
        saved_choices: the group choices the run was started with, if known.

    Returns:
        ``key=value`` of each override that the resumed run ignores.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser

    current = OmegaConf.to_container(cfg, resolve=True)
    saved_cfg = OmegaConf.create(saved)
    conflicts = []
    for override in OverridesParser.create().parse_overrides(overrides):
        key = override.key_or_group.lstrip("+~")
        if key.split(".")[0] in (*RESUME_OVERRIDABLE, "hydra"):
            continue
        text = override.input_line or key
        if choices is not None and key in choices:  # a group choice (algo=ppo, experiment=smoke)
            if saved_choices is not None and key in saved_choices:
                if saved_choices[key] != choices[key]:
                    conflicts.append(text)
                continue
            if key not in current:  # a global preset such as experiment: cannot tell
                conflicts.append(text)
                continue
        mine = OmegaConf.select(OmegaConf.create(current), key, default=None)
        theirs = OmegaConf.select(saved_cfg, key, default=None)
        if OmegaConf.is_config(mine):
            mine = OmegaConf.to_container(mine)
        if OmegaConf.is_config(theirs):
            theirs = OmegaConf.to_container(theirs)
        if mine != theirs:
            conflicts.append(text)
    return conflicts


def resume(cfg: DictConfig, overrides: list[str] | None = None) -> tuple[DictConfig, Path, dict]:
    """The saved config, run folder and checkpoint of ``cfg.resume``.

    Warns about the overrides that differ from the saved config (``overrides``: the ones the
    user typed, default those of the current Hydra job; without either, every key of ``cfg``
    that differs).

    Raises:
        ValueError: if ``cfg.resume`` is neither a run folder with a checkpoint nor a
            checkpoint file.
    """
    path = resolve_checkpoint(cfg.resume, "last.pt")
    if not path.is_file():
        where = "does not exist" if not run_of(cfg.resume).exists() else f"has no {path.name}"
        raise ValueError(f"resume={cfg.resume} {where}; allowed: a training run folder with "
                         "checkpoints/last.pt, or a checkpoint file")
    checkpoint = load_checkpoint(path)
    saved = OmegaConf.create(checkpoint["config"])
    run_dir = path.parent.parent
    choices = None
    job = command_job()  # the command's own Hydra job, never one that ended before this call
    if overrides is None and job is not None:
        overrides, choices = list(job.overrides), job.choices
    if overrides is None:
        current = OmegaConf.to_container(cfg, resolve=True)
        ignored = [
            k
            for k in current
            if k not in RESUME_OVERRIDABLE and current[k] != checkpoint["config"].get(k)
        ]
    else:
        ignored = resume_conflicts(cfg, checkpoint["config"], overrides, choices,
                                   _saved_choices(run_dir))
    if ignored:
        warnings.warn(
            f"resume: the run continues with its saved config; {ignored} differ from it and "
            "are ignored",
            UserWarning,
            stacklevel=2,
        )
    for key in RESUME_OVERRIDABLE:
        saved[key] = cfg.get(key)
    return saved, run_dir, checkpoint


def auto_resume(cfg: DictConfig, run_dir: Path) -> tuple[DictConfig, dict | None]:
    """``resume=auto``: the run in ``run_dir`` is skipped when it has finished (its summary is
    returned; an invalid one raises), continues from its last checkpoint when it has one (an
    interrupted, terminated or stopped run), and starts otherwise."""
    record = RunRecord.read(run_dir, "resume=auto")
    if record is not None and record.status == "finished":
        log.info("resume=auto: %s has finished; skipped (resume=%s re-runs its report)",
                 run_dir, run_dir)
        return cfg, read_summary(run_dir, "resume=auto")
    cfg = cfg.copy()
    checkpoint = run_dir / "checkpoints" / "last.pt"
    cfg.resume = str(run_dir) if checkpoint.exists() else None
    log.info("resume=auto: %s", f"continuing {run_dir}" if checkpoint.exists() else "a new run")
    return cfg, None
