"""End-to-end wiring of every learner of the registry: what the collected batch carries into
the loss.

Each single-agent learner of :data:`oversight_rl.algorithms.LEARNERS` (a new one is covered
without editing this file; the network learners' rewards and episode ends at the loss are
tests/test_network_learner.py's) trains for a few rounds through the trainer's own pieces
(:func:`build`: the env, the learner, the :class:`RolloutCollector`, and the trainer's loop,
which calls ``before_collect``, ``rollout`` and ``update``; the learner's replay or segment replay
inside it) on an env of 4 decisions per episode (``env.params.horizon=0.2``), so that most
batches hold episode ends. Two records are kept:

* the truth: every transition as the environment returns it, before the collector keeps its
  keys (``TransformedEnv.step_and_maybe_reset``, which the collector steps with);
* the loss inputs: every top-level call of a TorchRL loss (``LossModule.__call__``: SAC's and
  DDPG's losses, CT-DDPG's, ClipPPOLoss), and every value-estimator call made outside a loss
  (PPO's GAE, which reads the episode ends before the loss sees the advantages).

Each row of a loss input is found in the truth by its observation, its action entries
(``control`` / ``latent`` / ``action``, whichever the batch carries) and, where present, its
next observation, all bit for bit (a row the collector, replay or segment cutting altered
matches nothing and fails). Then, entry by entry wherever the batch carries it:
``("next", "terminated")`` and ``("next", "done")`` are the env's, which are true on exactly
the last decision of an episode (checked on the truth: the next time is the horizon);
``"regime"`` and ``("next", "regime")`` (the next observation's regime, which routes the
bootstrap) are the env's; ``("next", "train_reward")`` is the env's reward divided by 50;
``("next", "running_reward")`` (CT-DDPG) is the sum of the reward components without the
terminal payoff; PPO's ``value_target`` on a terminal row is that row's reward / 50 (GAE does
not bootstrap past the horizon). CT-DDPG's segments are consecutive decisions of one path that
stop at the first terminal decision. Each check must have seen rows that can tell a right wiring
from a wrong one (terminal and non-terminal rows, regime switches, terminal rows with a
reward), so that zeroing, dropping or shifting any of these entries fails the test.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv
from torchrl.objectives import LossModule
from torchrl.objectives.value import ValueEstimatorBase

from oversight_rl.algorithms import LEARNERS
from oversight_rl.algorithms.segments import MASK
from oversight_rl.app.store import register_configs
from oversight_rl.physics.params import REWARD_COMPONENTS
from oversight_rl.training.build import build
from oversight_rl.training.config import check_train_config

register_configs()

REWARD_SCALE = 50.0  # docs/model.md: the losses learn from r / 50
HORIZON = 0.2  # 4 decisions of 0.05 per episode
ENVS = 32
ROUNDS = {True: 2, False: 10}  # on-policy: rollouts of 8 decisions; off-policy: vector steps
# the rows are found by these entries, bit for bit (those the batch carries)
MATCH_KEYS = ("observation", "control", "latent", "action", ("next", "observation"))
TRUTH_KEYS = (
    *MATCH_KEYS, "regime", ("next", "regime"), ("next", "t"), ("next", "reward"),
    ("next", "terminated"), ("next", "done"), ("next", "info", "reward_components"),
)
TERMINAL = REWARD_COMPONENTS.index("terminal_benefit")


# ---------------------------------------------------------------------------------- config
def _algo_choice(learner: str) -> str:
    """The algo choice that trains ``learner``: its Hawkes variant, else the one named after it
    (the registry key is the choice's name, as ``algo=sac``)."""
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        options = set(GlobalHydra.instance().config_loader().get_group_options("algo"))
    for option in (f"hawkes_{learner}", learner):
        if option in options:
            return option
    raise AssertionError(f"no algo choice named {learner!r} or 'hawkes_{learner}' trains it")


def _overrides(learner: str) -> list[str]:
    schema, cls = LEARNERS[learner]
    on_policy = cls.on_policy
    decisions = 8 if on_policy else 1
    total = ENVS * decisions * ROUNDS[on_policy]
    algo = {  # the settings a learner's schema has
        "rollout_decisions": decisions,
        "minibatch_size": 64,
        "epochs": 1,  # PPO: one pass over each rollout
        "warmup_steps": 4,  # off-policy: 4 uniform vector steps, then one minibatch per step
        "buffer_size": 512,
        "updates_per_step": 1,
        "segment_min": 2,  # CT-DDPG: segments of 2 to 4 decisions
        "segment_max": 4,
    }
    return [
        f"algo={_algo_choice(learner)}",
        *(f"algo.{k}={v}" for k, v in algo.items() if hasattr(schema, k)),
        f"env.params.horizon={HORIZON}",
        f"collector.envs={ENVS}",
        f"collector.total_transitions={total}",
        "model.hidden=[16,16]",
        "model.switch_rate_init=1.0",  # about one switch in 20 decisions: regime changes
        f"eval.dev_interval={total}",
        "eval.dev_paths=2",
        "eval.paths=2",
        "eval.progress=false",
        "progress=false",
        "threads=1",
        "report.figures=false",
        "report.benchmarks=[]",
    ]


# ---------------------------------------------------------------------------------- records
def _present(td: TensorDictBase, keys) -> list:
    have = set(td.keys(True, True))
    return [k for k in keys if k in have]


def _row_keys(td: TensorDictBase, keys) -> list[bytes]:
    """One bytes key per row of a flat tensordict, from ``keys`` (in float64, bit for bit)."""
    flat = torch.cat([td.get(k).reshape(td.shape[0], -1).double() for k in keys], dim=-1)
    return [row.tobytes() for row in flat.numpy()]


class Truth:
    """Every transition the env returned to the collector, and an index by match keys."""

    def __init__(self) -> None:
        self.steps: list[TensorDictBase] = []
        self._table: TensorDictBase | None = None
        self._index: dict[tuple, dict[bytes, int]] = {}

    @property
    def table(self) -> TensorDictBase:
        if self._table is None:
            self._table = torch.cat(self.steps, 0)
        return self._table

    def lookup(self, rows: TensorDictBase, keys: list) -> torch.Tensor:
        if tuple(keys) not in self._index:
            index: dict[bytes, int] = {}
            for i, key in enumerate(_row_keys(self.table, keys)):
                index[key] = -1 if key in index else i  # -1: ambiguous
            self._index[tuple(keys)] = index
        index = self._index[tuple(keys)]
        found = [index.get(key, -2) for key in _row_keys(rows, keys)]
        missing = sum(i == -2 for i in found)
        assert missing == 0, (
            f"{missing} of {len(found)} loss-input rows match no transition the env returned "
            f"(by {keys}): an entry was altered between the collector and the loss"
        )
        assert -1 not in found, f"loss-input rows match several transitions by {keys}"
        return torch.tensor(found)


@pytest.fixture
def record(monkeypatch):
    """Install the two records; returns ``(truth, captures)``, captures as ``(kind, batch)``."""
    truth, captures, depth = Truth(), [], [0]
    step_and_maybe_reset = TransformedEnv.step_and_maybe_reset
    loss_call, estimator_call = LossModule.__call__, ValueEstimatorBase.__call__

    def record_step(self, tensordict, *args, **kwargs):
        out, carried = step_and_maybe_reset(self, tensordict, *args, **kwargs)
        truth.steps.append(out.select(*TRUTH_KEYS, strict=False).clone())
        return out, carried

    def record_loss(self, tensordict, *args, **kwargs):
        if depth[0] == 0:
            captures.append(("loss", tensordict.detach().clone()))
        depth[0] += 1
        try:
            return loss_call(self, tensordict, *args, **kwargs)
        finally:
            depth[0] -= 1

    def record_estimator(self, tensordict, *args, **kwargs):
        if depth[0] == 0:  # outside a loss: what the loss's advantages were computed from
            captures.append(("value_estimator", tensordict.detach().clone()))
        return estimator_call(self, tensordict, *args, **kwargs)

    monkeypatch.setattr(TransformedEnv, "step_and_maybe_reset", record_step)
    monkeypatch.setattr(LossModule, "__call__", record_loss)
    monkeypatch.setattr(ValueEstimatorBase, "__call__", record_estimator)
    return truth, captures


@pytest.fixture(autouse=True)
def _restore_threads():
    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)


