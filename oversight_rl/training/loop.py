"""The training loop every learner shares: collect, update, evaluate, select, checkpoint, log.

:class:`Trainer` runs update *rounds* until the budget of transitions is spent: the per-step
hook ``learner.before_collect``, one :meth:`RolloutCollector.rollout` of
``algo.rollout_decisions`` decisions (PPO: a 32-decision rollout; the off-policy learners: one
vector step) and ``learner.update``. Every cadence counts transitions: every ``dev_interval``
transitions (and before the first round and after the last) it evaluates the learner's
deterministic policy on the development paths and writes the policy-only ``best.pt`` when the
equal-weight mean of the start values improves (the initial policy is a candidate too); every
``checkpoint_interval`` transitions (and at the end, a stop or a Ctrl-C) it writes the full
resumable ``last.pt``, so that a run stopped after round ``k`` and resumed is identical, bit for
bit, to an uninterrupted one (the development evaluation runs under ``torch.random.fork_rng``, so it
never moves the training RNG); every ``log_interval`` transitions (whole episodes of every path) it
logs the metrics averaged since the last log. A progress bar shows transitions, rate, the latest
development value and an ETA (:func:`eta_seconds`) that counts the remaining rounds, the remaining
development evaluations and the final evaluation; metrics go to the run's logger under ``train/``,
``eval/`` and ``time/``.

Ctrl-C or SIGTERM during training (an :class:`InterruptGuard` installed by the caller) lets the
current round finish, runs what is due after it (development evaluation, checkpoint), writes
``last.pt`` there and stops with ``TrainResult.interrupted``: a resumable point. A second
signal, or one during a development evaluation that no earlier signal made necessary, raises
``KeyboardInterrupt`` at once; the run then resumes from its last checkpoint.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from tqdm.auto import tqdm

from oversight_rl.algorithms.base import Learner
from oversight_rl.evaluation.evaluator import Evaluator
from oversight_rl.evaluation.stats import headline
from oversight_rl.runs.stop import InterruptGuard
from oversight_rl.training.checkpoint import save_checkpoint
from oversight_rl.training.collector import RolloutCollector
from oversight_rl.training.config import TrainSettings
from oversight_rl.training.eta import eta_seconds, final_eval_seconds, remaining_dev_evals
from oversight_rl.training.loggers import MetricLogger

TIMERS = ("simulation", "policy", "update", "dev_eval", "checkpoint")
log = logging.getLogger(__name__)


@dataclass
class LoopState:
    """Where the loop stands (saved in every checkpoint)."""

    rounds: int = 0
    transitions: int = 0
    next_checkpoint: int = 0
    next_log: int = 0
    next_dev: int = 0
    best_value: float = float("-inf")
    best_transitions: int = -1
    dev_history: list[dict[str, float]] = field(default_factory=list)
    log_sums: dict[str, float] = field(default_factory=dict)  # metrics since the last log
    log_counts: dict[str, int] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=lambda: dict.fromkeys(TIMERS, 0.0))


@dataclass
class TrainResult:
    """What a (possibly stopped) training run produced."""

    state: LoopState
    best_checkpoint: Path
    last_checkpoint: Path
    stopped: bool
    interrupted: bool = False


def dev_value(summary: dict[str, dict]) -> float:
    """The selection criterion: the equal-weight mean of the starts' mean objectives (a
    network's total objective)."""
    return sum(headline(s)["objective"]["mean"] for s in summary.values()) / len(summary)


