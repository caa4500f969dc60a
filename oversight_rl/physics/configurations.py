"""The sensitivity study's configurations: multipliers of the baseline model and their labels."""

from __future__ import annotations

import math
from collections.abc import Sequence

MULTIPLIERS = ("excitation_scale", "human_cost_scale", "switch_fee_scale")
SYMBOLS = ("s_A", "s_c", "s_K")

# the 11 configurations of docs/model.md section 3: (excitation_scale, human_cost_scale,
# switch_fee_scale), in the order of table 2; the option names of the conf/sensitivity group
CONFIGURATIONS: dict[str, tuple[float, float, float]] = {
    "baseline": (1.0, 1.0, 1.0),
    "excitation_0.5": (0.5, 1.0, 1.0),
    "excitation_1.5": (1.5, 1.0, 1.0),
    "human_cost_0.75": (1.0, 0.75, 1.0),
    "human_cost_1.25": (1.0, 1.25, 1.0),
    "switch_fee_0.5": (1.0, 1.0, 0.5),
    "switch_fee_2": (1.0, 1.0, 2.0),
    "excitation_0.5_human_cost_0.75": (0.5, 0.75, 1.0),
    "excitation_0.5_human_cost_1.25": (0.5, 1.25, 1.0),
    "excitation_1.5_human_cost_0.75": (1.5, 0.75, 1.0),
    "excitation_1.5_human_cost_1.25": (1.5, 1.25, 1.0),
}
BASELINE = "baseline"

def configuration_label(params) -> str:
    """The sensitivity configuration of model parameters (``label_of`` their multipliers), with
    the kernel named when it is not the simulator's mixture (a run in the exact power-law world
    is never recorded as the baseline)."""
    label = label_of(tuple(getattr(params, name) for name in MULTIPLIERS))
    return label if params.kernel == "mixture" else f"{label}, {params.kernel} kernel"


def label_of(multipliers: Sequence[float]) -> str:
    """The configuration label of ``(excitation, human cost, switch fee)`` multipliers.

    Examples:
        >>> label_of((1.5, 0.75, 1.0))
        'excitation_1.5_human_cost_0.75'
        >>> label_of((2.0, 1.0, 1.0))
        'custom (s_A=2, s_c=1, s_K=1)'
    """
    for name, values in CONFIGURATIONS.items():
        if all(math.isclose(a, b, rel_tol=0, abs_tol=1e-12) for a, b in zip(multipliers, values)):
            return name
    return "custom (" + ", ".join(f"{s}={m:g}" for s, m in zip(SYMBOLS, multipliers)) + ")"
