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
