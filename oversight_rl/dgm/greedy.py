"""The greedy policy of a solved benchmark HJB, deployed in the simulator's evaluator.

At each decision epoch :class:`GreedyHJBPolicy` reads the state it is entitled to: ``t``,
``quality`` (X), ``regime``, the filter bank restricted to the kernel's active filters (the
public ``"filters"`` of :class:`~oversight_rl.envs.transforms.HawkesFilterBank` equal the
simulator's state), and for the oracle the recommendation error ``R`` from
``("info", "recommendation_error")``. It differentiates the networks, maximises the
Hamiltonian (:meth:`~oversight_rl.dgm.hjb.BenchmarkHJB.greedy_controls`) and commits
``(a, e, nu)`` for the interval:

* ``(a, e)``: the Human regime's greedy controls (from ``W`` or ``V_0``) on every path, also
  under the AI, so that a switch inside the interval hands over to a sensible committed action;
* ``nu``: 0 for the Pure Human benchmark; ``clip((V_{1-i} - V_i - chi) / kappa, 0, nu_max)``
  in the current regime ``i`` for the oracle.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase

from oversight_rl.dgm.hjb import BenchmarkHJB, Local, StatePoints
from oversight_rl.envs.policy import Policy
from oversight_rl.physics.regimes import AI, HUMAN


class GreedyHJBPolicy(Policy):
    """Greedy controls of solved value networks, as a policy for the :class:`Evaluator`.

    Args:
        hjb: the HJB system the networks solve.
        values: the value networks, indexed by regime.
        quadrature: Gauss-Legendre points of the jump expectations (default 3, as in training;
            exact for polynomials of degree 5 in the mark, the audits use 5).
        filters_key: where the observation carries the public filter bank ``[n, 2, K_all]``.
        name: label used in progress bars and tables.

    Examples:
        >>> from oversight_rl.evaluation.evaluator import Evaluator  # doctest: +SKIP
        >>> policy = GreedyHJBPolicy(hjb, networks)  # doctest: +SKIP
        >>> records = Evaluator(EnvSpec(params), paths=4096).run(policy)  # doctest: +SKIP
    """

    def __init__(
        self,
        hjb: BenchmarkHJB,
        values: Sequence[torch.nn.Module],
        quadrature: int = 3,
        filters_key: str = "filters",
        name: str | None = None,
    ) -> None:
        if len(values) != len(hjb.regimes):
            raise ValueError(f"{type(hjb).__name__} needs {len(hjb.regimes)} network(s), "
                             f"got {len(values)}")
        self.hjb, self.values = hjb, list(values)
        self.quadrature, self.filters_key = int(quadrature), filters_key
        self.starts = hjb.starts
        self.name = name or ("Oracle" if hjb.switching else "PureHuman")
        first = next(iter(self.values[0].parameters()), None)
        self.dtype = first.dtype if first is not None else torch.float32

    def points(self, tensordict: TensorDictBase) -> StatePoints:
        """The states the policy is entitled to, from an evaluator observation."""
        filters = tensordict.get(self.filters_key)
        if filters is None:
            raise KeyError(f"the observation lacks {self.filters_key!r}: run the policy in an env "
                           "with the HawkesFilterBank transform (evaluation.make_env)")
        zeta = None
        if self.hjb.with_error:
            zeta = tensordict.get(("info", "recommendation_error")).squeeze(-1)
        return StatePoints(
            t=tensordict.get("t").squeeze(-1),
            x=tensordict.get("quality").squeeze(-1),
            z=filters[..., self.hjb.active.to(filters.device)],
            zeta=zeta,
        ).to(self.dtype)

    def human_local(self, points: StatePoints) -> Local:
        """The Human value's :class:`~oversight_rl.dgm.hjb.Local` at ``points`` (detached):
        ``value`` is ``V_0`` (for the oracle ``value_other`` is ``V_1``)."""
        with torch.enable_grad():  # only the Human value needs derivatives and jumps
            return self.hjb.local(self.values, points, self.quadrature, create_graph=False,
                                  regimes=(HUMAN,))[HUMAN].detach()

    def controls(self, points: StatePoints, regime: torch.Tensor) -> torch.Tensor:
        """Committed ``(a, e, nu)`` ``[n, 3]`` at ``points`` in the current ``regime``."""
        loc = self.human_local(points)
        human = self.hjb.greedy_controls(HUMAN, loc)
        switch = human.switch
        if self.hjb.switching:  # in AI mode: from V_1 towards V_0
            ai_switch = self.hjb.switching_intensity(loc.value_other, loc.value)
            switch = torch.where(regime == AI, ai_switch, switch)
        return torch.stack([human.action, human.effort, switch], dim=-1)

    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase:
        reference = tensordict.get("quality")
        regime = tensordict.get("regime").squeeze(-1)
        action = self.controls(self.points(tensordict), regime)
        return tensordict.set("action", action.to(reference.dtype))

    def __repr__(self) -> str:
        return self.name