# ---------------------------------------------------------------------------------- checks
def _check_segments(batch: TensorDictBase) -> None:
    """Masked rows of each segment: a prefix, consecutive decisions of one path, stopping at
    the first terminal decision."""
    mask = batch.get(MASK).squeeze(-1)
    lengths = mask.sum(-1)
    assert torch.equal(mask, torch.arange(mask.shape[1]) < lengths[:, None]), "mask not a prefix"
    assert bool((lengths >= 1).all())
    obs, nxt = batch.get("observation"), batch.get(("next", "observation"))
    follows = (obs[:, 1:] == nxt[:, :-1]).all(-1)  # decision j + 1 starts where j ended
    pairs = mask[:, 1:]
    assert bool(follows[pairs].all()), "a segment's decisions are not consecutive on one path"
    terminated = batch.get(("next", "terminated")).squeeze(-1)
    last = torch.zeros_like(mask)
    last[torch.arange(mask.shape[0]), lengths - 1] = True
    assert not bool((terminated & mask & ~last).any()), "a segment runs past an episode's end"


def _check_batch(kind: str, batch: TensorDictBase, truth: Truth, seen: dict) -> None:
    if MASK in batch:
        _check_segments(batch)
        rows = batch[batch.get(MASK).squeeze(-1)]
    else:
        rows = batch.reshape(-1)
    keys = _present(rows, MATCH_KEYS)
    assert "observation" in keys and len(keys) >= 2, f"{kind} input without its transitions"
    t = truth.table[truth.lookup(rows, keys)]
    terminal = t.get(("next", "terminated")).squeeze(-1)
    switch = t.get("regime").squeeze(-1) != t.get(("next", "regime")).squeeze(-1)
    reward = t.get(("next", "reward"))
    have = set(rows.keys(True, True))
    for key in (("next", "terminated"), ("next", "done"), "regime", ("next", "regime")):
        if key in have:
            got = rows.get(key).reshape(t.get(key).shape).to(t.get(key).dtype)
            bad = int((got != t.get(key)).sum())
            assert bad == 0, f"{kind} input: {key} differs from the env's on {bad} rows"
            seen[key, "terminal"] += int(terminal.sum())
            seen[key, "other"] += int((~terminal).sum())
            seen[key, "switch"] += int(switch.sum())
    if ("next", "train_reward") in have:
        torch.testing.assert_close(rows.get(("next", "train_reward")), reward / REWARD_SCALE,
                                   msg=f"{kind} input: train_reward is not reward / 50")
        seen["reward", "terminal"] += int(terminal.sum())
    if ("next", "running_reward") in have:
        components = t.get(("next", "info", "reward_components")).double()
        running = components.sum(-1, keepdim=True) - components[:, TERMINAL:TERMINAL + 1]
        torch.testing.assert_close(rows.get(("next", "running_reward")).double(), running,
                                   rtol=1e-5, atol=1e-5,
                                   msg=f"{kind} input: running_reward is not the reward "
                                       "without the terminal payoff")
        seen["reward", "terminal"] += int(terminal.sum())
    if "value_target" in have and bool(terminal.any()):  # no bootstrap past the horizon
        torch.testing.assert_close(rows.get("value_target")[terminal],
                                   reward[terminal] / REWARD_SCALE, rtol=1e-5, atol=1e-5,
                                   msg=f"{kind} input: the terminal value target bootstraps")
        seen["value_target", "terminal"] += int(terminal.sum())


