"""The turbulent-oversight simulator as a batched TorchRL environment."""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from dataclasses import fields
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from oversight_rl.common.checks import check_range, check_seed
from oversight_rl.envs.resources import check_device, check_memory
from oversight_rl.physics.params import REWARD_COMPONENTS, ModelParams, as_params
from oversight_rl.physics.recommender import NominalRecommender
from oversight_rl.physics.regimes import AI, HUMAN, initial_regimes
from oversight_rl.physics.simulator import SimState, Simulator

ACTION_FIELDS = ("action a", "effort e", "switching intensity nu")


TERMINAL = REWARD_COMPONENTS.index("terminal_benefit")


_NOT_TERMINAL = tuple(j for j in range(len(REWARD_COMPONENTS)) if j != TERMINAL)


def reward_without_terminal(
    components: torch.Tensor, keep: torch.Tensor | None = None
) -> torch.Tensor:
    """The reward of ``[..., 8]`` components without the terminal payoff, ``[..., 1]``
    (``keep``: the indices of the other components on the components' device, if at hand)."""
    if keep is None:
        keep = torch.tensor(_NOT_TERMINAL, device=components.device)
    return components.index_select(-1, keep).sum(-1, keepdim=True)


def checked_batch(batch_size) -> int:
    """``batch_size`` as an int (a NumPy or torch integer taken), or ``ValueError`` naming it."""
    if isinstance(batch_size, numbers.Integral) and not isinstance(batch_size, bool):
        batch_size = int(batch_size)
    check_range("batch_size", batch_size, 1, integer=True)
    return int(batch_size)


def check_action(
    action: torch.Tensor,
    shape: tuple[int, ...],
    box: tuple[torch.Tensor, torch.Tensor],
    dtype: torch.dtype,
) -> torch.Tensor:
    """The action as the simulator takes it, or an error naming what is wrong with it.

    Only floating-point actions are accepted (a bool or integer tensor is refused with its
    dtype named, never cast: ``(a, e, nu)`` are real numbers); another floating dtype is
    cast to ``dtype``. An action that requires a gradient is detached (the simulator is not
    differentiable). Values outside the box ``(low [3], high [3])`` raise ``ValueError``.
    """
    if not torch.is_tensor(action):
        raise TypeError(f"action must be a torch tensor of (a, e, nu), got {type(action).__name__}")
    if not action.dtype.is_floating_point:
        raise TypeError(
            f"action has dtype {action.dtype}; allowed: a floating-point tensor "
            f"(the env's dtype is {dtype}) of the physical controls (a, e, nu)"
        )
    if tuple(action.shape) != tuple(shape):
        raise ValueError(
            f"action has shape {tuple(action.shape)}; allowed: {tuple(shape)} "
            "(one (a, e, nu) per path)"
        )
    action = action.detach().to(dtype)
    low, high = box
    # elementwise comparisons, not torch.aminmax: aminmax opens an OpenMP parallel region
    # even for one path, a thread wake-up per step (milliseconds on a busy machine)
    inside = (action >= low) & (action <= high)  # NaN compares False: flagged too
    if not bool(inside.all()):
        bad = ~inside.reshape(-1, 3)
        column = int(bad.any(0).nonzero()[0])
        values = action.reshape(-1, 3)[..., column][bad[..., column]]
        raise ValueError(
            f"action component {column} ({ACTION_FIELDS[column]}) out of its box "
            f"[{float(low[column]):.9g}, {float(high[column]):.9g}] on "
            f"{int(bad[..., column].sum())} path(s), e.g. {float(values[0])!r}; the env does "
            "not clip actions"
        )
    return action


