"""One description of the simulated environment, and the env that every entry point builds.

:class:`EnvSpec` bundles what every environment of a run shares (parameters, dtype, device,
the nominal recommender, the report capacity); :func:`make_env` builds the simulator with the
Hawkes filter bank and the 46-number policy observation from it. :class:`EnvConfig` is the
Hydra schema of the ``env`` group, and :meth:`EnvSpec.from_config` turns a composed config into
a spec.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch
from torchrl.envs import Compose, TransformedEnv

from oversight_rl.envs.network import GROUP, NetworkOversightEnv
from oversight_rl.envs.resources import check_device, check_memory
from oversight_rl.envs.transforms import OBSERVATIONS, HawkesFilterBank, PolicyObservation
from oversight_rl.envs.turbulent_oversight import TurbulentOversightEnv
from oversight_rl.physics.network import SCALES, Network
from oversight_rl.physics.params import ModelParams, as_params
from oversight_rl.physics.recommender import NominalRecommender
from oversight_rl.physics.simulator import MICROSTEPS

DTYPES = {"float32": torch.float32, "float64": torch.float64}


def torch_dtype(name: str | torch.dtype, field_name: str = "env.dtype") -> torch.dtype:
    """``torch.float32`` or ``torch.float64`` from its name (or itself)."""
    resolved = DTYPES.get(name) if isinstance(name, str) else name
    if resolved not in DTYPES.values():
        raise ValueError(f"{field_name}={name!r} is not supported; allowed: {sorted(DTYPES)}")
    return resolved


def check_observation(name: str, observation: str, agents: int) -> None:
    """Refuse an observation other than ``public`` and ``full``, or ``full`` on a network."""
    if observation not in OBSERVATIONS:
        raise ValueError(f"{name}={observation!r} is not supported; allowed: "
                         f"{sorted(OBSERVATIONS)}")
    if observation != "public" and agents > 1:
        raise ValueError(f"{name}={observation!r} is for one agent; allowed with "
                         f"env.agents={agents}: 'public'")


@dataclass
class AgentScales:
    """Per-agent multipliers of a network (``env.agent_scales``): one number for every agent
    or a list of ``env.agents``; they multiply ``env.params``' own scales."""

    excitation_scale: Any = 1.0
    human_cost_scale: Any = 1.0
    switch_fee_scale: Any = 1.0
    mu_scale: Any = 1.0


@dataclass
class EnvConfig:
    """The ``env`` config group: model parameters, numerical settings and the network
    (``env.agents`` AI agents, ``env.supervisors`` of them supervised at most at once, the
    coupling ``env.coupling`` over ``env.graph``; one agent is the single-agent model) and the
    policy's observation (``env.observation``: ``public`` or ``full``, see :class:`EnvSpec`)."""

    params: ModelParams = field(default_factory=ModelParams)
    dtype: str = "float32"
    device: str = "cpu"
    max_reported_incidents: int = 8
    microstep: str = "eager"
    agents: int = 1
    supervisors: int = 1
    coupling: float = 0.0
    graph: Any = "complete"
    agent_scales: AgentScales = field(default_factory=AgentScales)
    observation: str = "public"

    def network(self) -> Network:
        """The validated network of these settings (errors name the ``env.`` setting)."""
        scales = {name: getattr(self.agent_scales, name) for name in SCALES}
        try:
            net = Network(self.agents, self.supervisors, self.coupling, self.graph, **scales)
            net.check_stable(self.params)
        except ValueError as err:
            where = "env.agent_scales." if str(err).startswith(SCALES) else "env."
            raise ValueError(f"{where}{err}") from None
        return net

    def __post_init__(self) -> None:
        torch_dtype(self.dtype)
        self.network()  # the network's settings and its stability, each refused by name
        check_observation("env.observation", self.observation, self.agents)
        if self.microstep not in MICROSTEPS:
            raise ValueError(
                f"env.microstep={self.microstep!r} is not supported; allowed: {list(MICROSTEPS)}"
            )
        if self.microstep == "compiled" and (self.dtype != "float32" or self.device != "cpu"):
            raise ValueError(
                "env.microstep='compiled' runs in float32 on the CPU; got "
                f"env.dtype={self.dtype!r}, env.device={self.device!r} (use env.microstep=eager)"
            )
        check_device("env.device", self.device)
        if isinstance(self.max_reported_incidents, bool) or self.max_reported_incidents < 1:
            raise ValueError(
                f"env.max_reported_incidents={self.max_reported_incidents!r} is out of range; "
                "allowed: integers >= 1"
            )