def _check_truth(truth: Truth) -> None:
    """The env's own flags: terminal on exactly the decision that reaches the horizon."""
    t = truth.table
    at_horizon = (t.get(("next", "t")).squeeze(-1) - HORIZON).abs() < 1e-6
    assert torch.equal(t.get(("next", "terminated")).squeeze(-1), at_horizon)
    assert torch.equal(t.get(("next", "done")).squeeze(-1), at_horizon)
    assert 0 < int(at_horizon.sum()) < t.shape[0]


# ---------------------------------------------------------------------------------- the test
SINGLE = sorted(name for name, (_, cls) in LEARNERS.items() if "single" in cls.envs)


@pytest.mark.parametrize("learner", SINGLE)
def test_the_loss_receives_the_collected_episode_ends_regimes_and_rewards(
    learner, record, tmp_path
):
    truth, captures = record
    overrides = _overrides(learner)
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        cfg = compose(config_name="train", overrides=overrides)
    assert cfg.algo.learner == learner and cfg.algo.reward_scale == REWARD_SCALE
    settings = check_train_config(cfg)
    torch.set_num_threads(1)  # as train() does for threads=1 (restored after the test)
    trainer, _ = build(cfg, settings, Path(tmp_path), None)
    trainer.run()

    assert truth.steps, "the collector did not step the env through step_and_maybe_reset"
    _check_truth(truth)
    losses = [batch for kind, batch in captures if kind == "loss"]
    assert losses, f"{learner}: no TorchRL loss was called during training"
    seen: dict = defaultdict(int)
    for kind, batch in captures:
        _check_batch(kind, batch, truth, seen)
    # every check saw rows on which a wrong wiring shows
    terminated = ("next", "terminated")
    assert seen[terminated, "terminal"] > 0 and seen[terminated, "other"] > 0, (
        f"{learner}: no batch at the loss carried the terminal flag on terminal and "
        "non-terminal rows"
    )
    assert seen[("next", "regime"), "switch"] > 0, (
        f"{learner}: no batch at the loss carried the next regime on a regime switch"
    )
    assert seen["reward", "terminal"] > 0, (
        f"{learner}: no batch at the loss carried a training reward on terminal rows"
    )
    if LEARNERS[learner][1].on_policy:
        assert seen["value_target", "terminal"] > 0, f"{learner}: no terminal value target seen"
