"""The two regimes and the initial-regime assignments of a batch of paths.

Regime 0 is Human (the supervisor is in charge), regime 1 is AI. Results are reported per
*start* (initial regime): ``STARTS`` maps the summary keys to the regimes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

HUMAN, AI = 0, 1
STARTS = {"ai_start": AI, "human_start": HUMAN}  # summary key -> initial regime
_NAMES = {"human": HUMAN, "ai": AI}


def initial_regimes(value: int | str | Sequence[int] | torch.Tensor, n: int) -> torch.Tensor:
    """Per-path initial regimes (long, CPU) of ``n`` paths.

    Args:
        value: ``0``/``"human"`` (every path starts Human), ``1``/``"ai"`` (every path starts
            under the AI), ``"split"`` (the first half Human, the second half AI), or one such
            regime per path (``n`` entries).
        n: the number of paths (the batch size).

    Examples:
        >>> initial_regimes("split", 4).tolist()
        [0, 0, 1, 1]
        >>> initial_regimes("ai", 2).tolist()
        [1, 1]
    """
    allowed = f"0 or 'human', 1 or 'ai', 'split', or one regime per path ({n} entries)"
    if isinstance(value, str):
        if value == "split":
            out = torch.full((n,), AI, dtype=torch.long)
            out[: n // 2] = HUMAN
            return out
        if value.lower() not in _NAMES:
            raise ValueError(f"initial_regime={value!r} is invalid; allowed: {allowed}")
        return torch.full((n,), _NAMES[value.lower()], dtype=torch.long)
    out = torch.as_tensor(np.asarray(value) if not torch.is_tensor(value) else value)
    out = out.detach().cpu()
    if out.is_floating_point() and not bool((out == out.round()).all()):
        raise ValueError(f"initial_regime={value!r} is invalid; allowed: {allowed}")
    out = out.long()
    if out.shape not in ((), (n,)) or not bool(((out == HUMAN) | (out == AI)).all()):
        raise ValueError(f"initial_regime={value!r} is invalid; allowed: {allowed}")
    return out.expand(n).clone()
