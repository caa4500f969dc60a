"""Rollout collection on the batched environment, resumable bit for bit.

:class:`RolloutCollector` is the loop of a TorchRL collector written out on
``env.step_and_maybe_reset``: it carries the environment's current tensordict from one rollout
to the next (episodes run across rollout boundaries: 160 decisions per episode, 32 per
rollout), keeps only the keys the learner needs, times simulation and policy inference
separately, and can save and restore its whole state (carried tensordict, simulator state,
episode counters, running returns), so that an interrupted training run resumes exactly where it
stopped (the env's own :meth:`~oversight_rl.envs.TurbulentOversightEnv.get_state`). A TorchRL
``Collector`` hides the carried tensordict, which is why it is not used here.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import TransformedEnv

from oversight_rl.physics.regimes import STARTS


class RolloutCollector:
    """Collects ``decisions`` steps of every environment per call.

    Args:
        env: the batched (transformed) environment; each reset restores a path's assigned start.
        policy: writes ``"action"`` (and what the learner needs) from the observation.
        decisions: decisions per rollout.
        keys: the entries kept per transition (root and ``("next", ...)`` keys).

    Attributes:
        seconds: accumulated wall time of ``"simulation"`` (env steps and resets) and
            ``"policy"`` (inference).

    Examples:
        >>> from oversight_rl.envs.factory import EnvSpec, make_env
        >>> from oversight_rl.evaluation.baselines import ConstantPolicy
        >>> env = make_env(EnvSpec(), 4, "split", seed=0)
        >>> collector = RolloutCollector(env, ConstantPolicy(), 3, ["action", ("next", "reward")])
        >>> data, stats = collector.rollout()
        >>> data.batch_size
        torch.Size([4, 3])
    """

    def __init__(
        self,
        env: TransformedEnv,
        policy: TensorDictModuleBase,
        decisions: int,
        keys: Sequence,
    ) -> None:
        if decisions < 1:
            raise ValueError(
                f"algo.rollout_decisions={decisions} is out of range; "
                "allowed: integers >= 1"
            )
        self.env, self.policy, self.decisions = env, policy, int(decisions)
        self.keys = list(keys)
        # the per-agent entries of a network env live under its group
        self.group = getattr(env.base_env, "group", None)
        n = env.batch_size[0]
        self._td: TensorDictBase | None = None
        self._returns = torch.zeros(n, dtype=torch.float64)
        self.seconds = {"simulation": 0.0, "policy": 0.0}

    @property
    def batch_size(self) -> int:
        return self.env.batch_size[0]

    def rollout(self) -> tuple[TensorDictBase, dict[str, float]]:
        """One rollout.

        Returns:
            ``(data, stats)``: ``data`` is ``[envs, decisions]`` with the kept keys; ``stats``
            holds the Human share of the transitions, the mean committed controls and, for each
            start with episodes ending in this rollout, their mean return (raw objective units,
            under the exploring policy).
        """
        if self._td is None:
            t0 = time.perf_counter()
            self._td = self.env.reset()
            self.seconds["simulation"] += time.perf_counter() - t0
        steps, finished = [], {s: [] for s in STARTS}
        n = self.batch_size
        # a path's start: Human if any of its agents starts Human (the network's "supervised")
        starts = self.env.base_env.initial_regime.reshape(n, -1).amin(-1)
        reward_key = ("next", "reward") if self.group is None else ("next", self.group, "reward")
        with torch.no_grad():
            for _ in range(self.decisions):
                t0 = time.perf_counter()
                td = self.policy(self._td)
                t1 = time.perf_counter()
                out, self._td = self.env.step_and_maybe_reset(td)
                self.seconds["policy"] += t1 - t0
                self.seconds["simulation"] += time.perf_counter() - t1
                steps.append(out.select(*self.keys, strict=False))
                self._returns += out.get(reward_key).reshape(n, -1).sum(-1).double()
                done = out.get(("next", "done")).reshape(-1)
                if bool(done.any()):
                    for start, regime in STARTS.items():
                        rows = done & (starts == regime)
                        finished[start].append(self._returns[rows])
                    self._returns = torch.where(done, 0.0, self._returns)
        data = torch.stack(steps, dim=1)
        return data, self._stats(data, finished)

    def _stats(self, data: TensorDictBase,
               finished: dict[str, list[torch.Tensor]]) -> dict[str, float]:
        stats: dict[str, float] = {}
        group = data if self.group is None else data.get(self.group, None)
        regime = None if group is None else group.get("regime", None)
        action = None if group is None else group.get("action", None)
        if regime is not None:
            human = regime.squeeze(-1) == 0
            stats["human_share"] = float(human.float().mean())
            if action is not None:
                stats["switch_rate_mean"] = float(action[..., 2].mean())
                if bool(human.any()):
                    stats["human_action_mean"] = float(action[..., 0][human].mean())
                    stats["human_effort_mean"] = float(action[..., 1][human].mean())
        reward_key = ("next", "reward") if self.group is None else ("next", self.group, "reward")
        if reward_key in data.keys(True):  # per agent and decision
            stats["reward_mean"] = float(data.get(reward_key).mean())
        for start, chunks in finished.items():
            returns = torch.cat(chunks) if chunks else torch.empty(0)
            if returns.numel():
                stats[f"episode_return_{start}"] = float(returns.mean())
        return stats

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict:
        return {
            "carried": None if self._td is None else self._td.to_dict(),
            "returns": self._returns.clone(),
            "env": self.env.base_env.get_state(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.env.base_env.set_state(state["env"])
        carried = state["carried"]
        self._td = (
            None
            if carried is None
            else TensorDict(carried, batch_size=self.env.batch_size, device=self.env.device)
        )
        if self._td is not None and self.group is not None:  # per agent: [n, N] again
            self._td.get(self.group).auto_batch_size_(batch_dims=2)
        self._returns = state["returns"].clone()
