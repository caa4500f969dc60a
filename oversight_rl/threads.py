"""The threads of a process: torch's intra-op threads and the compiled interval's.

``train``, ``evaluate`` and ``bench`` take ``threads`` (torch's intra-op threads; None leaves
torch's default) and ``kernel_threads`` (the threads of the compiled microstep kernel,
``env.microstep=compiled``; None: as many as torch); ``solve`` takes ``solve.threads`` and
``solve.kernel_threads``. Both are process-wide, like ``torch.set_num_threads``. The kernel
spreads independent paths over its threads, so its numbers do not depend on them (tested).
Measured on an idle 2-core machine: the raw simulator is fastest with ``threads=1
kernel_threads=2`` (torch's spinning OpenMP workers would take a core from the kernel), a whole
evaluation with ``threads=2``; two jobs sharing the machine keep the defaults (``threads=1``,
kernel as torch).
"""

from __future__ import annotations

import torch

from oversight_rl.checks import check_range
from oversight_rl.physics import compiled


def use_threads(threads: int | None, kernel_threads: int | None = None) -> None:
    """Set torch's intra-op threads (unless None) and the compiled kernel's (None: torch's).

    Raises:
        ValueError: naming ``threads`` or ``kernel_threads`` when one is not an integer >= 1.
    """
    if threads is not None:
        check_range("threads", threads, 1, integer=True)
    compiled.set_threads(kernel_threads)
    if threads is not None:
        torch.set_num_threads(threads)
