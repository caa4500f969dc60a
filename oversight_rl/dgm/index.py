"""The index policy of a network of agents, and the static assignment under the oracle's Human
controls (docs/model.md section 11.6).

Every agent's priority is the solved single-agent oracle's advantage of supervision at its own
state, ``V_Human(s^i) - V_AI(s^i)`` (an oracle solved at the human cost ``k0 + lambda`` gives
the index at the price ``lambda``), less a ``threshold``. At each decision epoch
(:func:`allocate`): the AI agents of highest positive priority, as many as supervisors are
free, request a take-over, the other AI agents stay; a Human agent hands back once its priority
falls below minus the switching fee. The requested intensities are the oracle's own,
``clip((gain - chi) / kappa, 0, nu_max)`` with the gain of the switch, so one agent under one
supervisor is the oracle's policy; the Human controls ``(a, e)`` are the oracle's greedy ones.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

import torch
from tensordict import TensorDictBase

from oversight_rl.common.checks import check_range
from oversight_rl.dgm.checkpoint import load_policy
from oversight_rl.dgm.greedy import GreedyHJBPolicy
from oversight_rl.envs.network import GROUP
from oversight_rl.envs.policy import Policy
from oversight_rl.evaluation.baselines import StaticAssignmentPolicy, human_controls_where
from oversight_rl.physics.network import Network
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.regimes import AI, HUMAN


def allocate(priority: torch.Tensor, regime: torch.Tensor, free: torch.Tensor,
             fee: float | torch.Tensor, rate_cost: float | torch.Tensor,
             rate_max: float | torch.Tensor) -> torch.Tensor:
    """Switching intensities ``[n, N]`` of the index rule.

    Args:
        priority: every agent's priority ``[n, N]``.
        regime: every agent's regime ``[n, N]`` (0 Human, 1 AI).
        free: free supervisors per path ``[n]``.
        fee: the switching fee ``chi``; rate_cost: ``kappa``; rate_max: ``nu_max`` (numbers, or
            one per agent ``[N]``).

    Returns:
        For the AI agents of positive priority ranked below ``free`` (highest first, the lower
        index on ties) ``clip((priority - chi) / kappa, 0, nu_max)``; for the Human agents
        ``clip((-priority - chi) / kappa, 0, nu_max)`` (positive once the priority is below
        ``-chi``); 0 for the other AI agents.

    Examples:
        >>> allocate(torch.tensor([[1.0, 3.0, 2.0]]), torch.tensor([[1, 1, 1]]),
        ...          torch.tensor([1]), 0.2, 0.3, 4.0).tolist()
        [[0.0, 4.0, 0.0]]
    """
    ai = regime == AI
    candidate = ai & (priority > 0)
    score = torch.where(candidate, priority, -math.inf)
    rank = score.argsort(dim=-1, descending=True, stable=True).argsort(dim=-1)
    take = candidate & (rank < free.reshape(-1, 1))
    rate_max = torch.as_tensor(rate_max, dtype=priority.dtype, device=priority.device)
    take_rate = ((priority - fee) / rate_cost).clamp(min=0.0).minimum(rate_max)
    back_rate = ((-priority - fee) / rate_cost).clamp(min=0.0).minimum(rate_max)
    return torch.where(take, take_rate, torch.where(ai, torch.zeros_like(priority), back_rate))


def oracle_prices(solved: ModelParams | Sequence[ModelParams], network: Network,
                  params: ModelParams) -> list[float]:
    """The price ``lambda^i = (s_oracle - s_i) k0`` of each agent of an oracle solved for the
    parameters ``solved`` (``s``: ``human_cost_scale``); ``solved`` is one oracle's parameters
    for every agent or a list of one per agent.

    Raises:
        ValueError: unless every agent's parameters equal its oracle's but for the human cost,
            and the oracle's human cost is at least the agent's (``lambda >= 0``).
    """
    agents = network.agent_params(params)
    if isinstance(solved, ModelParams):
        solved = [solved] * len(agents)
    if len(solved) != len(agents):
        raise ValueError(f"policy.oracle lists {len(solved)} oracles; allowed: one, or one per "
                         f"agent (agents={len(agents)})")
    prices = []
    for i, (agent, mine) in enumerate(zip(agents, solved, strict=True)):
        same = dataclasses.replace(agent, human_cost_scale=mine.human_cost_scale)
        if same != mine:
            a, b = same.to_dict(), mine.to_dict()
            differ = [f"{k}={a[k]} (oracle: {b[k]})" for k in a if a[k] != b[k]]
            raise ValueError(f"policy.oracle was solved for other parameters than agent {i}'s: "
                             f"{', '.join(differ)}; allowed: an oracle of the agent's parameters "
                             "but for human_cost_scale (the price), one for every agent or a "
                             "list of one per agent")
        price = (mine.human_cost_scale - agent.human_cost_scale) * agent.human_fixed_cost
        if price < -1e-12:
            raise ValueError(
                f"policy.oracle has human_cost_scale={mine.human_cost_scale}, below agent {i}'s "
                f"{agent.human_cost_scale}: a negative price; allowed: an oracle of human cost "
                "at least the agent's (lambda >= 0)")
        prices.append(max(price, 0.0))
    return prices


def _each_agent(items: list, agents: int) -> list:
    """One item per agent: the one item repeated, or the list of one per agent."""
    return items * agents if len(items) == 1 else items


def _advantage(oracle: GreedyHJBPolicy, rows: TensorDictBase) -> torch.Tensor:
    """``V_Human - V_AI`` of ``oracle`` at the agents' ``rows`` (the values alone: no
    derivatives)."""
    inputs = oracle.hjb.inputs(oracle.points(rows))
    with torch.no_grad():
        return oracle.values[HUMAN](inputs) - oracle.values[AI](inputs)


class OracleHumanControls:
    """The oracle's greedy Human ``(a, e)`` ``[rows, 2]`` at the agents' rows of a network."""

    def __init__(self, oracle: GreedyHJBPolicy) -> None:
        self.oracle = oracle

    def check_network(self, network: Network, params: ModelParams) -> None:
        oracle_prices(self.oracle.hjb.params, network, params)

    def __call__(self, agents: TensorDictBase) -> torch.Tensor:
        human = self.oracle.hjb.greedy_controls(
            HUMAN, self.oracle.human_local(self.oracle.points(agents)))
        return torch.stack([human.action, human.effort], -1)


class IndexPolicy(Policy):
    """The index policy (module docstring) of solved single-agent oracles.

    Args:
        oracle: the oracle's greedy policy (its value networks ``V_0``, ``V_1``) for every
            agent, or a list of one per agent (agents of different parameters).
        threshold: subtracted from every priority (``>= 0``; docs/model.md section 11.6 says
            what it approximates).
        name: label in tables (default ``Index(lambda=..., threshold=...)``).
    """

    envs = ("network",)

    def __init__(self, oracle: GreedyHJBPolicy | Sequence[GreedyHJBPolicy],
                 threshold: float = 0.0, name: str | None = None) -> None:
        oracles = [oracle] if isinstance(oracle, GreedyHJBPolicy) else list(oracle)
        if not oracles or any(not o.hjb.switching for o in oracles):
            raise ValueError("policy.oracle holds the pure_human benchmark; allowed: a solve "
                             "folder of benchmark=oracle")
        check_range("policy.threshold", threshold, 0.0)
        self.oracles, self.threshold, self.name = oracles, float(threshold), name
        self._controls = [OracleHumanControls(o) for o in oracles]
        self.prices: list[float] | None = None

    def check_network(self, network: Network, params: ModelParams) -> None:
        """Refuse an oracle of other parameters; record each agent's price."""
        solved = [o.hjb.params for o in self.oracles]
        self.prices = oracle_prices(solved[0] if len(solved) == 1 else solved, network, params)

    def priority(self, agents: TensorDictBase) -> torch.Tensor:
        """Every agent's priority ``[n, N]``: its oracle's ``V_Human - V_AI`` less the
        threshold."""
        shape = agents.batch_size
        if len(self.oracles) == 1:  # one oracle: every agent's rows at once
            return _advantage(self.oracles[0], agents.reshape(-1)).reshape(shape) - self.threshold
        oracles = _each_agent(self.oracles, shape[1])
        columns = [_advantage(o, agents[:, i]) for i, o in enumerate(oracles)]
        return torch.stack(columns, 1) - self.threshold

    def human_controls(self, agents: TensorDictBase, needed: torch.Tensor) -> torch.Tensor:
        """The oracles' greedy Human ``(a, e)`` ``[n, N, 2]`` where ``needed`` (the Human agents
        and those asking to take over), zero elsewhere (:func:`human_controls_where`)."""
        dtype = agents.get("quality").dtype
        if len(self.oracles) == 1:
            return human_controls_where(needed, agents, self._controls[0], dtype)
        columns = [human_controls_where(needed[:, i], agents[:, i], controls, dtype)
                   for i, controls in enumerate(_each_agent(self._controls, needed.shape[1]))]
        return torch.stack(columns, 1)

    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase:
        agents = tensordict.get(GROUP)
        priority = self.priority(agents)
        regime = agents.get("regime").squeeze(-1)
        params = [o.hjb.params for o in _each_agent(self.oracles, agents.batch_size[1])]

        def per_agent(name: str) -> torch.Tensor:
            return priority.new_tensor([getattr(p, name) for p in params])

        nu = allocate(priority, regime,
                      tensordict.get("free_supervisors").squeeze(-1).round().long(),
                      per_agent("switch_fee_scaled"), per_agent("switch_rate_cost"),
                      per_agent("switch_rate_max"))
        human = self.human_controls(agents, (regime == HUMAN) | (nu > 0))
        action = torch.cat([human, nu[..., None]], -1)
        return tensordict.set((GROUP, "action"), action.to(agents.get("quality").dtype))

    def __repr__(self) -> str:
        if self.name:
            return self.name
        prices = sorted(set(self.prices or ()))
        price = f"lambda={prices[0]:g}, " if len(prices) == 1 else ""
        oracles = f"{len(self.oracles)} oracles, " if len(self.oracles) > 1 else ""
        return f"Index({oracles}{price}threshold={self.threshold:g})"


