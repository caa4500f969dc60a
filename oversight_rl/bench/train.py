"""Wall-clock of training at the configured settings, and its extrapolation to the full budget.

    python -m oversight_rl.bench.train [--rounds N] [--threads N|auto] [--dev] [overrides...]

(also ``python -m oversight_rl.bench train``; ``--threads`` defaults to the config's ``threads``.)

Builds the training stack of ``python -m oversight_rl.train`` (paper settings unless Hydra
overrides say otherwise, e.g. ``algo=sac``), runs the untimed warm-up rounds (one round for PPO;
the ``algo.warmup_steps`` uniform vector steps plus one for the off-policy learners), then
``--rounds`` timed update rounds (default: 3 rollouts for PPO, 30 vector steps off-policy), and
reports the median split of a round into simulation (env steps and resets), policy inference
and updates (PPO: GAE and minibatch steps; off-policy: replay writes, sampling, the minibatch
steps and the Polyak updates). For the off-policy learners it also times replay sampling and
target updates on their own. With ``--dev`` it also times one development evaluation. It then
extrapolates the budget: rounds x per-round time (the warm-up rounds at their simulation and
policy time only) + development evaluations x their time (+ the final evaluation, estimated as
``eval.paths / eval.dev_paths`` development evaluations for the policy and half that for the
pure-AI benchmark) + checkpoints.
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
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import open_dict

from oversight_rl.algorithms import LEARNERS
from oversight_rl.app.store import register_configs
from oversight_rl.common.checks import check_range, check_writable
from oversight_rl.physics import compiled
from oversight_rl.physics.threads import threads_argument, use_threads
from oversight_rl.runs.cli import check_added_keys
from oversight_rl.training.build import build
from oversight_rl.training.config import check_train_config


def _timed_round(trainer, transitions: int) -> dict[str, float]:
    collector, learner = trainer.collector, trainer.learner
    learner.before_collect(transitions, trainer.total)
    sim0, pol0 = collector.seconds["simulation"], collector.seconds["policy"]
    t0 = time.perf_counter()
    data, _ = collector.rollout()
    t1 = time.perf_counter()
    learner.update(data, transitions)
    t2 = time.perf_counter()
    simulation = collector.seconds["simulation"] - sim0
    policy = collector.seconds["policy"] - pol0
    return {
        "simulation": simulation,
        "policy": policy,
        "collection_other": (t1 - t0) - simulation - policy,
        "update": t2 - t1,
        "total": t2 - t0,
    }


def _median_seconds(fn, repeats: int = 20) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=None)
    parser.add_argument("--threads", type=threads_argument, default=None)
    parser.add_argument("--dev", action="store_true", help="also time one development evaluation")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args(argv)
    if args.rounds is not None:
        check_range("--rounds", args.rounds, 1, integer=True)
    check_writable("--json", args.json)  # before the timing, not after it
    register_configs()
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        cfg = compose(config_name="train", overrides=["progress=false", *args.overrides],
                      return_hydra_config=True)
    parsed = OverridesParser.create().parse_overrides(args.overrides)
    check_added_keys(cfg, parsed, set(cfg.hydra.runtime.choices), "bench train")
    with open_dict(cfg):
        del cfg["hydra"]
    settings = check_train_config(cfg)
    use_threads(args.threads or settings.threads, settings.kernel_threads)
    algo = settings.algo
    on_policy = LEARNERS[algo.learner][1].on_policy
    rounds = args.rounds or (3 if on_policy else 30)
    warmup = 1 if on_policy else algo.warmup_steps + 1
    with tempfile.TemporaryDirectory() as tmp:
        trainer, _ = build(cfg, settings, Path(tmp), None)
        size, learner = trainer.round_size, trainer.learner
        warm = [_timed_round(trainer, k * size) for k in range(warmup)]
        timed = [_timed_round(trainer, (warmup + k) * size) for k in range(rounds)]
        per_round = {k: statistics.median(r[k] for r in timed) for k in timed[0]}
        parts = {}
        if not on_policy:
            parts["replay_sample"] = _median_seconds(learner.buffer.sample)
            parts["target_update"] = _median_seconds(learner.target_updater.step)
            parts["updates_per_round"] = algo.updates_per_step * algo.rollout_decisions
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
    n_rounds = c.total_transitions // size
    n_warm = 0 if on_policy else algo.warmup_steps
    warm_round = statistics.median(r["simulation"] + r["policy"] for r in warm[:n_warm] or warm)
    n_dev = -(-c.total_transitions // e.dev_interval)
    estimate = {
        "training_rounds": (n_rounds - n_warm) * per_round["total"] + n_warm * warm_round,
        "checkpoints": c.total_transitions / settings.checkpoint_interval * checkpoint_seconds,
    }
    if dev_seconds is not None:
        estimate["dev_evaluations"] = n_dev * dev_seconds
        estimate["final_evaluation"] = 1.5 * dev_seconds * e.paths / e.dev_paths
    estimate["total"] = sum(estimate.values())
    out = {
        "settings": {
            "algo": algo.name,
            "envs": c.envs,
            "rollout_decisions": algo.rollout_decisions,
            "rounds": n_rounds,
            "minibatch_size": algo.minibatch_size,
            "threads": torch.get_num_threads(),
            "kernel_threads": compiled.threads_if_loaded(),
            "dev_evaluations": n_dev,
        },
        "per_round_s": per_round,
        "off_policy_parts_s": parts or None,
        "rounds_s": timed,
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
