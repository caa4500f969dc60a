"""The Hydra ConfigStore: every config group's schema, registered in one place.

Each schema is a dataclass that lives beside what it configures (``EnvConfig`` in
:mod:`oversight_rl.envs.factory`, ``EvalConfig`` in :mod:`oversight_rl.analysis.evaluator`, the
training groups in :mod:`oversight_rl.training.config`, the solver's in
:mod:`oversight_rl.dgm.config`). Defaults live in the dataclasses; the yaml files under
``conf/`` hold only choices. Hydra and OmegaConf check keys and types (structured configs);
each dataclass checks ranges in ``__post_init__`` when the entry point turns its node into an
object with ``OmegaConf.to_object``.
"""

from __future__ import annotations

from pathlib import Path

from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

from oversight_rl.analysis.evaluator import EvalConfig
from oversight_rl.envs.factory import EnvConfig

AUTO = "auto"  # resume=auto: continue, skip or start the run in the job's own folder


def resume_folder(resume: str | None, fresh: str) -> str:
    """Hydra's run folder: a resumed run's own folder (``resume`` is a run folder or one of its
    checkpoint files), else ``fresh`` (also for ``resume=auto``, which works in the job's
    folder)."""
    if not resume or resume == AUTO:
        return fresh
    path = Path(resume)
    if path.suffix == ".pt" and path.parent.name == "checkpoints":
        path = path.parent.parent
    return str(path)


def resume_subdir(resume: str | None, stamp: str, output_dir: str | None = None) -> str:
    """Hydra's output subfolder: ``.hydra``, or ``.hydra/resume-<stamp>`` for a resumed run (so
    that the composed config of the run's start stays as it was). With ``resume=auto``, a run
    resumes when ``output_dir`` already holds a checkpoint or a finished run."""
    if resume == AUTO:
        folder = Path(output_dir or ".")
        resume = (folder / "checkpoints" / "last.pt").exists() or (
            folder / "run_info.json").exists()
    return f".hydra/resume-{stamp}" if resume else ".hydra"


def evaluated_name(checkpoint: str | None, policy: str) -> str:
    """The folder name of an evaluation: ``checkpoint`` for a trained policy, else the policy."""
    return "checkpoint" if checkpoint else policy


RESOLVERS = {
    "oversight_rl.resume_folder": resume_folder,
    "oversight_rl.resume_subdir": resume_subdir,
    "oversight_rl.evaluated_name": evaluated_name,
}


def register_configs() -> None:
    """Register the schemas of every group of ``train``, ``evaluate`` and ``solve``, and the
    resolvers their run folders use."""
    for name, resolver in RESOLVERS.items():
        if not OmegaConf.has_resolver(name):
            OmegaConf.register_new_resolver(name, resolver)
    from oversight_rl.dgm.config import BenchmarkConfig, SolveConfig
    from oversight_rl.training.config import training_schemas

    cs = ConfigStore.instance()
    cs.store(group="env", name="baseline", node=EnvConfig)
    cs.store(group="eval", name="default", node=EvalConfig)
    for group, name, node in training_schemas():
        cs.store(group=group, name=name, node=node)
    cs.store(group="benchmark", name="schema", node=BenchmarkConfig)
    cs.store(group="solve", name="default", node=SolveConfig)
