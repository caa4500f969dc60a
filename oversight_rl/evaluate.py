"""Command line: evaluate a policy on common-noise paths and write its summary.

    python -m oversight_rl.evaluate policy=pure_ai
    python -m oversight_rl.evaluate policy=constant policy.action=0.3 eval.paths=1024
    python -m oversight_rl.evaluate --multirun policy=constant env.params.excitation_scale=0.5,1,1.5
    python -m oversight_rl.evaluate checkpoint=outputs/train/hawkes_ppo/<date>   # a trained policy
    python -m oversight_rl.evaluate env=network env.agents=2 policy=index \
        policy.oracle=outputs/reports/oracle                               # a network of agents

A network (``env.agents > 1``, or a policy that acts on networks only: ``static``, ``index``)
is evaluated by :class:`~oversight_rl.evaluation.evaluator.NetworkEvaluator`: the summary holds
the network's statistics and every agent's (docs/model.md section 11.7).

The run folder (Hydra's output directory, a new one for each run) receives ``summary.json``
(what ran, then each start), ``table.md`` and ``run_info.json`` (method, seed, versions, commit,
wall time); ``.hydra/`` holds the composed config.
"""

from __future__ import annotations

if __name__ == "__main__":  # before the imports below, which take seconds
    from oversight_rl.common.console import starting

    starting("evaluate")

import dataclasses
import logging
import time
from pathlib import Path

from hydra.utils import instantiate
from omegaconf import DictConfig

from oversight_rl.app.command import hydra_command
from oversight_rl.common.checks import structured
from oversight_rl.envs.factory import EnvConfig, EnvSpec
from oversight_rl.envs.policy import as_policy
from oversight_rl.envs.resources import check_memory
from oversight_rl.evaluation.evaluator import EvalConfig, Evaluator, NetworkEvaluator
from oversight_rl.evaluation.stats import format_network_table, format_table
from oversight_rl.physics.configurations import configuration_label
from oversight_rl.physics.threads import use_threads
from oversight_rl.runs.finish import finish
from oversight_rl.runs.folder import announce, claim

log = logging.getLogger(__name__)


def evaluate(cfg: DictConfig, run_dir: Path) -> dict:
    """Evaluate the configured policy and write the run folder (refused if it holds another
    run); returns the summary."""
    claim(run_dir)
    settings: EvalConfig = structured(EvalConfig, cfg.eval, "eval")
    spec = EnvSpec.from_config(structured(EnvConfig, cfg.env, "env"))
    check_memory(spec.params, settings.paths * len(settings.starts), "eval.paths", spec.dtype)
    use_threads(cfg.get("threads"), cfg.get("kernel_threads"))
    if cfg.get("checkpoint"):
        from oversight_rl.training.checkpoint import load_policy  # training stack only if needed

        policy = load_policy(cfg.checkpoint)
    else:
        policy = as_policy(instantiate(cfg.policy))
    network = spec.network.agents > 1 or "single" not in policy.envs
    evaluator = (NetworkEvaluator if network else Evaluator)(
        spec,
        paths=settings.paths,
        seed=settings.seed,
        starts=list(settings.starts),
        filters=policy.filters,
        progress=settings.progress,
    )
    evaluator.check_policy(policy)  # a policy that does not fit is refused before the start
    announce(run_dir, f"evaluate {policy!r}")
    start = time.perf_counter()
    records = evaluator.run(policy)
    summary = evaluator.summarise(records)
    wall = time.perf_counter() - start
    if network:
        table = format_network_table({f"{policy!r} / {s}": v for s, v in summary.items()})
        log.info("%r on %s: %d common-noise paths per start, seed %d\n%s", policy,
                 spec.network, settings.paths, settings.seed, table)
        extra = {"network": dataclasses.asdict(spec.network)}
    else:
        table = format_table({f"{policy!r} / {s}": v for s, v in summary.items()}, markdown=True)
        log.info("%r: %d common-noise paths per start, seed %d\n%s", policy, settings.paths,
                 settings.seed, format_table({s: v for s, v in summary.items()}))
        extra = {}
    run_dir.mkdir(parents=True, exist_ok=True)
    # "method" labels the run in a comparison (python -m oversight_rl.compare)
    finish(run_dir, summary, settings.max_invalid_fraction, table, seed=settings.seed,
           method=policy.label,
           configuration=configuration_label(spec.params), wall_time_s=wall,
           paths=records if settings.save_paths else None, **extra)
    return summary


main = hydra_command("evaluate", evaluate)


if __name__ == "__main__":
    main()
