"""The machinery SAC and DDPG share (docs/model.md section 7.3): replay, warm-up, targets.

Per vector step (``algo.rollout_decisions = 1`` decision of every environment):

1. :meth:`OffPolicyLearner.before_collect` sets the collection policy: uniform controls for the
   first ``warmup_steps`` vector steps, then the learner's exploration;
2. :meth:`OffPolicyLearner.update` writes the scaled reward ``reward / reward_scale`` and stores
   the transitions in a TorchRL :class:`~torchrl.data.TensorDictReplayBuffer` on a
   :class:`~torchrl.data.LazyTensorStorage` of ``buffer_size`` transitions (oldest overwritten
   first), sampled uniformly with replacement by a generator of its own (seeded from the
   training seed; its state is part of the learner's state, so a resumed run draws the same
   minibatches);
3. after the warm-up, ``updates_per_step`` minibatch updates of ``minibatch_size`` per vector
   step, each followed by a Polyak update of the targets (TorchRL's
   :class:`~torchrl.objectives.SoftUpdate`, ``tau``), learning rates times ``c(n)``.

``gamma = 1`` with terminal masking: the last decision of an episode is ``terminated`` and is
not bootstrapped. Targets bootstrap with the networks of the *next* observation's regime (the
routed networks read ``("next", "regime")``).
"""

from __future__ import annotations

from abc import abstractmethod
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers import RandomSampler
from torchrl.objectives import LossModule, SoftUpdate, ValueEstimators

from oversight_rl.algorithms.base import TRAIN_REWARD, AlgoConfig, Learner, scale_rewards
from oversight_rl.algorithms.value_check import EpisodeValueCheck
from oversight_rl.common.checks import check_range
from oversight_rl.common.schedule import set_learning_rates
from oversight_rl.models.actor_critic import DeterministicPolicy, ModelConfig
from oversight_rl.models.off_policy import CONTROL, ExplorationPolicy, deployment_module

REPLAY_KEYS = (
    "observation",
    "regime",
    CONTROL,
    ("next", "observation"),
    ("next", "regime"),
    ("next", TRAIN_REWARD),
    ("next", "done"),
    ("next", "terminated"),
)


@dataclass
class OffPolicyConfig(AlgoConfig):
    """The off-policy settings beside the :class:`AlgoConfig` ones (docs/model.md section 7.3).

    One vector step per update round (``rollout_decisions = 1``); a replay of ``buffer_size``
    transitions; ``warmup_steps`` vector steps of uniform controls before the first update; then
    ``updates_per_step`` minibatch updates per vector step; Polyak rate ``tau`` (0.05, chosen on
    development paths: outputs/reports/tuning); discount ``gamma`` (1: terminal masking only).
    """

    rollout_decisions: int = 1
    buffer_size: int = 262_144
    warmup_steps: int = 32
    updates_per_step: int = 2
    tau: float = 0.05
    gamma: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        check_range("algo.buffer_size", self.buffer_size, self.minibatch_size, integer=True)
        check_range("algo.warmup_steps", self.warmup_steps, 1, integer=True)
        check_range("algo.updates_per_step", self.updates_per_step, 1, integer=True)
        check_range("algo.tau", self.tau, 0.0, 1.0, low_open=True)
        check_range("algo.gamma", self.gamma, 0.0, 1.0, low_open=True)


def scheduled_adam(params: Iterable[torch.Tensor], lr: float) -> tuple[torch.optim.Adam, float]:
    """An Adam optimiser and its base learning rate (``c(n)`` scales it at each round)."""
    return torch.optim.Adam(params, lr=lr), lr


