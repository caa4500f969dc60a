"""The training loop every learner shares: collect, update, evaluate, select, checkpoint, log.

:class:`Trainer` alternates :meth:`RolloutCollector.rollout` and ``learner.update`` until the
budget is spent. Every ``dev_interval`` transitions (and after the last rollout) it evaluates
the learner's deterministic policy on the development paths and keeps the checkpoint with the
best equal-weight mean of the start values. After every ``checkpoint_every_rollouts`` rollouts
it writes a resumable checkpoint, so that a run stopped after rollout ``k`` and resumed is
identical, bit for bit, to an uninterrupted one (the development evaluation runs under
``torch.random.fork_rng``, so it never moves the training RNG). A progress bar shows
transitions, rate, ETA and the latest development value; metrics go to the run's logger under
``train/``, ``eval/`` and ``time/``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from tqdm.auto import tqdm

from oversight_rl.algorithms.base import Learner
from oversight_rl.analysis.evaluator import Evaluator
from oversight_rl.training.checkpoint import save_checkpoint
from oversight_rl.training.collector import RolloutCollector
from oversight_rl.training.loggers import MetricLogger

TIMERS = ("simulation", "policy", "update", "dev_eval", "checkpoint")


@dataclass
class LoopState:
    """Where the loop stands (saved in every checkpoint)."""

    rollouts: int = 0
    transitions: int = 0
    next_dev: int = 0
    best_value: float = float("-inf")
    best_transitions: int = -1
    dev_history: list[dict[str, float]] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=lambda: dict.fromkeys(TIMERS, 0.0))


@dataclass
class TrainResult:
    """What a (possibly stopped) training run produced."""

    state: LoopState
    best_checkpoint: Path
    last_checkpoint: Path
    stopped: bool


def dev_value(summary: dict[str, dict]) -> float:
    """The selection criterion: the equal-weight mean of the starts' mean objectives."""
    return sum(s["objective"]["mean"] for s in summary.values()) / len(summary)