class TurbulentOversightEnv(EnvBase):
    """Batched simulator of human oversight of a turbulent AI (docs/model.md section 2 to 5).

    Every path steps in vectorised tensor operations; one ``step`` is one decision interval of
    ``decision_interval`` (five microsteps at baseline). The action is the physical control
    ``(a, e, nu)`` in ``[0, action_max] x [0, effort_max] x [0, switch_rate_max]``; an action
    outside that box raises ``ValueError``, a bool or integer action ``TypeError`` (floating
    actions of another dtype are cast; one that requires a gradient is detached).

    Observation keys (public): ``t``, ``quality`` (X), ``regime`` (0 Human, 1 AI),
    ``initial_regime`` (the path's assigned start, also a state entry that a reset reads),
    ``incident_counts`` (N^S, N^A), ``recommendation`` (the raw AI recommendation
    ``a*(t, X) + R`` when the AI is in charge, 0 in Human mode), ``incident_ages`` and
    ``incident_mask`` (ages at the decision epoch of the incidents of the last interval, per
    channel, padded), and ``running_reward``: the part of the interval's reward without the
    terminal payoff ``g(X_T)`` (running benefit, operating costs, switching costs and fees, QV
    penalties; it equals ``reward`` except on an episode's last decision, 0 at a reset), for
    learners that treat the terminal payoff apart (CT-DDPG). Under ``info`` (never for a
    learner of the public observation; the full observation, ``env.observation=full``, adds R
    and the raw recommendation): true ``intensity``, the ``recommendation_error`` R, the
    ``raw_recommendation`` ``a*(t, X) + R`` in both regimes, the quadratic variation ``qv``,
    the eight ``reward_components`` (they sum to the reward), ``human_time``, ``human_effort``
    and ``switches`` of the interval, and ``invalid`` for paths that broke a simulator bound.

    Common random numbers: the noise of path ``i`` depends only on the seed (``set_seed``),
    ``path_ids[i]``, the number of episodes the path has started since the seed was set, and the
    microstep, never on the actions.

    Args:
        params: model parameters (baseline if None).
        batch_size: number of paths.
        initial_regime: 0 or ``"human"``, 1 or ``"ai"``, ``"split"`` (first half Human, second
            half AI) or a tensor of per-path regimes; each reset restores the path's assigned
            regime unless the reset tensordict carries an ``initial_regime`` entry, which
            reassigns it.
        path_ids: the noise identities of the paths (``arange(batch_size)`` by default).
        seed: initial seed of the noise streams.
        dtype: float32 (default) or float64.
        device: torch device.
        recommender: a prebuilt :class:`NominalRecommender` (built or loaded from cache if None).
        max_reported_incidents: padded length of the per-channel incident-age report.
        microstep: ``"eager"`` or ``"compiled"`` (see :class:`~oversight_rl.physics.Simulator`).

    Examples:
        >>> env = TurbulentOversightEnv(batch_size=4, initial_regime=1, seed=0)
        >>> td = env.reset()
        >>> td["action"] = torch.zeros(4, 3)
        >>> env.step(td)["next", "reward"].shape
        torch.Size([4, 1])
    """

    batch_locked = True

    def __init__(
        self,
        params: ModelParams | None = None,
        batch_size: int = 1,
        initial_regime: int | str | torch.Tensor = AI,
        path_ids: torch.Tensor | None = None,
        seed: int = 0,
        dtype: torch.dtype = torch.float32,
        device: torch.device | str = "cpu",
        recommender: NominalRecommender | None = None,
        max_reported_incidents: int = 8,
        microstep: str = "eager",
    ) -> None:
        n = checked_batch(batch_size)
        check_device("device", device)
        params = as_params(params)
        check_memory(params, n, "batch_size", dtype)
        super().__init__(device=device, batch_size=torch.Size([n]))
        self.params = params
        self.sim = Simulator(
            self.params, recommender, dtype, device, max_reported_incidents, microstep
        )
        self.dtype = dtype
        self.initial_regime = initial_regimes(initial_regime, n).to(self.device)
        if path_ids is None:
            path_ids = torch.arange(n)
        if path_ids.shape != (n,):
            raise ValueError(f"path_ids must have shape ({n},), got {tuple(path_ids.shape)}")
        self.path_ids = path_ids.long().to(self.device)
        self._state: SimState | None = None
        self._make_specs()
        space = self.action_spec.space
        self._action_box = (space.low.reshape(-1, 3)[0], space.high.reshape(-1, 3)[0])  # [3] each
        self._not_terminal = torch.tensor(_NOT_TERMINAL, device=self.device)
        self._set_seed(seed)

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        p, n, dt = self.params, self.batch_size, self.dtype
        size = self.sim.max_reported_incidents

        def scalar(**kw):
            return Unbounded(shape=(*n, 1), dtype=dt, device=self.device, **kw)

        info = Composite(
            intensity=Unbounded(shape=(*n, 2), dtype=dt, device=self.device),
            recommendation_error=scalar(),
            raw_recommendation=scalar(),
            qv=scalar(),
            reward_components=Unbounded(
                shape=(*n, len(REWARD_COMPONENTS)), dtype=dt, device=self.device
            ),
            human_time=scalar(),
            human_effort=scalar(),
            switches=scalar(),
            invalid=Binary(n=1, shape=(*n, 1), dtype=torch.bool, device=self.device),
            shape=n,
            device=self.device,
        )
        self.observation_spec = Composite(
            t=Bounded(0.0, p.horizon, shape=(*n, 1), dtype=dt, device=self.device),
            quality=scalar(),
            regime=Categorical(2, shape=(*n, 1), device=self.device),
            initial_regime=Categorical(2, shape=(*n, 1), device=self.device),
            incident_counts=Bounded(
                0.0, float("inf"), shape=(*n, 2), dtype=dt, device=self.device
            ),
            recommendation=scalar(),
            incident_ages=Bounded(
                0.0, p.decision_interval, shape=(*n, 2, size), dtype=dt, device=self.device
            ),
            incident_mask=Binary(n=size, shape=(*n, 2, size), dtype=torch.bool,
                                 device=self.device),
            running_reward=scalar(),
            info=info,
            shape=n,
            device=self.device,
        )
        self.action_spec = Bounded(
            low=torch.zeros(*n, 3, dtype=dt),
            high=torch.tensor([p.action_max, p.effort_max, p.switch_rate_max], dtype=dt).expand(
                *n, 3
            ),
            shape=(*n, 3),
            dtype=dt,
            device=self.device,
        )
        self.reward_spec = Unbounded(shape=(*n, 1), dtype=dt, device=self.device)
        # the per-path initial regime is observed and travels as state (as RewardSum's episode
        # reward does), so that a reset tensordict can reassign it through transforms
        self.state_spec = Composite(
            initial_regime=self.observation_spec["initial_regime"].clone(), shape=n,
            device=self.device,
        )
        flag = Categorical(2, shape=(*n, 1), dtype=torch.bool, device=self.device)
        self.done_spec = Composite(
            done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=n, device=self.device
        )

    # ------------------------------------------------------------------ EnvBase hooks
    def _set_seed(self, seed: int | None) -> None:
        self.seed = 0 if seed is None else check_seed("seed", seed)
        # the next reset of a path starts episode 0 of the new seed's streams
        self._next_episode = torch.zeros(self.batch_size, dtype=torch.long, device=self.device)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None
        if tensordict is not None:
            if "_reset" in tensordict:
                mask = tensordict.get("_reset").reshape(self.batch_size)
            if "initial_regime" in tensordict:
                regime = initial_regimes(
                    tensordict.get("initial_regime").reshape(-1), self.numel()
                ).to(self.device)
                self.initial_regime = (
                    regime if mask is None else torch.where(mask, regime, self.initial_regime)
                )
        if self._state is None or mask is None:
            mask = torch.ones(self.batch_size, dtype=torch.bool, device=self.device)
        fresh = self.sim.initial_state(
            self.path_ids, self.initial_regime, self.seed, episode=self._next_episode
        )
        self._next_episode = torch.where(mask, self._next_episode + 1, self._next_episode)
        self._state = fresh if self._state is None or mask.all() else self._state.where(
            mask, fresh
        )
        return self._observation(self._state, outcome=None)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        state = self._state
        if state is None:
            raise RuntimeError("TurbulentOversightEnv.step called before reset")
        if int(state.microstep.max()) >= self.sim.steps_per_episode:
            raise RuntimeError(
                "TurbulentOversightEnv.step called on paths that reached the horizon; "
                "reset them first (the '_reset' mask, or step_and_maybe_reset)"
            )
        action = self._check_action(tensordict.get("action"))
        self._state, outcome = self.sim.advance(state, action)
        return self._observation(self._state, outcome)

    # ------------------------------------------------------------------ helpers
    def _check_action(self, action: torch.Tensor) -> torch.Tensor:
        """The action as the simulator takes it (see :func:`check_action`)."""
        return check_action(action, (*self.batch_size, 3), self._action_box, self.dtype)

    def _observation(self, state: SimState, outcome) -> TensorDictBase:
        n, dtype, sim = self.batch_size, self.dtype, self.sim
        p = self.params
        t = state.microstep.to(dtype) * p.microstep
        if outcome is None:
            zeros = torch.zeros(*n, 1, dtype=dtype, device=self.device)
            size = sim.max_reported_incidents
            ages = torch.zeros(*n, 2, size, dtype=dtype, device=self.device)
            mask = torch.zeros(*n, 2, size, dtype=torch.bool, device=self.device)
            effort = torch.where(state.regime == HUMAN, 0.0, p.ai_effort).to(dtype)
            intensity = sim.intensity(state.z, effort)
            components = torch.zeros(*n, len(REWARD_COMPONENTS), dtype=dtype, device=self.device)
            human_time = human_effort = switches = running = zeros
            reward = None
        else:
            ages, mask, intensity = outcome.incident_ages, outcome.incident_mask, outcome.intensity
            components = outcome.reward_components
            running = reward_without_terminal(components, self._not_terminal)
            human_time = outcome.human_time[:, None]
            human_effort = outcome.human_effort[:, None]
            switches = outcome.switches[:, None]
            reward = components.sum(-1, keepdim=True)
        done = (state.microstep >= sim.steps_per_episode)[:, None]
        source = {
            "t": t[:, None],
            "quality": state.x[:, None],
            "regime": state.regime[:, None],
            "incident_counts": state.counts,
            "recommendation": torch.where(state.regime == AI, state.recommendation, 0.0)[:, None],
            "incident_ages": ages,
            "incident_mask": mask,
            "running_reward": running,
            "info": {
                "intensity": intensity,
                "recommendation_error": state.r[:, None],
                "raw_recommendation": state.recommendation[:, None],
                "qv": state.qv[:, None],
                "reward_components": components,
                "human_time": human_time,
                "human_effort": human_effort,
                "switches": switches,
                "invalid": state.invalid[:, None],
            },
            "initial_regime": self.initial_regime[:, None],
            "done": done,
            "terminated": done,
            "truncated": torch.zeros_like(done),
        }
        if reward is not None:
            source["reward"] = reward
        # every entry is built above on the env's device with its spec's shape (tested against
        # the specs), so tensordict's per-entry checks are skipped: they cost 0.2 ms a step
        return TensorDict._new_unsafe(source, batch_size=n, device=self.device)

    @property
    def state(self) -> SimState:
        """The simulator state of every path (read-only by convention; tensors are replaced
        at each step, never modified in place)."""
        if self._state is None:
            raise RuntimeError("the environment has not been reset yet")
        return self._state

    def get_state(self) -> dict[str, Any]:
        """Everything the env needs to continue where it is, as plain tensors (``torch.save``
        and ``weights_only`` loading work): the simulator state of every path (None before the
        first reset), the per-path episode counters of the noise streams, the seed, the assigned
        initial regimes and the path ids. :meth:`set_state` restores it into an env of the same
        batch size; the restored env then continues bit for bit like the original on the same
        machine.

        Examples:
            >>> env = TurbulentOversightEnv(batch_size=4, seed=0)
            >>> _ = env.reset()
            >>> other = TurbulentOversightEnv(batch_size=4, seed=5)
            >>> other.set_state(env.get_state())
            >>> other.seed
            0
        """
        sim = self._state
        return {
            "sim": None if sim is None else {f.name: getattr(sim, f.name) for f in fields(sim)},
            "next_episode": self._next_episode.clone(),
            "seed": self.seed,
            "initial_regime": self.initial_regime.clone(),
            "path_ids": self.path_ids.clone(),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state` (the env must have the same batch size)."""
        keys = ("seed", "next_episode", "initial_regime", "path_ids", "sim")
        if not isinstance(state, Mapping) or set(state) != set(keys):
            got = sorted(state) if isinstance(state, Mapping) else type(state).__name__
            raise ValueError(
                f"set_state: the state must be a dict from get_state() with the keys "
                f"{list(keys)}, got {got}"
            )
        if tuple(state["path_ids"].shape) != tuple(self.path_ids.shape):
            raise ValueError(
                f"the saved env state has {state['path_ids'].shape[0]} paths, this env "
                f"{self.path_ids.shape[0]} (batch_size must match)"
            )
        self.seed = check_seed("seed", state["seed"])
        self._next_episode = state["next_episode"].to(self.device).clone()
        self.initial_regime = state["initial_regime"].to(self.device).clone()
        self.path_ids = state["path_ids"].to(self.device).clone()
        sim = state["sim"]
        self._state = None if sim is None else SimState(
            **{k: v.to(self.device) for k, v in sim.items()}
        )
