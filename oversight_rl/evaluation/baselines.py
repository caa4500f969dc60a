"""Fixed benchmark policies: pure AI and constant controls, and for a network of agents pure AI
and the static assignment (docs/model.md section 11.6).

All follow the policy contract of :mod:`oversight_rl.envs.policy`.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDictBase

from oversight_rl.common.checks import check_range
from oversight_rl.envs.network import GROUP
from oversight_rl.envs.policy import Policy
from oversight_rl.physics.network import Network
from oversight_rl.physics.regimes import AI, HUMAN


class ConstantPolicy(Policy):
    """Commits the same ``(a, e, nu)`` at every decision epoch.

    Examples:
        >>> policy = ConstantPolicy(action=0.4, effort=0.5, switch_rate=0.0)
        >>> policy.starts
        ('ai_start', 'human_start')
    """

    def __init__(self, action: float = 0.5, effort: float = 0.5, switch_rate: float = 0.0):
        controls = {"action": action, "effort": effort, "switch_rate": switch_rate}
        for name, value in controls.items():  # the env checks the box; here, the kind
            check_range(f"policy.{name}", value, 0.0)
        self.controls = (float(action), float(effort), float(switch_rate))

    def check_params(self, params) -> None:
        """Raise ``ValueError`` naming the control outside the model's action box.

        Examples:
            >>> from oversight_rl.physics.params import ModelParams
            >>> ConstantPolicy(switch_rate=9.0).check_params(ModelParams())
            Traceback (most recent call last):
            ...
            ValueError: policy.switch_rate=9.0 is out of range; allowed: [0.0, 4.0] (env.params...
        """
        bounds = ("action_max", "effort_max", "switch_rate_max")
        for name, value, bound in zip(("action", "effort", "switch_rate"), self.controls, bounds,
                                      strict=True):
            try:
                check_range(f"policy.{name}", value, 0.0, float(getattr(params, bound)))
            except ValueError as err:
                raise ValueError(f"{err} (env.params.{bound})") from None

    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase:
        reference = tensordict.get("quality")
        action = torch.tensor(self.controls, dtype=reference.dtype, device=reference.device)
        return tensordict.set("action", action.expand(*tensordict.batch_size, 3))

    def __repr__(self) -> str:
        a, e, nu = self.controls
        return f"{type(self).__name__}(action={a}, effort={e}, switch_rate={nu})"


class PureAIPolicy(ConstantPolicy):
    """The pure-AI benchmark: start under the AI and never switch (``I = 1``, ``nu = 0``).

    The committed human action and effort are never used; they are set to zero. On a network
    (``env.agents > 1``) every agent is under the AI and never switches.
    """

    starts = ("ai_start",)
    envs = ("single", "network")

    def __init__(self) -> None:
        super().__init__(action=0.0, effort=0.0, switch_rate=0.0)

    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase:
        if GROUP not in tensordict:
            return super().__call__(tensordict)
        quality = tensordict.get((GROUP, "quality"))
        return tensordict.set((GROUP, "action"), quality.new_zeros(*quality.shape[:-1], 3))

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


def riskiest_agents(network: Network) -> list[int]:
    """The ``m`` agents of highest ``excitation_scale``, the lower index first on ties.

    Examples:
        >>> riskiest_agents(Network(agents=4, supervisors=2, excitation_scale=[1, 1.5, 1, 1.5]))
        [1, 3]
    """
    order = sorted(range(network.agents), key=lambda i: (-network.excitation_scale[i], i))
    return sorted(order[: network.supervisors])


HumanControls = Callable[[TensorDictBase], torch.Tensor]  # agents' rows -> (a, e) [rows, 2]


def human_controls_where(needed: torch.Tensor, agents: TensorDictBase,
                         controls: HumanControls, dtype: torch.dtype) -> torch.Tensor:
    """``controls`` ``[n, N, 2]`` at the agents' rows that use them (``needed`` ``[n, N]``: the
    Human agents and those asking to take over), zero at the others (an agent that stays under
    the AI for the interval never uses its Human controls)."""
    out = torch.zeros(*needed.shape, 2, dtype=dtype, device=needed.device)
    if bool(needed.any()):
        out[needed] = controls(agents[needed]).to(dtype)
    return out


class StaticAssignmentPolicy(Policy):
    """The static assignment of a network: the ``m`` supervisors stay on the riskiest agents
    (:func:`riskiest_agents`), pure Human there, pure AI elsewhere.

    An agent outside its assigned regime (a start that supervises other agents, or every
    agent under the AI) switches at the largest intensity ``switch_rate_max`` until it is in
    it; then ``nu = 0``. The Human controls ``(a, e)`` are ``action`` and ``effort``, or
    ``human_controls`` of the agents' rows (the oracle's, :func:`oversight_rl.dgm.index.static`),
    computed at the rows that use them only (:func:`human_controls_where`).

    Examples:
        >>> policy = StaticAssignmentPolicy()
        >>> from oversight_rl.physics.params import ModelParams
        >>> policy.check_network(Network(agents=3, excitation_scale=[1, 1, 2]), ModelParams())
        >>> policy.supervised
        [2]
    """

    envs = ("network",)

    def __init__(self, action: float = 0.5, effort: float = 0.5,
                 human_controls: HumanControls | None = None, name: str | None = None):
        self.constant = ConstantPolicy(action, effort, 0.0)
        self.human_controls, self.name = human_controls, name
        self.supervised: list[int] | None = None

    def check_params(self, params) -> None:
        self.constant.check_params(params)

    def check_network(self, network: Network, params) -> None:
        """Fix the supervised agents of ``network`` and the largest switching intensity."""
        check = getattr(self.human_controls, "check_network", None)
        if check is not None:
            check(network, params)
        self.supervised = riskiest_agents(network)
        self.switch_rate_max = float(params.switch_rate_max)

    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self.supervised is None:
            raise RuntimeError("StaticAssignmentPolicy needs its network first: "
                               "check_network(network, params)")
        agents = tensordict.get(GROUP)
        regime = agents.get("regime").squeeze(-1)
        target = torch.full_like(regime, AI)
        target[..., self.supervised] = HUMAN
        dtype = agents.get("quality").dtype
        nu = torch.where(regime != target, self.switch_rate_max, 0.0).to(dtype)
        if self.human_controls is None:
            a, e, _ = self.constant.controls
            human = torch.tensor([a, e], dtype=nu.dtype, device=nu.device).expand(*nu.shape, 2)
        else:
            human = human_controls_where((regime == HUMAN) | (nu > 0), agents,
                                         self.human_controls, nu.dtype)
        return tensordict.set((GROUP, "action"), torch.cat([human, nu[..., None]], -1))

    def __repr__(self) -> str:
        if self.name:
            return self.name
        a, e, _ = self.constant.controls
        return f"{type(self).__name__}(action={a}, effort={e})"
