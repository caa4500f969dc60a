"""The Hydra ConfigStore: every config group's schema, registered in one place.

Each schema is a dataclass that lives beside what it configures (``EnvConfig`` in
:mod:`oversight_rl.envs.factory`, ``EvalConfig`` in :mod:`oversight_rl.evaluation.evaluator`, the
training groups in :mod:`oversight_rl.training.config`, the solver's in
:mod:`oversight_rl.dgm.config`). Defaults live in the dataclasses; the yaml files under
``conf/`` hold only choices. Hydra and OmegaConf check keys and types (structured configs);
each dataclass checks ranges in ``__post_init__`` when the entry point turns its node into an
object with ``OmegaConf.to_object``.
"""

from __future__ import annotations

from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

from oversight_rl.analysis.maps import MapConfig
from oversight_rl.envs.factory import EnvConfig
from oversight_rl.evaluation.evaluator import EvalConfig
from oversight_rl.runs.folder import RESOLVERS

# the schemas that the yaml files of a group extend (``- /schema/algo/ppo@_here_``) live in
# their own groups, so that ``algo=ppo_schema`` is no option and ``--help`` does not list them
SCHEMAS = "schema"


def config_groups() -> str:
    """The groups of the running command with their options, one line each, for ``--help``
    (Hydra's own list would show every group of every command and the schemas)."""
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.hydra_config import HydraConfig

    loader = GlobalHydra.instance().config_loader()
    groups = [g for g in HydraConfig.get().runtime.choices
              if not g.startswith(("hydra/", f"{SCHEMAS}/"))]
    lines = [f"{g}: {', '.join(sorted(loader.get_group_options(g)))}"
             for g in sorted({*groups, "hydra/launcher"})]
    return "\n".join(lines)


def register_configs() -> None:
    """Register the schemas of every group of ``train``, ``evaluate``, ``solve`` and
    ``calibrate``, and the resolvers their run folders use (:mod:`oversight_rl.runs.folder`)."""
    for name, resolver in RESOLVERS.items():
        if not OmegaConf.has_resolver(name):
            OmegaConf.register_new_resolver(name, resolver, use_cache=True)  # one folder a run
    if not OmegaConf.has_resolver("oversight_rl.config_groups"):
        OmegaConf.register_new_resolver("oversight_rl.config_groups", config_groups)
    from oversight_rl.calibration.fit import CalibrationConfig
    from oversight_rl.dgm.config import BenchmarkConfig, SolveConfig
    from oversight_rl.training.config import training_schemas

    cs = ConfigStore.instance()
    cs.store(group="env", name="baseline", node=EnvConfig)
    cs.store(group="eval", name="default", node=EvalConfig)
    for group, name, node in training_schemas():
        if name.endswith("_schema"):  # what a group's yaml files extend, not an option of it
            cs.store(group=f"{SCHEMAS}/{group}", name=name.removesuffix("_schema"), node=node)
        else:
            cs.store(group=group, name=name, node=node)
    cs.store(group=f"{SCHEMAS}/benchmark", name="benchmark", node=BenchmarkConfig)
    cs.store(group="solve", name="default", node=SolveConfig)
    cs.store(group="maps", name="default", node=MapConfig)
    cs.store(group="calibration", name="default", node=CalibrationConfig)
