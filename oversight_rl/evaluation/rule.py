"""The simple rule a person could follow (docs/model.md section 6.6): take back control once
enough incidents fell in a recent window, supervise with fixed controls, hand back after a
quiet spell.

It reads only what a supervisor sees, the incidents of the last interval (their ages) and the
clock, and remembers the recent incident times of each path itself (reset at each episode's
start, ``t = 0``); not the filter bank, the recommendation or its error.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from oversight_rl.common.checks import check_range
from oversight_rl.envs.policy import Policy
from oversight_rl.evaluation.baselines import ConstantPolicy
from oversight_rl.physics.regimes import AI

MEMORY = 32  # incident times remembered per path (the window rarely holds more than a few)


class RulePolicy(Policy):
    """Under the AI: switch at ``switch_rate`` once at least ``take_back_at`` incidents (of both
    types) fell in the last ``window`` time units. Under the Human: controls ``(action,
    effort)``, and switch back at ``switch_rate`` once no incident fell for ``hand_back_after``
    time units.

    Examples:
        >>> RulePolicy(take_back_at=1).label
        'RulePolicy(take_back_at=1, window=1.0, hand_back_after=1.0, action=0.75, effort=1.0)'
    """

    filters = False

    def __init__(self, take_back_at: int = 2, window: float = 1.0, hand_back_after: float = 1.0,
                 action: float = 0.75, effort: float = 1.0, switch_rate: float = 4.0) -> None:
        check_range("policy.take_back_at", take_back_at, 1, integer=True)
        check_range("policy.window", window, 0.0, low_open=True)
        check_range("policy.hand_back_after", hand_back_after, 0.0)
        self.human = ConstantPolicy(action, effort, switch_rate)  # checks the three
        self.take_back_at, self.window = int(take_back_at), float(window)
        self.hand_back_after = float(hand_back_after)
        self._times: torch.Tensor | None = None  # [n, MEMORY] recent incident times, -inf

    def check_params(self, params) -> None:
        """Refuse an action, effort or switch rate outside the model's box, naming it."""
        self.human.check_params(params)

    def remember(self, t: torch.Tensor, ages: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """The paths' recent incident times ``[n, MEMORY]`` after the last interval's incidents
        (``ages``, ``mask`` ``[n, 2, k]`` at the epoch ``t`` ``[n]``); a path at ``t = 0``
        forgets its past."""
        n = t.shape[0]
        if self._times is None or self._times.shape[0] != n:
            self._times = torch.full((n, MEMORY), -torch.inf, dtype=t.dtype, device=t.device)
        old = torch.where((t == 0)[:, None], -torch.inf, self._times)
        new = torch.where(mask, t[:, None, None] - ages, -torch.inf).reshape(n, -1)
        self._times = torch.cat([old, new.to(old.dtype)], -1).topk(MEMORY, -1).values
        return self._times

    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase:
        t = tensordict.get("t").squeeze(-1)
        times = self.remember(t, tensordict.get("incident_ages"), tensordict.get("incident_mask"))
        recent = (times > (t - self.window)[:, None]).sum(-1)
        last = times.max(-1).values.clamp(min=0.0)  # no incident yet: quiet since the start
        ai = tensordict.get("regime").squeeze(-1) == AI
        a, e, rate = self.human.controls
        switch = torch.where(ai, recent >= self.take_back_at, t - last >= self.hand_back_after)
        action = torch.stack([torch.full_like(t, a), torch.full_like(t, e),
                              torch.where(switch, rate, 0.0).to(t.dtype)], -1)
        return tensordict.set("action", action.to(tensordict.get("quality").dtype))

    def __repr__(self) -> str:
        a, e, rate = self.human.controls
        at_rate = "" if rate == 4.0 else f", switch_rate={rate}"
        return (f"{type(self).__name__}(take_back_at={self.take_back_at}, window={self.window}, "
                f"hand_back_after={self.hand_back_after}, action={a}, effort={e}{at_rate})")
