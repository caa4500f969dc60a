"""The threads of a process: torch's intra-op threads and the compiled interval's.

``train``, ``evaluate`` and ``bench`` take ``threads`` (torch's intra-op threads: an integer,
``auto`` for every core this process may use, or None for torch's default) and
``kernel_threads`` (the threads of the compiled microstep kernel, ``env.microstep=compiled``;
None: as many as torch); ``solve`` takes ``solve.threads`` and ``solve.kernel_threads``. Both
are process-wide, like ``torch.set_num_threads``.

* The kernel spreads independent paths over its threads, so its numbers do not depend on them
  (tested). torch's do: a weight gradient summed over 4,096 rows by one or by two threads
  differs in the last bits, so a training run is reproducible bit for bit at the same
  ``threads`` only (``run_info.json`` records the count used).
* Importing ``oversight_rl`` before torch makes OpenMP's idle threads sleep
  (``OMP_WAIT_POLICY=PASSIVE``, unless the variable is set). With torch's default (spinning)
  workers, two 2-thread trainings on the 2-core machine ran 26x slower per rollout than alone;
  with sleeping workers they ran as fast as two 1-thread trainings, and one alone 1.27x faster
  than with 1 thread (``outputs/reports/speed/``): ``threads=auto`` is safe beside other work.
  Evaluation's many small operations are not faster with sleeping threads; keep 1 there.
"""

from __future__ import annotations

import os

import torch

from oversight_rl.common.checks import check_range
from oversight_rl.physics import compiled

AUTO = "auto"


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity, else the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # no affinity API on this platform
        return os.cpu_count() or 1


def resolve_threads(threads: int | str | None, name: str = "threads") -> int | None:
    """``threads`` as a count: ``auto`` is :func:`usable_cores`, None stays None.

    Raises:
        ValueError: naming ``name`` when the value is neither ``auto`` nor an integer >= 1.
    """
    if threads is None:
        return None
    if isinstance(threads, str):
        if threads != AUTO:
            raise ValueError(
                f"{name}={threads!r} is invalid; allowed: an integer >= 1, {AUTO!r} (every "
                "usable core) or null (torch's default)"
            )
        return usable_cores()
    check_range(name, threads, 1, integer=True)
    return int(threads)


def threads_argument(text: str) -> int | str:
    """A ``--threads`` value of the command line: ``auto`` or an integer (checked later)."""
    return text if text == AUTO else int(text)


def use_threads(threads: int | str | None, kernel_threads: int | str | None = None) -> None:
    """Set torch's intra-op threads (unless None) and the compiled kernel's (None: torch's);
    ``auto`` is every usable core.

    Raises:
        ValueError: naming ``threads`` or ``kernel_threads`` when one is out of range.
    """
    threads = resolve_threads(threads)
    compiled.set_threads(resolve_threads(kernel_threads, "kernel_threads"))
    if threads is not None:
        torch.set_num_threads(threads)