def _oracle(oracle: str | Path | None, quadrature: int) -> GreedyHJBPolicy:
    if oracle is None:
        raise ValueError("policy.oracle is not set; allowed: a solve folder of benchmark=oracle "
                         "(e.g. policy.oracle=outputs/reports/oracle)")
    if not Path(oracle, "network.pt").is_file():
        raise ValueError(f"policy.oracle={oracle} holds no solved network (network.pt); "
                         "allowed: a solve folder of benchmark=oracle")
    return load_policy(oracle, quadrature)


def index(oracle: str | Path | Sequence[str | Path] | None = None, threshold: float = 0.0,
          quadrature: int = 3) -> IndexPolicy:
    """The index policy of the oracle in the solve folder ``oracle``, or of a list of one solve
    folder per agent (``policy=index``)."""
    if isinstance(oracle, (str, Path)) or oracle is None:
        return IndexPolicy(_oracle(oracle, quadrature), threshold)
    return IndexPolicy([_oracle(folder, quadrature) for folder in oracle], threshold)


def static(oracle: str | Path | None = None, action: float = 0.5, effort: float = 0.5,
           quadrature: int = 3) -> StaticAssignmentPolicy:
    """The static assignment (``policy=static``): Human controls ``(action, effort)``, or the
    oracle's greedy ones when ``oracle`` is a solve folder."""
    if oracle is None:
        return StaticAssignmentPolicy(action, effort)
    return StaticAssignmentPolicy(human_controls=OracleHumanControls(_oracle(oracle, quadrature)),
                                  name="Static(oracle controls)")
