"""The training run's ETA: the remaining rounds, development evaluations and final evaluation."""

from __future__ import annotations

FINAL_BENCHMARK_FACTOR = 0.5  # a benchmark of the final report costs about half the policy's


def remaining_dev_evals(
    transitions: int, next_dev: int, interval: int, total: int, round_size: int
) -> int:
    """How many development evaluations the loop still runs: one whenever a round reaches
    ``next_dev`` (which then moves on by whole intervals) and one after the last round.

    Examples:
        >>> remaining_dev_evals(0, 1024, 1024, 2048, 512)
        2
        >>> remaining_dev_evals(1536, 2048, 1024, 2048, 512)
        1
        >>> remaining_dev_evals(0, 10_000, 10_000, 2048, 512)
        1
    """
    count = 0
    while transitions < total:
        transitions += round_size
        if transitions >= next_dev or transitions >= total:
            count += 1
            while next_dev <= transitions:
                next_dev += interval
    return count


def final_eval_seconds(
    dev_eval_seconds: float, paths: int, dev_paths: int, benchmarks: int = 1
) -> float:
    """An estimate of the final evaluation: the development evaluation scaled to ``paths`` per
    start, plus ``FINAL_BENCHMARK_FACTOR`` of that per benchmark.

    >>> final_eval_seconds(10.0, 4096, 1024, benchmarks=1)
    60.0
    """
    return dev_eval_seconds * paths / dev_paths * (1.0 + FINAL_BENCHMARK_FACTOR * benchmarks)


def eta_seconds(
    remaining_transitions: int,
    seconds_per_transition: float,
    remaining_dev: int,
    dev_eval_seconds: float,
    final_seconds: float,
) -> float:
    """The seconds a run still needs: the remaining training transitions at the measured rate,
    the remaining development evaluations at the measured (or estimated) duration of one, and
    the final evaluation.

    >>> eta_seconds(1000, 0.01, 2, 5.0, 30.0)
    50.0
    """
    return (
        max(remaining_transitions, 0) * seconds_per_transition
        + max(remaining_dev, 0) * dev_eval_seconds
        + final_seconds
    )
