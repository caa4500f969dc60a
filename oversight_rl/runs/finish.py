"""The end every command shares: ``summary.json`` (status and what ran first), ``table.md``
(its status line under an optional title), ``run_info.json`` (finished), ``paths.csv`` when asked
(``eval.save_paths``), then exit 1 if the run is invalid."""

from __future__ import annotations

import logging
from pathlib import Path

from oversight_rl.evaluation.paths import write_paths
from oversight_rl.evaluation.summary import fail_if_invalid, status_line, write_summary
from oversight_rl.runs.record import RunRecord, git_commit

log = logging.getLogger(__name__)


def finish(
    run_dir: Path,
    summary: dict[str, dict],
    max_invalid_fraction: float,
    table: str,
    *,
    seed: int,
    method: str,
    configuration: str,
    title: str | None = None,
    paths: dict[str, dict] | None = None,
    paths_seed: int | None = None,
    **info,
) -> dict:
    """Write the run's results and its record; returns the run's status.

    Args:
        run_dir: the run folder.
        summary: the evaluator's summary (per start).
        max_invalid_fraction: ``eval.max_invalid_fraction``.
        table: the body of ``table.md``.
        seed: the seed ``run_info.json`` records.
        method: what ran (``Hawkes-PPO``, ``Oracle``, ``PureAIPolicy()``).
        configuration: the sensitivity configuration of its parameters.
        title: the first line of ``table.md``, if any.
        paths: the evaluator's records, to write as ``paths.csv`` (``eval.save_paths``).
        paths_seed: the common-noise seed of ``paths`` (default ``seed``; a training run
            records its training seed, its paths are those of ``eval.seed``).
        info: further fields of ``run_info.json`` (``wall_time_s`` is logged).

    Raises:
        InvalidRunError: for an invalid run, once everything is written.
    """
    if paths is not None:
        write_paths(run_dir, paths, seed if paths_seed is None else paths_seed)
    status = write_summary(run_dir, summary, max_invalid_fraction, method=method,
                           configuration=configuration, commit=git_commit())
    head = [title, ""] if title else []
    (run_dir / "table.md").write_text("\n".join([*head, status_line(status), "", table, ""]))
    RunRecord.new(run_dir, seed, status="finished", run_status=status, method=method,
                  configuration=configuration, **info).write()
    log.info("wrote %s (%.1f s)", run_dir / "summary.json", info.get("wall_time_s", 0.0))
    fail_if_invalid(run_dir, status)
    return status
