"""A network of AI agents under a team of supervisors (docs/model.md, "Networks of agents").

:class:`Network` holds what the network adds to the single-agent model: the number of agents
``N``, the number of supervisors ``m`` (at most ``m`` agents in the Human regime at once), the
cross-agent coupling ``c`` over a 0/1 graph ``G`` and the per-agent multipliers. Agent ``i``'s
type-``k`` incidents are excited by

    lambda^{i,k} = mu^i_k + (1 - e_bar^i) sum_l A^i_kl (H^{i,l} + c sum_{j != i} G_ij H^{j,l})

The network's branching ratio is the spectral radius of the ``2N x 2N`` block matrix
``A^i (delta_ij + c G_ij)`` times the kernel integral; a ratio ``>= 1`` is refused.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from oversight_rl.physics.params import ModelParams

GRAPHS = ("complete", "ring", "star")
SCALES = ("excitation_scale", "human_cost_scale", "switch_fee_scale", "mu_scale")


@dataclass(frozen=True)
class Network:
    """The network settings (validated at construction; ``ValueError`` names the setting).

    Args:
        agents: ``N >= 1``.
        supervisors: ``m`` in ``[1, N]``.
        coupling: ``c >= 0`` (0: independent agents).
        graph: ``"complete"``, ``"ring"``, ``"star"`` (agent 0 is the hub) or an ``N x N``
            0/1 matrix with zero diagonal; ``G_ij = 1`` when agent ``j``'s incidents excite
            agent ``i``'s.
        excitation_scale, human_cost_scale, switch_fee_scale, mu_scale: per-agent multipliers
            of the base parameters' ``A``, ``k0``, ``chi`` and ``mu`` (one value for every
            agent or a list of ``N``); they multiply the base parameters' own scales.

    Examples:
        >>> net = Network(agents=3, coupling=0.2, excitation_scale=[1, 1, 1.5])
        >>> net.adjacency.tolist()
        [[0, 1, 1], [1, 0, 1], [1, 1, 0]]
        >>> round(Network(agents=3, coupling=0.2).branching_ratio(ModelParams()), 6)
        0.7
    """

    agents: int = 1
    supervisors: int = 1
    coupling: float = 0.0
    graph: str | Sequence[Sequence[int]] = "complete"
    excitation_scale: float | Sequence[float] = 1.0
    human_cost_scale: float | Sequence[float] = 1.0
    switch_fee_scale: float | Sequence[float] = 1.0
    mu_scale: float | Sequence[float] = 1.0

    def __post_init__(self) -> None:
        n = self.agents
        if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
            raise ValueError(f"agents={n!r} is out of range; allowed: integers >= 1")
        set_ = object.__setattr__
        set_(self, "agents", int(n))
        m = self.supervisors
        if isinstance(m, bool) or not isinstance(m, numbers.Integral) or not 1 <= m <= n:
            raise ValueError(
                f"supervisors={m!r} is out of range; allowed: integers in [1, agents={n}]")
        set_(self, "supervisors", int(m))
        c = self.coupling
        if isinstance(c, bool) or not isinstance(c, numbers.Real) or not 0 <= c < math.inf:
            raise ValueError(f"coupling={c!r} is out of range; allowed: finite numbers >= 0")
        set_(self, "coupling", float(c))
        set_(self, "graph", _graph(self.graph, n))
        for name in SCALES:
            set_(self, name, _per_agent(name, getattr(self, name), n))

    @property
    def adjacency(self) -> np.ndarray:
        """``G`` as an ``N x N`` int array."""
        return np.array(self.graph, dtype=np.int64).reshape(self.agents, self.agents)

    @property
    def identical(self) -> bool:
        """Whether every agent has the same multipliers."""
        return all(len(set(getattr(self, name))) == 1 for name in SCALES)

    @property
    def coupled(self) -> bool:
        """Whether any agent's incidents excite another's (``c > 0`` and an edge)."""
        return self.coupling > 0 and bool(self.adjacency.any())

    def agent_params(self, params: ModelParams) -> list[ModelParams]:
        """Each agent's single-agent parameters: ``params`` with its multipliers applied."""
        self.check_stable(params)
        out = []
        for i in range(self.agents):
            mu = self.mu_scale[i]
            out.append(dataclasses.replace(
                params,
                excitation_scale=params.excitation_scale * self.excitation_scale[i],
                human_cost_scale=params.human_cost_scale * self.human_cost_scale[i],
                switch_fee_scale=params.switch_fee_scale * self.switch_fee_scale[i],
                baseline_state=params.baseline_state * mu,
                baseline_action=params.baseline_action * mu,
            ))
        return out

    def block_matrix(self, params: ModelParams) -> np.ndarray:
        """The ``2N x 2N`` matrix with blocks ``A^i (delta_ij + c G_ij)`` (row block ``i``)."""
        weights = np.eye(self.agents) + self.coupling * self.adjacency
        blocks = [
            [s * params.excitation_matrix * weights[i, j] for j in range(self.agents)]
            for i, s in enumerate(self.excitation_scale)
        ]
        return np.block(blocks)

    def branching_ratio(self, params: ModelParams) -> float:
        """Spectral radius of :meth:`block_matrix` times the kernel integral
        ``1 / (rho (beta - 1))``: the mean number of incidents (over all agents) that one
        incident triggers without effort. Equals ``params.branching_ratio`` for one agent."""
        radius = float(np.max(np.abs(np.linalg.eigvals(self.block_matrix(params)))))
        if radius == 0.0:
            return 0.0
        if params.kernel_beta <= 1.0:
            return math.inf
        return radius / (params.kernel_rho * (params.kernel_beta - 1.0))

    def largest_coupling(self, params: ModelParams) -> float | None:
        """For identical agents, the coupling at which the ratio reaches 1:
        ``(1 / r_1 - 1) / rho(G)`` with ``r_1`` one agent's ratio (``rho(G) = N - 1`` on the
        complete graph); None for heterogeneous agents or a graph without edges."""
        graph_radius = float(np.max(np.abs(np.linalg.eigvals(self.adjacency))))
        single = dataclasses.replace(self, agents=1, supervisors=1, graph="complete",
                                     **{name: getattr(self, name)[0] for name in SCALES})
        ratio = single.branching_ratio(params)
        if not self.identical or graph_radius < 1e-12 or ratio == 0.0:
            return None
        return (1.0 / ratio - 1.0) / graph_radius

    def check_stable(self, params: ModelParams) -> None:
        """Raise ``ValueError`` with the number if the network's incident process is
        explosive (unless ``params.allow_explosive``)."""
        ratio = self.branching_ratio(params)
        if ratio < 1.0 or params.allow_explosive:
            return
        limit = self.largest_coupling(params)
        hint = (
            f"; for these identical agents on this graph: coupling < {limit:.6g}"
            if limit is not None and limit > 0 else ""
        )
        raise ValueError(
            f"coupling={self.coupling:g}: the network's branching ratio is {ratio:.4g} >= 1 "
            f"(spectral radius of the 2N x 2N matrix A^i (delta_ij + c G_ij) x kernel integral, "
            f"agents={self.agents}): the incident process is explosive; allowed: branching "
            f"ratio < 1{hint} (params.allow_explosive=true to study the thinning bound)"
        )