class Trainer:
    """Runs a learner for a budget of rollouts.

    Args:
        learner: the learner (see :class:`~oversight_rl.algorithms.base.Learner`).
        collector: collects rollouts with ``learner.collection_policy``.
        dev_evaluator: the development evaluator (its seed and paths select the checkpoint).
        logger: the metric sink.
        run_dir: the run folder (checkpoints go to ``run_dir/checkpoints``).
        rollouts: the budget in rollouts.
        dev_interval: transitions between development evaluations.
        checkpoint_every: rollouts between ``last.pt`` checkpoints.
        header: entries stored in every checkpoint besides the loop's own (the composed config,
            observation size, control bounds).
        progress: show the progress bar.
    """

    def __init__(
        self,
        learner: Learner,
        collector: RolloutCollector,
        dev_evaluator: Evaluator,
        logger: MetricLogger,
        run_dir: Path,
        rollouts: int,
        dev_interval: int,
        checkpoint_every: int = 1,
        header: dict[str, Any] | None = None,
        progress: bool = True,
    ) -> None:
        self.learner, self.collector, self.dev_evaluator, self.logger = (
            learner,
            collector,
            dev_evaluator,
            logger,
        )
        self.run_dir = Path(run_dir)
        self.rollouts, self.dev_interval = int(rollouts), int(dev_interval)
        self.checkpoint_every, self.header, self.progress = (
            int(checkpoint_every),
            header or {},
            progress,
        )
        self.state = LoopState(next_dev=self.dev_interval)
        self.best_path = self.run_dir / "checkpoints" / "best.pt"
        self.last_path = self.run_dir / "checkpoints" / "last.pt"

    # ------------------------------------------------------------------ checkpoints
    def checkpoint(self) -> dict[str, Any]:
        """The full resumable state."""
        return {
            **self.header,
            "learner": self.learner.state_dict(),
            "collector": self.collector.state_dict(),
            "loop": {**vars(self.state), "collector_seconds": dict(self.collector.seconds)},
            "rng": {"torch": torch.get_rng_state()},
        }

    def restore(self, checkpoint: dict[str, Any]) -> None:
        """Continue from :meth:`checkpoint` (same config)."""
        self.learner.load_state_dict(checkpoint["learner"])
        self.collector.load_state_dict(checkpoint["collector"])
        loop = dict(checkpoint["loop"])
        self.collector.seconds = dict(loop.pop("collector_seconds"))
        self.state = LoopState(**loop)
        torch.set_rng_state(checkpoint["rng"]["torch"])

    def _save(self, path: Path) -> None:
        t0 = time.perf_counter()
        save_checkpoint(path, self.checkpoint())
        self.state.seconds["checkpoint"] += time.perf_counter() - t0

    # ------------------------------------------------------------------ the loop
    def run(self, stop_after: int | None = None) -> TrainResult:
        """Train until the budget is spent (or until ``stop_after`` rollouts in total)."""
        size = self.collector.batch_size * self.collector.decisions
        bar = tqdm(
            total=self.rollouts * size,
            initial=self.state.transitions,
            unit="transition",
            unit_scale=True,
            dynamic_ncols=True,
            disable=not self.progress,
            desc="train",
        )
        if self.state.best_transitions >= 0:
            bar.set_postfix(
                dev=f"{self.state.dev_history[-1]['value']:.4g}",
                best=f"{self.state.best_value:.4g}",
            )
        stopped = False
        while self.state.rollouts < self.rollouts:
            if stop_after is not None and self.state.rollouts >= stop_after:
                stopped = True
                break
            self._rollout()
            bar.update(size)
            last = self.state.rollouts == self.rollouts
            if self.state.transitions >= self.state.next_dev or last:
                value = self._develop()
                bar.set_postfix(dev=f"{value:.4g}", best=f"{self.state.best_value:.4g}")
            if (
                last
                or self.state.rollouts % self.checkpoint_every == 0
                or (stop_after is not None and self.state.rollouts >= stop_after)
            ):
                self._save(self.last_path)
        bar.close()
        return TrainResult(self.state, self.best_path, self.last_path, stopped)

    def _rollout(self) -> None:
        s = self.state
        sim0, pol0 = self.collector.seconds["simulation"], self.collector.seconds["policy"]
        data, stats = self.collector.rollout()
        t0 = time.perf_counter()
        metrics = self.learner.update(data, s.transitions)
        update = time.perf_counter() - t0
        s.transitions += data.numel()
        s.rollouts += 1
        s.seconds["simulation"] = self.collector.seconds["simulation"]
        s.seconds["policy"] = self.collector.seconds["policy"]
        s.seconds["update"] += update
        rollout_seconds = {
            "simulation": self.collector.seconds["simulation"] - sim0,
            "policy": self.collector.seconds["policy"] - pol0,
            "update": update,
        }
        self.logger.log(
            {
                **{f"train/{k}": v for k, v in {**stats, **metrics}.items()},
                "train/rollouts": s.rollouts,
                **{f"time/rollout_{k}": v for k, v in rollout_seconds.items()},
                **{f"time/{k}": v for k, v in s.seconds.items()},
            },
            step=s.transitions,
        )

    def _develop(self) -> float:
        """Development evaluation; saves ``best.pt`` on improvement. Returns the value."""
        s = self.state
        t0 = time.perf_counter()
        policy = self.learner.deploy_policy()
        with torch.random.fork_rng(devices=[]):
            summary = self.dev_evaluator.summarise(self.dev_evaluator.run(policy))
        value = dev_value(summary)
        s.seconds["dev_eval"] += time.perf_counter() - t0
        while s.next_dev <= s.transitions:
            s.next_dev += self.dev_interval
        record = {"transitions": s.transitions, "value": value}
        metrics = {"eval/objective": value}
        for start, stats in summary.items():
            record[start] = stats["objective"]["mean"]
            metrics[f"eval/objective_{start}"] = stats["objective"]["mean"]
            metrics[f"eval/human_time_pct_{start}"] = stats["human_time_pct"]["mean"]
            metrics[f"eval/switches_{start}"] = stats["switches"]["mean"]
            metrics[f"eval/invalid_paths_{start}"] = stats["invalid_paths"]
        s.dev_history.append(record)
        improved = value > s.best_value
        if improved:
            s.best_value, s.best_transitions = value, s.transitions
        metrics["eval/best_objective"] = s.best_value
        self.logger.log(metrics, step=s.transitions)
        if improved:
            self._save(self.best_path)
        return value
