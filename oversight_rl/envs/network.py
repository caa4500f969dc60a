"""A network of AI agents under a team of supervisors as a batched TorchRL environment.

TorchRL's multi-agent conventions: every per-agent entry lives under the ``"agents"`` group,
shape ``[*batch, N, ...]`` (observation pieces, action, reward, reward components, ``info``);
``done`` / ``terminated`` / ``truncated`` are shared by the agents of a path; the number of free
supervisors is an entry of its own, ``free_supervisors`` ``[*batch, 1]``.
"""

from __future__ import annotations

import numbers

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from oversight_rl.common.checks import check_seed
from oversight_rl.envs.resources import check_device, check_memory
from oversight_rl.envs.turbulent_oversight import (
    _NOT_TERMINAL,
    TurbulentOversightEnv,
    check_action,
    checked_batch,
    reward_without_terminal,
)
from oversight_rl.physics.network import Network
from oversight_rl.physics.params import REWARD_COMPONENTS, ModelParams, as_params
from oversight_rl.physics.recommender import NominalRecommender
from oversight_rl.physics.regimes import AI, HUMAN, initial_regimes
from oversight_rl.physics.simulator import SimState, Simulator

NETWORK_STARTS = ("all_ai", "supervised", "split")
GROUP = "agents"


def network_regimes(value: str | int | torch.Tensor, n: int, network: Network) -> torch.Tensor:
    """Initial regimes ``[n, N]`` (long, CPU) of ``n`` paths of a network.

    Args:
        value: ``"all_ai"`` (or ``"ai"``, 1), ``"supervised"`` (the first ``m`` agents Human,
            the others AI), ``"split"`` (the first half of the paths supervised, the second
            half all AI), ``"human"`` or 0 (every agent Human: only when ``m = N``), or a
            tensor of regimes ``[N]`` (every path) or ``[n, N]``.
        n: the number of paths.
        network: the network (its ``N`` and ``m``).

    Examples:
        >>> network_regimes("split", 2, Network(agents=3, supervisors=1)).tolist()
        [[0, 1, 1], [1, 1, 1]]
    """
    out = _regimes(value, n, network)
    humans = int((out == HUMAN).sum(-1).max())
    if humans > network.supervisors:
        raise ValueError(
            f"initial_regime puts {humans} agents of a path in the Human regime; allowed: at "
            f"most supervisors={network.supervisors}"
        )
    return out