class OffPolicyLearner(Learner):
    """Replay, warm-up, update-to-data ratio and Polyak targets around a TorchRL loss.

    Subclasses build ``self.actor`` (writing ``"control"``), ``self.loss`` (a TorchRL
    :class:`~torchrl.objectives.LossModule` with target networks, its value estimator set),
    ``self.optimisers`` (name -> ``(optimiser, base learning rate)``), then call
    :meth:`_finish`; they implement :meth:`exploration` and :meth:`gradient_step`, and may
    replace the replay (:meth:`make_replay`, :attr:`replay_keys`).

    Args:
        config: the hyper-parameters.
        model: network sizes and initialisation.
        observation_dim: length of the observation vector (46).
        control_high: upper bounds ``(a_max, e_max, nu_max)`` of the physical controls.
    """

    on_policy = False
    rollout_keys = (
        "observation",
        "regime",
        CONTROL,
        "action",
        ("next", "observation"),
        ("next", "regime"),
        ("next", "reward"),
        ("next", "done"),
        ("next", "terminated"),
    )
    replay_keys = REPLAY_KEYS
    config: OffPolicyConfig
    loss: LossModule
    optimisers: dict[str, tuple[torch.optim.Optimizer, float]]

    def __init__(
        self,
        config: OffPolicyConfig,
        model: ModelConfig,
        observation_dim: int,
        control_high: Sequence[float],
    ) -> None:
        self.config, self.filters = config, bool(config.filters)
        self.control_high = tuple(float(h) for h in control_high)
        self.vector_steps = 0
        self.updates = 0
        self.value_check = EpisodeValueCheck()

    @classmethod
    def check_settings(cls, config, model, control_high, envs, total_transitions) -> None:
        """The first minibatch can be drawn from the warm-up's transitions, and the warm-up
        ends inside the budget."""
        warm = config.warmup_steps * envs
        if config.minibatch_size > warm:
            raise ValueError(
                f"algo.minibatch_size={config.minibatch_size} is out of range; allowed: "
                f"[1, {warm}] (the replay after the warm-up: algo.warmup_steps x "
                "collector.envs transitions)"
            )
        if config.warmup_steps >= total_transitions // envs:
            raise ValueError(
                f"algo.warmup_steps={config.warmup_steps} is out of range; allowed: fewer than "
                f"the budget's {total_transitions // envs} vector steps"
            )

    def _one_step_targets(self) -> None:
        """TorchRL's one-step (TD(0)) critic targets with ``gamma`` (SAC, DDPG)."""
        self.loss.make_value_estimator(ValueEstimators.TD0, gamma=self.config.gamma)

    def _finish(self) -> None:
        """Targets, replay and collection policy (after the subclass's loss)."""
        c = self.config
        self.target_updater = SoftUpdate(self.loss, tau=c.tau)
        seed = int(torch.randint(0, 2**62, ()))  # from the run's seeded global generator
        self.generator = torch.Generator().manual_seed(seed)
        self.buffer = self.make_replay(self.generator)
        self.collection_policy = ExplorationPolicy(self.actor, self.control_high)

    def make_replay(self, generator: torch.Generator):
        """TorchRL's replay of single transitions, sampled uniformly with replacement."""
        return TensorDictReplayBuffer(
            storage=LazyTensorStorage(self.config.buffer_size),
            sampler=RandomSampler(),
            batch_size=self.config.minibatch_size,
            generator=generator,
        )

    # ------------------------------------------------------------------ per vector step
    @abstractmethod
    def exploration(self, transitions: int, total: int) -> tuple[str, float]:
        """The collection mode after the warm-up and its noise scale."""

    @abstractmethod
    def gradient_step(self, batch: TensorDictBase) -> dict[str, float]:
        """One minibatch update of every network (targets excluded); returns metrics."""

    def before_collect(self, transitions: int, total: int) -> None:
        """Uniform controls during the warm-up, the learner's exploration after it."""
        policy = self.collection_policy
        if self.vector_steps < self.config.warmup_steps:
            policy.mode, policy.std = "uniform", 0.0
        else:
            policy.mode, policy.std = self.exploration(transitions, total)

    def update(self, rollout: TensorDictBase, transitions: int) -> dict[str, float]:
        """Store a round ``[envs, decisions]``; after the warm-up, ``updates_per_step``
        minibatch updates per vector step, each followed by a Polyak update of the targets.

        Returns:
            Metrics averaged over this round's updates (empty during the warm-up), the
            learning-rate factor, the exploration noise and the replay size.
        """
        c = self.config
        scale_rewards(rollout, c.reward_scale)
        self.buffer.extend(self._replay_data(rollout))
        steps = rollout.shape[1]
        warm = self.vector_steps >= c.warmup_steps
        self.vector_steps += steps
        metrics: dict[str, float] = {
            "replay_size": len(self.buffer),
            "exploration_std": self.collection_policy.std,
        }
        with torch.no_grad():
            values = self.critic_value(rollout)
        rewards, done = rollout.get(("next", TRAIN_REWARD)), rollout.get(("next", "done"))
        for k in range(steps):  # the episode's mean value and return-to-go when it ends
            metrics.update(self.value_check.add(
                values[:, k].mean(), rewards[:, k].mean(), bool(done[:, k].all())
            ))
        if not warm:
            return metrics
        optimisers = list(self.optimisers.values())
        metrics["lr_factor"] = set_learning_rates(c, transitions, optimisers)
        sums: dict[str, float] = defaultdict(float)
        n = c.updates_per_step * steps
        for _ in range(n):
            for key, value in self.gradient_step(self.buffer.sample()).items():
                sums[key] += value
            self.target_updater.step()
            self.updates += 1
        metrics.update({k: v / n for k, v in sums.items()})
        metrics["updates"] = n
        return metrics

    def _replay_data(self, rollout: TensorDictBase) -> TensorDictBase:
        """What the replay stores of a round: single transitions."""
        return rollout.select(*self.replay_keys).reshape(-1)

    def _step(self, loss: torch.Tensor, names: Sequence[str] | None = None) -> None:
        """Backward of the summed losses and a step of the named optimisers (all if None)."""
        optimisers = [self.optimisers[k][0] for k in (names or self.optimisers)]
        for optim in optimisers:
            optim.zero_grad(set_to_none=True)
        loss.backward()
        for optim in optimisers:
            optim.step()

    def final_state(self) -> dict[str, float]:
        return {"updates": self.updates, "replay_size": len(self.buffer)}

    # ------------------------------------------------------------------ deployment, checkpoints
    def deploy_policy(self) -> DeterministicPolicy:
        """The deterministic actor (SAC: the squashed Gaussian mean) on the physical controls."""
        return DeterministicPolicy(
            deployment_module(self.actor, self.control_high), self.filters, self.config.label
        )

    def policy_state_dict(self) -> dict:
        return {"actor": self.actor.state_dict()}

    def state_dict(self) -> dict:
        return {
            "actor": self.actor.state_dict(),
            "loss": self.loss.state_dict(),
            "optimisers": {k: o.state_dict() for k, (o, _) in self.optimisers.items()},
            "replay": self.buffer.state_dict(),
            "replay_generator": self.generator.get_state(),
            "vector_steps": self.vector_steps,
            "updates": self.updates,
            "value_check": self.value_check.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
        if "loss" not in state:  # a policy-only state (best.pt)
            return
        self.loss.load_state_dict(state["loss"])
        for key, (optim, _) in self.optimisers.items():
            optim.load_state_dict(state["optimisers"][key])
        self.buffer.load_state_dict(state["replay"])  # TorchRL's installs a generator of its own
        self.generator.set_state(state["replay_generator"])
        self.buffer.set_rng(self.generator)  # one generator, the one saved in state_dict()
        self.vector_steps, self.updates = int(state["vector_steps"]), int(state["updates"])
        self.value_check.load_state_dict(state["value_check"])
