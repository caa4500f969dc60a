"""Fixed benchmark policies: pure AI and constant controls.

Both follow the policy contract of :mod:`oversight_rl.envs.policy`.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from oversight_rl.common.checks import check_range
from oversight_rl.envs.policy import Policy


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

    The committed human action and effort are never used; they are set to zero.
    """

    starts = ("ai_start",)

    def __init__(self) -> None:
        super().__init__(action=0.0, effort=0.0, switch_rate=0.0)

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