def _regimes(value: str | int | torch.Tensor, n: int, network: Network) -> torch.Tensor:
    N, m = network.agents, network.supervisors
    supervised = torch.full((N,), AI, dtype=torch.long)
    supervised[:m] = HUMAN
    if isinstance(value, str) and value in NETWORK_STARTS:
        out = torch.full((n, N), AI, dtype=torch.long)
        if value == "supervised":
            out[:] = supervised
        elif value == "split":
            out[: n // 2] = supervised
        return out
    allowed = (f"{', '.join(map(repr, NETWORK_STARTS))}, 'human', 'ai', or regimes (0 Human, "
               f"1 AI) of shape [{N}] or [{n}, {N}]")
    if isinstance(value, (str, numbers.Integral)):
        try:
            return initial_regimes(value, n * N).view(n, N)
        except ValueError:
            raise ValueError(f"initial_regime={value!r} is invalid; allowed: {allowed}") from None
    out = torch.as_tensor(value)
    if out.shape not in ((N,), (n, N)):
        raise ValueError(
            f"initial_regime has shape {tuple(out.shape)}; allowed: {allowed}")
    return initial_regimes(out.expand(n, N).reshape(-1), n * N).view(n, N)


class NetworkOversightEnv(EnvBase):
    """``N`` AI agents, ``m`` supervisors (docs/model.md, "Networks of agents").

    One ``step`` is one decision interval for every agent of every path. The action
    ``("agents", "action")`` ``[n, N, 3]`` holds each agent's physical ``(a, e, nu)`` (checked
    against its box, never clipped). Under ``"agents"``, per agent: the single-agent
    observation pieces of :class:`~oversight_rl.envs.TurbulentOversightEnv` (``t``,
    ``quality``, ``regime``, ``initial_regime``, ``incident_counts``, ``recommendation``,
    ``incident_ages``, ``incident_mask``, ``running_reward``), the ``reward`` ``[n, N, 1]`` and
    ``info`` (``intensity``, ``recommendation_error``, ``qv``, ``reward_components``,
    ``human_time``, ``human_effort``, ``switches``, ``refused``: the take-overs refused for want
    of a free supervisor in the interval, and ``invalid``). At the root: ``free_supervisors``
    (``m`` minus the agents in the Human regime) and the shared ``done`` / ``terminated`` /
    ``truncated``. The network objective is the sum of the agents' rewards.

    Common random numbers: agent ``i`` of path ``p`` draws from the streams of (seed,
    ``path_ids[p]``, episode, agent ``i``); agent 0's are the single-agent env's streams of
    path ``p``, so one agent with one supervisor is the single-agent env bit for bit.

    Args:
        params: base model parameters (baseline if None).
        network: agents, supervisors, coupling, graph and per-agent multipliers.
        batch_size: number of paths.
        initial_regime: see :func:`network_regimes`; each reset restores it unless the reset
            tensordict carries ``("agents", "initial_regime")``.
        path_ids, seed, dtype, device, recommender, max_reported_incidents, microstep: as for
            :class:`~oversight_rl.envs.TurbulentOversightEnv`.

    Examples:
        >>> env = NetworkOversightEnv(network=Network(agents=3), batch_size=4, seed=0)
        >>> td = env.reset()
        >>> td["agents", "action"] = torch.zeros(4, 3, 3)
        >>> env.step(td)["next", "agents", "reward"].shape
        torch.Size([4, 3, 1])
    """

    batch_locked = True
    group = GROUP  # where the per-agent entries live

    def __init__(
        self,
        params: ModelParams | None = None,
        network: Network | None = None,
        batch_size: int = 1,
        initial_regime: str | int | torch.Tensor = "all_ai",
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
        self.network = network if network is not None else Network()
        if not isinstance(self.network, Network):
            raise TypeError(f"network must be a Network, got {type(self.network).__name__}")
        self.agents = N = self.network.agents
        check_memory(params, n * N, "batch_size x agents", dtype)
        super().__init__(device=device, batch_size=torch.Size([n]))
        self.params = params
        self.sim = Simulator(params, recommender, dtype, device, max_reported_incidents,
                             microstep, network=self.network)
        self.dtype = dtype
        self.initial_regime = network_regimes(initial_regime, n, self.network).to(self.device)
        if path_ids is None:
            path_ids = torch.arange(n)
        if path_ids.shape != (n,):
            raise ValueError(f"path_ids must have shape ({n},), got {tuple(path_ids.shape)}")
        self.path_ids = path_ids.long().to(self.device)
        self._state: SimState | None = None
        self._make_specs()
        p = self.params
        self._action_box = (
            torch.zeros(3, dtype=dtype, device=self.device),
            torch.tensor([p.action_max, p.effort_max, p.switch_rate_max], dtype=dtype,
                         device=self.device),
        )
        self._not_terminal = torch.tensor(_NOT_TERMINAL, device=self.device)
        self._set_seed(seed)

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        p, dt, dev = self.params, self.dtype, self.device
        n, N = self.batch_size, self.agents
        shape, size = (*n, N), self.sim.max_reported_incidents

        def per_agent(*tail, **kw):
            return Unbounded(shape=(*shape, *tail), dtype=dt, device=dev, **kw)

        info = Composite(
            intensity=per_agent(2),
            recommendation_error=per_agent(1),
            qv=per_agent(1),
            reward_components=per_agent(len(REWARD_COMPONENTS)),
            human_time=per_agent(1),
            human_effort=per_agent(1),
            switches=per_agent(1),
            refused=per_agent(1),
            invalid=Binary(n=1, shape=(*shape, 1), dtype=torch.bool, device=dev),
            shape=shape,
            device=dev,
        )
        agents = Composite(
            t=Bounded(0.0, p.horizon, shape=(*shape, 1), dtype=dt, device=dev),
            quality=per_agent(1),
            regime=Categorical(2, shape=(*shape, 1), device=dev),
            initial_regime=Categorical(2, shape=(*shape, 1), device=dev),
            incident_counts=Bounded(0.0, float("inf"), shape=(*shape, 2), dtype=dt, device=dev),
            recommendation=per_agent(1),
            incident_ages=Bounded(0.0, p.decision_interval, shape=(*shape, 2, size), dtype=dt,
                                  device=dev),
            incident_mask=Binary(n=size, shape=(*shape, 2, size), dtype=torch.bool, device=dev),
            running_reward=per_agent(1),
            info=info,
            shape=shape,
            device=dev,
        )
        m = float(self.network.supervisors)
        self.observation_spec = Composite(
            agents=agents,
            free_supervisors=Bounded(0.0, m, shape=(*n, 1), dtype=dt, device=dev),
            shape=n,
            device=dev,
        )
        high = torch.tensor([p.action_max, p.effort_max, p.switch_rate_max], dtype=dt)
        self.full_action_spec = Composite(
            agents=Composite(
                action=Bounded(low=torch.zeros(*shape, 3, dtype=dt), high=high.expand(*shape, 3),
                               shape=(*shape, 3), dtype=dt, device=dev),
                shape=shape, device=dev,
            ),
            shape=n, device=dev,
        )
        self.full_reward_spec = Composite(
            agents=Composite(reward=per_agent(1), shape=shape, device=dev), shape=n, device=dev
        )
        self.state_spec = Composite(
            agents=Composite(initial_regime=agents["initial_regime"].clone(), shape=shape,
                             device=dev),
            shape=n, device=dev,
        )
        flag = Categorical(2, shape=(*n, 1), dtype=torch.bool, device=dev)
        self.full_done_spec = Composite(
            done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=n, device=dev
        )

    # ------------------------------------------------------------------ EnvBase hooks
    def _set_seed(self, seed: int | None) -> None:
        self.seed = 0 if seed is None else check_seed("seed", seed)
        self._next_episode = torch.zeros(self.batch_size, dtype=torch.long, device=self.device)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None
        if tensordict is not None:
            if "_reset" in tensordict:
                mask = tensordict.get("_reset").reshape(self.batch_size)
            regime = tensordict.get((GROUP, "initial_regime"), None)
            if regime is not None:
                regime = network_regimes(
                    regime.reshape(*self.batch_size, self.agents), self.numel(), self.network
                ).to(self.device)
                self.initial_regime = (
                    regime if mask is None else torch.where(mask[:, None], regime,
                                                            self.initial_regime)
                )
        if self._state is None or mask is None:
            mask = torch.ones(self.batch_size, dtype=torch.bool, device=self.device)
        fresh = self.sim.initial_state(
            self.path_ids, self.initial_regime, self.seed, episode=self._next_episode
        )
        self._next_episode = torch.where(mask, self._next_episode + 1, self._next_episode)
        if self._state is None or mask.all():
            self._state = fresh
        else:
            self._state = self._state.where(mask.repeat_interleave(self.agents), fresh)
        return self._observation(self._state, outcome=None)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        state = self._state
        if state is None:
            raise RuntimeError("NetworkOversightEnv.step called before reset")
        if int(state.microstep.max()) >= self.sim.steps_per_episode:
            raise RuntimeError(
                "NetworkOversightEnv.step called on paths that reached the horizon; reset them "
                "first (the '_reset' mask, or step_and_maybe_reset)"
            )
        shape = (*self.batch_size, self.agents, 3)
        action = check_action(tensordict.get((GROUP, "action")), shape, self._action_box,
                              self.dtype)
        self._state, outcome = self.sim.advance(state, action.reshape(-1, 3))
        return self._observation(self._state, outcome)

    # ------------------------------------------------------------------ helpers
    def _observation(self, state: SimState, outcome) -> TensorDictBase:
        n, N, dtype, sim, p = self.batch_size, self.agents, self.dtype, self.sim, self.params
        rows = state.x.shape[0]
        t = state.microstep.to(dtype) * p.microstep
        if outcome is None:
            zeros = torch.zeros(rows, 1, dtype=dtype, device=self.device)
            size = sim.max_reported_incidents
            ages = torch.zeros(rows, 2, size, dtype=dtype, device=self.device)
            mask = torch.zeros(rows, 2, size, dtype=torch.bool, device=self.device)
            effort = torch.where(state.regime == HUMAN, 0.0, p.ai_effort).to(dtype)
            intensity = sim.intensity(state.z, effort)
            components = torch.zeros(rows, len(REWARD_COMPONENTS), dtype=dtype,
                                     device=self.device)
            human_time = human_effort = switches = refused = running = zeros
            reward = None
        else:
            ages, mask, intensity = outcome.incident_ages, outcome.incident_mask, outcome.intensity
            components = outcome.reward_components
            running = reward_without_terminal(components, self._not_terminal)
            human_time = outcome.human_time[:, None]
            human_effort = outcome.human_effort[:, None]
            switches = outcome.switches[:, None]
            refused = outcome.refused[:, None]
            reward = components.sum(-1, keepdim=True)
        agents = {
            "t": t[:, None],
            "quality": state.x[:, None],
            "regime": state.regime[:, None],
            "initial_regime": self.initial_regime.reshape(-1, 1),
            "incident_counts": state.counts,
            "recommendation": torch.where(state.regime == AI, state.recommendation, 0.0)[:, None],
            "incident_ages": ages,
            "incident_mask": mask,
            "running_reward": running,
            "info": {
                "intensity": intensity,
                "recommendation_error": state.r[:, None],
                "qv": state.qv[:, None],
                "reward_components": components,
                "human_time": human_time,
                "human_effort": human_effort,
                "switches": switches,
                "refused": refused,
                "invalid": state.invalid[:, None],
            },
        }
        if reward is not None:
            agents["reward"] = reward
        agents = TensorDict(agents, batch_size=[rows], device=self.device).reshape(*n, N)
        done = (state.microstep.view(*n, N)[:, :1] >= sim.steps_per_episode)
        humans = (state.regime.view(*n, N) == HUMAN).sum(-1, keepdim=True)
        return TensorDict(
            {
                GROUP: agents,
                "free_supervisors": (self.network.supervisors - humans).to(dtype),
                "done": done,
                "terminated": done,
                "truncated": torch.zeros_like(done),
            },
            batch_size=n,
            device=self.device,
        )

    # the same fields as the single-agent env's (simulator state, episode counters, seed,
    # initial regimes [n, N], path ids): its resumable state, saved and restored alike
    get_state = TurbulentOversightEnv.get_state
    set_state = TurbulentOversightEnv.set_state

    @property
    def state(self) -> SimState:
        """The simulator state (``n N`` rows, path-major; read-only by convention)."""
        if self._state is None:
            raise RuntimeError("the environment has not been reset yet")
        return self._state