@dataclass(frozen=True)
class EnvSpec:
    """What every environment of a run shares.

    Args:
        params: the model parameters.
        dtype: float32 or float64 (a torch dtype or its name).
        device: torch device of the simulation.
        max_reported_incidents: padded length of the per-channel incident report.
        microstep: ``"eager"`` or ``"compiled"`` (see :class:`~oversight_rl.physics.Simulator`).
        recommender: the nominal recommender of ``params`` (solved or loaded from its cache
            when None).
        network: the agents and supervisors (one agent by default). A network of one agent
            is folded into ``params`` (its multipliers applied): the single-agent model.
        observation: the policy's observation, ``"public"`` (what a supervisor sees, 46
            numbers at baseline) or ``"full"`` (one agent: the public observation and what
            only the oracle sees, the AI's error ``R`` and the raw recommendation in both
            regimes; :data:`~oversight_rl.envs.transforms.OBSERVATIONS`).

    Examples:
        >>> spec = EnvSpec(ModelParams(excitation_scale=1.5))
        >>> env = make_env(spec, 8, "split", seed=0)
        >>> env.reset()["observation"].shape
        torch.Size([8, 46])
    """

    params: ModelParams = field(default_factory=ModelParams)
    dtype: torch.dtype = torch.float32
    device: str = "cpu"
    max_reported_incidents: int = 8
    recommender: NominalRecommender | None = None
    microstep: str = "eager"
    network: Network = field(default_factory=Network)
    observation: str = "public"

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", as_params(self.params))
        if not isinstance(self.network, Network):
            raise TypeError(f"network must be a Network, got {type(self.network).__name__}")
        if self.network.agents == 1:
            object.__setattr__(self, "params", self.network.agent_params(self.params)[0])
            object.__setattr__(self, "network", Network())
        self.network.check_stable(self.params)
        check_observation("observation", self.observation, self.network.agents)
        object.__setattr__(self, "dtype", torch_dtype(self.dtype, "dtype"))
        check_device("device", self.device)
        check_memory(self.params, 1, "paths")  # the noise tables (horizon), before any solve
        if self.recommender is None:
            object.__setattr__(self, "recommender", NominalRecommender(self.params))

    @classmethod
    def from_config(cls, cfg: EnvConfig, recommender: NominalRecommender | None = None) -> EnvSpec:
        """The spec of a validated ``env`` config."""
        return cls(cfg.params, cfg.dtype, cfg.device, cfg.max_reported_incidents, recommender,
                   cfg.microstep, cfg.network(), cfg.observation)


def make_env(
    spec: EnvSpec,
    batch_size: int,
    initial_regime: int | str | torch.Tensor,
    *,
    filters: bool = True,
    path_ids: torch.Tensor | None = None,
    seed: int = 0,
) -> TransformedEnv:
    """The simulator with the filter bank (zero when ``filters`` is False) and the policy
    observation."""
    check_spec(spec, "make_env")
    if spec.network.agents > 1:
        raise ValueError(
            f"make_env builds the single-agent env; env.agents={spec.network.agents} is a "
            "network: use make_network_env (this entry point runs one agent: allowed "
            "env.agents=1)"
        )
    base = TurbulentOversightEnv(
        spec.params,
        batch_size=batch_size,
        initial_regime=initial_regime,
        path_ids=path_ids,
        seed=seed,
        dtype=spec.dtype,
        device=spec.device,
        recommender=spec.recommender,
        max_reported_incidents=spec.max_reported_incidents,
        microstep=spec.microstep,
    )
    transforms = Compose(
        HawkesFilterBank(spec.params.filter_rates, enabled=filters),
        PolicyObservation(OBSERVATIONS[spec.observation]),
    )
    return TransformedEnv(base, transforms)


def make_network_env(
    spec: EnvSpec,
    batch_size: int,
    initial_regime: str | int | torch.Tensor,
    *,
    filters: bool = True,
    path_ids: torch.Tensor | None = None,
    seed: int = 0,
) -> TransformedEnv:
    """The network env of ``spec.network`` with the filter bank of every agent (zero when
    ``filters`` is False) and every agent's 46-number observation ``("agents",
    "observation")``; one agent's is the single-agent env's observation.

    Examples:
        >>> spec = EnvSpec(network=Network(agents=3, supervisors=1))
        >>> env = make_network_env(spec, 8, "split", seed=0)
        >>> env.reset()["agents", "observation"].shape
        torch.Size([8, 3, 46])
    """
    check_spec(spec, "make_network_env")
    base = NetworkOversightEnv(
        spec.params,
        spec.network,
        batch_size=batch_size,
        initial_regime=initial_regime,
        path_ids=path_ids,
        seed=seed,
        dtype=spec.dtype,
        device=spec.device,
        recommender=spec.recommender,
        max_reported_incidents=spec.max_reported_incidents,
        microstep=spec.microstep,
    )
    bank = HawkesFilterBank(
        spec.params.filter_rates,
        ages_key=(GROUP, "incident_ages"),
        mask_key=(GROUP, "incident_mask"),
        time_key=(GROUP, "t"),
        out_key=(GROUP, "filters"),
        enabled=filters,
    )
    return TransformedEnv(base, Compose(bank, PolicyObservation(group=GROUP)))


def check_spec(spec, name: str) -> None:
    """Refuse (``TypeError`` naming the argument) a ``spec`` of ``name`` that is not an
    :class:`EnvSpec`."""
    if not isinstance(spec, EnvSpec):
        wrap = " (wrap it: EnvSpec(params))" if isinstance(spec, ModelParams) else ""
        raise TypeError(f"{name}: spec= is a {type(spec).__name__}{wrap}; allowed: an EnvSpec, "
                        f"e.g. {name}(EnvSpec(ModelParams(...)), ...)")