def _graph(value, n: int) -> tuple[tuple[int, ...], ...]:
    """The adjacency of a named graph or a validated explicit 0/1 matrix, as nested tuples."""
    if isinstance(value, str):
        if value not in GRAPHS:
            raise ValueError(
                f"graph={value!r} is not supported; allowed: {', '.join(GRAPHS)} or a 0/1 "
                f"matrix of shape {n} x {n} with zero diagonal")
        g = np.zeros((n, n), dtype=np.int64)
        if value == "complete":
            g = 1 - np.eye(n, dtype=np.int64)
        elif value == "ring":
            for i in range(n):
                for j in ((i - 1) % n, (i + 1) % n):
                    if j != i:
                        g[i, j] = 1
        else:
            g[0, 1:] = g[1:, 0] = 1
        return tuple(map(tuple, g.tolist()))
    try:
        g = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        g = None
    allowed = f"allowed: {', '.join(GRAPHS)} or a 0/1 matrix of shape {n} x {n} with zero diagonal"
    if g is None or g.shape != (n, n):
        shape = "not a matrix" if g is None else f"shape {g.shape}"
        raise ValueError(f"graph={value!r} has {shape}; {allowed}")
    if not np.isin(g, (0.0, 1.0)).all():
        raise ValueError(f"graph={value!r} has entries other than 0 and 1; {allowed}")
    if np.diag(g).any():
        raise ValueError(f"graph={value!r} has a non-zero diagonal; {allowed}")
    return tuple(map(tuple, g.astype(np.int64).tolist()))


def _per_agent(name: str, value, n: int) -> tuple[float, ...]:
    """One non-negative finite multiplier per agent from one value or a list of ``n``."""
    values = [value] if isinstance(value, numbers.Real) else value
    if isinstance(values, (str, bytes)) or not isinstance(values, Sequence):
        try:
            values = list(values)
        except TypeError:
            values = None
    if values is None or (len(values) != n and len(values) != 1) or not all(
        isinstance(v, numbers.Real) and not isinstance(v, bool) and 0 <= v < math.inf
        for v in values
    ):
        raise ValueError(
            f"{name}={value!r} is invalid; allowed: one finite number >= 0 or a list of "
            f"agents={n} of them")
    return tuple(float(v) for v in values) * (n if len(values) == 1 else 1)
