"""Command line: evaluate a policy on common-noise paths and write its summary.

    python -m oversight_rl.evaluate policy=pure_ai
    python -m oversight_rl.evaluate policy=constant policy.action=0.3 eval.paths=1024
    python -m oversight_rl.evaluate --multirun policy=constant env.params.excitation_scale=0.5,1,1.5
    python -m oversight_rl.evaluate checkpoint=outputs/train/hawkes_ppo/<date>   # a trained policy

The run folder (Hydra's output directory) receives ``summary.json`` (per start), ``table.md``
and ``run_info.json`` (seed, versions, commit, wall time); ``.hydra/`` holds the composed config.
"""

from __future__ import annotations

import time
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.utils import instantiate
from omegaconf import DictConfig

from oversight_rl.config import check_eval_config, model_params, register_configs, torch_dtype
from oversight_rl.evaluation import Evaluator
from oversight_rl.run_folder import run_metadata, write_json
from oversight_rl.stats import format_table

register_configs()


def evaluate(cfg: DictConfig, run_dir: Path) -> dict:
    """Evaluate the configured policy and write the run folder; returns the summary."""
    check_eval_config(cfg.eval)
    if cfg.get("threads"):
        torch.set_num_threads(int(cfg.threads))
    params = model_params(cfg.env)
    if cfg.get("checkpoint"):
        from oversight_rl.training.checkpoint import load_policy  # training stack only if needed

        policy = load_policy(cfg.checkpoint)
    else:
        policy = instantiate(cfg.policy)
    evaluator = Evaluator(
        params,
        paths=cfg.eval.paths,
        seed=cfg.eval.seed,
        starts=list(cfg.eval.starts),
        filters=getattr(policy, "filters", True),
        dtype=torch_dtype(cfg.env.dtype),
        device=cfg.env.device,
        max_reported_incidents=cfg.env.max_reported_incidents,
        progress=cfg.eval.progress,
    )
    start = time.perf_counter()
    summary = evaluator.summarise(evaluator.run(policy))
    wall = time.perf_counter() - start
    table = format_table({f"{policy!r} / {s}": v for s, v in summary.items()}, markdown=True)
    print(f"\n{policy!r}: {cfg.eval.paths} common-noise paths per start, seed {cfg.eval.seed}\n")
    print(format_table({s: v for s, v in summary.items()}))
    run_dir.mkdir(parents=True, exist_ok=True)
    write_json(run_dir / "summary.json", summary)
    (run_dir / "table.md").write_text(table + "\n")
    write_json(run_dir / "run_info.json", run_metadata(cfg.eval.seed, wall_time_s=wall))
    print(f"\nwrote {run_dir / 'summary.json'} ({wall:.1f} s)")
    return summary


@hydra.main(version_base="1.3", config_path="pkg://oversight_rl.conf", config_name="evaluate")
def main(cfg: DictConfig) -> None:
    evaluate(cfg, Path(HydraConfig.get().runtime.output_dir))


if __name__ == "__main__":
    main()