class Trainer:
    """Runs a learner for a budget of transitions.

    Args:
        learner: the learner (see :class:`~oversight_rl.algorithms.base.Learner`).
        collector: collects rounds with ``learner.collection_policy``.
        dev_evaluator: the development evaluator (its seed and paths select the checkpoint).
        logger: the metric sink.
        run_dir: the run folder (checkpoints go to ``run_dir/checkpoints``).
        settings: the run's settings: the budget (``collector.total_transitions``, a whole
            number of rounds), the cadences (``eval.dev_interval`` transitions between
            development evaluations, ``checkpoint_interval`` between ``last.pt`` checkpoints,
            ``log_episodes`` whole episodes of every path between logged training metrics, so
            that a logged average does not depend on where in the episode it was taken: the
            paths run in lockstep), ``progress``, and for the ETA the final evaluation's
            ``eval.paths`` and ``report.benchmarks``.
        header: entries stored in every checkpoint besides the loop's own (the composed config,
            observation size, control bounds).
    """

    def __init__(
        self,
        learner: Learner,
        collector: RolloutCollector,
        dev_evaluator: Evaluator,
        logger: MetricLogger,
        run_dir: Path,
        settings: TrainSettings,
        header: dict[str, Any] | None = None,
    ) -> None:
        self.learner, self.collector, self.dev_evaluator, self.logger = (
            learner,
            collector,
            dev_evaluator,
            logger,
        )
        self.run_dir = Path(run_dir)
        self.total = int(settings.collector.total_transitions)
        self.round_size = collector.batch_size * collector.decisions
        if self.total % self.round_size:
            raise ValueError(
                f"the budget of {self.total} transitions is not a whole number of rounds of "
                f"{self.round_size}"
            )
        self.dev_interval = int(settings.eval.dev_interval)
        self.checkpoint_interval = int(settings.checkpoint_interval)
        self.log_interval = (settings.log_episodes * collector.batch_size
                             * settings.env.params.decisions_per_episode)
        self.header, self.progress = header or {}, settings.progress
        self.state = LoopState(
            next_dev=self.dev_interval,
            next_checkpoint=self.checkpoint_interval,
            next_log=self.log_interval,
        )
        self.best_path = self.run_dir / "checkpoints" / "best.pt"
        self.last_path = self.run_dir / "checkpoints" / "last.pt"
        self.final_paths = settings.eval.paths
        self.final_benchmarks = len(settings.report.benchmarks)
        self.saved_transitions: int | None = None  # transitions of the latest last.pt
        self._timing = {"train_seconds": 0.0, "train_transitions": 0, "dev_seconds": None}

    # ------------------------------------------------------------------ checkpoints
    def checkpoint(self) -> dict[str, Any]:
        """The full resumable state (``last.pt``)."""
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
        self.saved_transitions = self.state.transitions
        torch.set_rng_state(checkpoint["rng"]["torch"])

    def policy_checkpoint(self) -> dict[str, Any]:
        """What evaluation needs (``best.pt``): the header, the deployed policy's networks and
        where it was selected."""
        s = self.state
        return {
            **self.header,
            "learner": self.learner.policy_state_dict(),
            "selected": {"transitions": s.transitions, "dev_value": s.best_value},
        }

    def _save(self, path: Path) -> None:
        t0 = time.perf_counter()
        save_checkpoint(
            path, self.policy_checkpoint() if path == self.best_path else self.checkpoint()
        )
        self.state.seconds["checkpoint"] += time.perf_counter() - t0
        if path == self.last_path:
            self.saved_transitions = self.state.transitions

    # ------------------------------------------------------------------ progress
    def eta(self) -> float | None:
        """Seconds still needed (training, development evaluations, final evaluation), from
        this session's measured rates; None before the first round."""
        t = self._timing
        if not t["train_transitions"]:
            return None
        per_transition = t["train_seconds"] / t["train_transitions"]
        size, total = self.round_size, self.total
        dev_seconds = t["dev_seconds"]
        if dev_seconds is None:  # none yet: the dev paths at the collection rate (no update)
            s = self.state.seconds
            collect = (s["simulation"] + s["policy"]) / max(self.state.transitions, 1)
            dev = self.dev_evaluator
            dev_seconds = collect * dev.paths * len(dev.starts) * dev.params.decisions_per_episode
        final = (
            final_eval_seconds(dev_seconds, self.final_paths, self.dev_evaluator.paths,
                               self.final_benchmarks)
            if self.final_paths
            else 0.0
        )
        dev_left = remaining_dev_evals(
            self.state.transitions, self.state.next_dev, self.dev_interval, total, size
        )
        return eta_seconds(total - self.state.transitions, per_transition, dev_left,
                           dev_seconds, final)

    def _postfix(self, bar) -> None:
        postfix = {}
        if self.state.dev_history:
            postfix["dev"] = f"{self.state.dev_history[-1]['value']:.4g}"
            postfix["best"] = f"{self.state.best_value:.4g}"
        eta = self.eta()
        postfix["eta"] = "?" if eta is None else tqdm.format_interval(eta)
        bar.set_postfix(postfix, refresh=False)

    # ------------------------------------------------------------------ the loop
    def run(self, stop_after: int | None = None,
            interrupts: InterruptGuard | None = None) -> TrainResult:
        """Train until the budget is spent (or until ``stop_after`` transitions in total);
        ``interrupts``, an entered guard, defers Ctrl-C and SIGTERM to the end of a round."""
        size, s = self.round_size, self.state
        bar = tqdm(
            total=self.total,
            initial=s.transitions,
            unit="transition",
            unit_scale=True,
            dynamic_ncols=True,
            disable=not self.progress,
            desc="train",
            # tqdm's own remaining time counts transitions only: the postfix eta= counts all
            bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}, {rate_fmt}{postfix}]",
        )
        stopped = interrupted = False
        guard = interrupts or InterruptGuard()  # not entered: inert
        guard.deferring = True
        try:
            if not s.dev_history:  # the initial policy is a candidate: a learner that only
                self._develop()  # harms its start reports its start
            self._postfix(bar)
            while s.transitions < self.total:
                if stop_after is not None and s.transitions >= stop_after:
                    stopped = True
                    break
                if guard.requested:
                    interrupted = True
                    if self.saved_transitions != s.transitions:
                        self._save(self.last_path)
                    break
                t0 = time.perf_counter()
                self._round()
                self._timing["train_seconds"] += time.perf_counter() - t0
                self._timing["train_transitions"] += size
                last = s.transitions >= self.total
                if s.transitions >= s.next_log or last:
                    self._log()
                if s.transitions >= s.next_dev or last:
                    # a Ctrl-C during an evaluation that no earlier Ctrl-C asked to finish
                    # stops at once (the run then resumes from its last checkpoint)
                    guard.deferring = guard.requested
                    t0 = time.perf_counter()
                    self._develop()
                    self._timing["dev_seconds"] = time.perf_counter() - t0
                    guard.deferring = True
                due = s.transitions >= s.next_checkpoint
                while s.next_checkpoint <= s.transitions:
                    s.next_checkpoint += self.checkpoint_interval
                if last or due or (stop_after is not None and s.transitions >= stop_after):
                    self._save(self.last_path)
                self._postfix(bar)
                bar.update(size)
            interrupted = interrupted or (guard.requested and s.transitions < self.total)
        finally:
            guard.deferring = False
            bar.close()
        return TrainResult(s, self.best_path, self.last_path, stopped, interrupted)

    def _round(self) -> None:
        """The per-step hook, one collection round and the learner's update."""
        s = self.state
        self.learner.before_collect(s.transitions, self.total)
        sim0, pol0 = self.collector.seconds["simulation"], self.collector.seconds["policy"]
        data, stats = self.collector.rollout()
        t0 = time.perf_counter()
        metrics = self.learner.update(data, s.transitions)
        update = time.perf_counter() - t0
        s.transitions += data.numel()
        s.rounds += 1
        s.seconds["simulation"] = self.collector.seconds["simulation"]
        s.seconds["policy"] = self.collector.seconds["policy"]
        s.seconds["update"] += update
        rows = {
            **{f"train/{k}": v for k, v in {**stats, **metrics}.items()},
            "time/round_simulation": self.collector.seconds["simulation"] - sim0,
            "time/round_policy": self.collector.seconds["policy"] - pol0,
            "time/round_update": update,
        }
        for key, value in rows.items():
            s.log_sums[key] = s.log_sums.get(key, 0.0) + float(value)
            s.log_counts[key] = s.log_counts.get(key, 0) + 1

    def _log(self) -> None:
        """The training metrics averaged over the rounds since the last log."""
        s = self.state
        while s.next_log <= s.transitions:
            s.next_log += self.log_interval
        rows = {k: v / s.log_counts[k] for k, v in s.log_sums.items()}
        rows["train/rounds"] = s.rounds
        rows.update({f"time/{k}": v for k, v in s.seconds.items()})
        self.logger.log(rows, step=s.transitions)
        s.log_sums, s.log_counts = {}, {}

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
            stats = headline(stats)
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
        log.info(
            "development evaluation at %s transitions: %.4f (best %.4f at %s transitions)",
            f"{s.transitions:,}", value, s.best_value, f"{s.best_transitions:,}",
        )
        return value
