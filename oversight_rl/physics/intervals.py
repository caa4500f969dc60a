"""What one decision interval of the simulator hands back, eager or compiled."""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class _IntervalEnd:
    """The paths at the end of an interval's microsteps."""

    x: torch.Tensor  # [n] at the interval end
    r: torch.Tensor
    z: torch.Tensor  # [n, 2, K] active filters
    recommendation: torch.Tensor  # a*(t, X) + R at the interval end
    human: torch.Tensor  # [n] 1.0 in Human mode at the interval end


@dataclass
class IntervalSteps(_IntervalEnd):
    """What one interval produces (the eager reference and the compiled interval both return
    it): the paths at the interval end, the reward components and the interval's integrals
    (sums over the microsteps times ``dt``)."""

    reward_components: torch.Tensor  # [n, 8] in the order of REWARD_COMPONENTS
    human_time: torch.Tensor  # [n] int 1{I=0} dt
    diffusion_qv: torch.Tensor  # [n] int (sigma^2 + gamma^2) dt
    counts: torch.Tensor  # [n, 2] incident counts at the interval end
    jump_qv: torch.Tensor  # [n] sum of the squared state marks of the interval
    switches: torch.Tensor  # [n] realised switches
    intensity: torch.Tensor  # [n, 2] lambda at the interval end (with the committed effort)
    incident_ages: torch.Tensor  # [n, 2, S] ages at the interval end, 0 where masked
    incident_mask: torch.Tensor  # [n, 2, S]
    invalid: torch.Tensor  # [n] the interval broke the thinning bound or a capacity
    history: torch.Tensor  # [n, 2, C] the paths' stored incident times (see SimState.history)
    refused: torch.Tensor | None = None  # [n] refused take-overs (None: the capacity never binds)
