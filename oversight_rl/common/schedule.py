"""The learning-rate schedule shared by the learners and the DGM solver."""

from __future__ import annotations

import math


def cosine_factor(n: float, start: float, end: float, final: float) -> float:
    """A learning-rate multiplier: 1 up to ``start``, a cosine down to ``final`` at ``end``,
    then ``final``:

        ``final + (1 - final) (1 + cos(pi (n - start) / (end - start))) / 2``  in between.

    PPO's ``c(n)`` is ``cosine_factor(n, 3_932_160, 11_796_480, 0.1)`` in transitions; the DGM
    solver's ``0.1 + 0.45 (1 + cos(pi n / 6000))`` is ``cosine_factor(n, 0, 6000, 0.1)`` in
    updates.

    Examples:
        >>> [round(cosine_factor(n, 100, 300, 0.1), 12) for n in (0, 200, 400)]
        [1.0, 0.55, 0.1]
    """
    if n <= start:
        return 1.0
    if n >= end:
        return float(final)
    return final + (1.0 - final) * 0.5 * (1.0 + math.cos(math.pi * (n - start) / (end - start)))


def set_learning_rates(config, transitions: int, optimisers) -> float:
    """Set each ``(optimiser, base rate)`` to ``base * c(n)`` at ``n = transitions``, with
    ``c`` the :func:`cosine_factor` of an algo config's ``lr_decay_*`` settings; returns
    ``c(n)``."""
    factor = cosine_factor(
        transitions, config.lr_decay_start, config.lr_decay_end, config.lr_final_factor
    )
    for optim, base in optimisers:
        for group in optim.param_groups:
            group["lr"] = base * factor
    return factor
