"""Wall-clock of training at the configured settings, and its extrapolation to the full budget.

    python -m oversight_rl.training.timing [--rollouts 3] [--threads N] [--dev] [overrides...]

(``--threads`` defaults to the config's ``threads``.)

Builds the training stack of ``python -m oversight_rl.train`` (paper settings unless Hydra
overrides say otherwise, e.g. ``algo=ppo``), runs ``--rollouts`` rollouts after one warm-up
rollout and reports, per rollout, the split into simulation (env steps and resets), policy
inference and updates (GAE and minibatch steps). With ``--dev`` it also times one development
evaluation. It then extrapolates the budget: rollouts x per-rollout time + development
evaluations x their time (+ the final evaluation, estimated as ``eval.paths / eval.dev_paths``
development evaluations for the policy and half that for the pure-AI benchmark).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import torch
from hydra import compose, initialize_config_module

from oversight_rl.config import register_configs
from oversight_rl.training.build import build
from oversight_rl.training.config import check_train_config


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rollouts", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--dev", action="store_true", help="also time one development evaluation")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args(argv)
    register_configs()
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        cfg = compose(config_name="train", overrides=["progress=false", *args.overrides])
    threads = args.threads or cfg.get("threads")
    if threads:
        torch.set_num_threads(int(threads))
    settings = check_train_config(cfg)
    with tempfile.TemporaryDirectory() as tmp:
        trainer, _ = build(cfg, settings, Path(tmp), None)
        collector, learner = trainer.collector, trainer.learner
        rows = []
        for k in range(args.rollouts + 1):  # rollout 0 warms up
            sim0, pol0 = collector.seconds["simulation"], collector.seconds["policy"]
            t0 = time.perf_counter()
            data, _ = collector.rollout()
            t1 = time.perf_counter()
            learner.update(data, k * data.numel())
            t2 = time.perf_counter()
            rows.append(
                {
                    "simulation": collector.seconds["simulation"] - sim0,
                    "policy": collector.seconds["policy"] - pol0,
                    "collection_other": (t1 - t0)
                    - (collector.seconds["simulation"] - sim0)
                    - (collector.seconds["policy"] - pol0),
                    "update": t2 - t1,
                    "total": t2 - t0,
                }
            )
        timed = rows[1:]
        per_rollout = {k: statistics.median(r[k] for r in timed) for k in timed[0]}
        t0 = time.perf_counter()
        trainer._save(trainer.last_path)
        checkpoint_seconds = time.perf_counter() - t0
        checkpoint_bytes = trainer.last_path.stat().st_size
        dev_seconds = None
        if args.dev:
            t0 = time.perf_counter()
            trainer.dev_evaluator.run(learner.deploy_policy())
            dev_seconds = time.perf_counter() - t0
    c, e = settings.collector, settings.eval
    n_dev = -(-c.rollouts * c.rollout_size // e.dev_interval)
    estimate = {
        "training_rollouts": c.rollouts * per_rollout["total"],
        "checkpoints": c.rollouts / settings.checkpoint_every_rollouts * checkpoint_seconds,
    }
    if dev_seconds is not None:
        estimate["dev_evaluations"] = n_dev * dev_seconds
        estimate["final_evaluation"] = 1.5 * dev_seconds * e.paths / e.dev_paths
    estimate["total"] = sum(estimate.values())
    out = {
        "settings": {
            "envs": c.envs,
            "decisions_per_rollout": c.decisions_per_rollout,
            "rollouts": c.rollouts,
            "epochs": settings.algo.epochs,
            "minibatch_size": settings.algo.minibatch_size,
            "algo": settings.algo.name,
            "threads": torch.get_num_threads(),
            "dev_evaluations": n_dev,
        },
        "per_rollout_s": per_rollout,
        "rollouts_s": timed,
        "dev_evaluation_s": dev_seconds,
        "checkpoint_s": checkpoint_seconds,
        "checkpoint_bytes": checkpoint_bytes,
        "extrapolated_s": estimate,
    }
    print(json.dumps(out, indent=2))
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return out


if __name__ == "__main__":
    main()
