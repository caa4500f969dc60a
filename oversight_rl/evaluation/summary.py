"""A run's results file, ``summary.json``: its status (valid, or invalid with the reason) first,
then the statistics of each start; written and read here."""

from __future__ import annotations

import math
from pathlib import Path

from oversight_rl.common.files import read_json_object, write_json

SUMMARY_HEAD = ("status", "method", "configuration", "commit")  # summary.json's first keys


class InvalidRunError(RuntimeError):
    """A run whose results rest on too few valid paths (its files are written all the same)."""


def run_status(summary: dict[str, dict], max_invalid_fraction: float) -> dict:
    """Whether a run's results can be trusted: valid when its invalid paths (broken simulator
    bounds), over all starts, are at most ``max_invalid_fraction`` of its paths, and every
    statistic is a finite number (``non_finite`` names those that are not; the conditional
    effort is undefined, not wrong, when no path spent time under the Human)."""
    invalid = sum(int(s["invalid_paths"]) for s in summary.values())
    paths = sum(int(s["n_paths"]) + int(s["invalid_paths"]) for s in summary.values())
    fraction = invalid / paths
    non_finite = [f"{start}.{name}" for start, stats in summary.items()
                  for name, value in _numbers(stats)
                  if not UNDEFINED_ALLOWED.intersection(name.split("."))
                  and not math.isfinite(value)]
    return {
        "valid": fraction <= max_invalid_fraction and not non_finite,
        "invalid_paths": invalid,
        "paths": paths,
        "invalid_fraction": fraction,
        "max_invalid_fraction": max_invalid_fraction,
        "non_finite": non_finite,
    }


UNDEFINED_ALLOWED = {"conditional_effort"}  # statistics that may be undefined (NaN), also an
# agent's in a network summary


def _numbers(stats, prefix: str = ""):
    """``(dotted name, float)`` of every number in a nested statistics dict."""
    for key, value in stats.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            yield from _numbers(value, f"{name}.")
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            yield name, float(value)


def status_line(status: dict) -> str:
    """One line for tables and messages."""
    if status["valid"]:
        return f"valid run: {status['invalid_paths']} of {status['paths']} paths invalid"
    if status.get("non_finite"):
        names = status["non_finite"]
        return (
            f"INVALID RUN: {len(names)} statistic(s) are not finite numbers (e.g. "
            f"{', '.join(names[:3])}): an overflow in the model's numbers (check env.params); "
            "they are not results"
        )
    return (
        f"INVALID RUN: {status['invalid_paths']} of {status['paths']} paths "
        f"({100 * status['invalid_fraction']:.2f}%) broke a simulator bound, more than the "
        f"allowed eval.max_invalid_fraction={status['max_invalid_fraction']}; the statistics "
        "rest on the surviving paths only and are not results"
    )


def write_summary(
    run_dir: Path, summary: dict[str, dict], max_invalid_fraction: float, **about: str | None
) -> dict:
    """Judge the run (:func:`run_status`) and write ``summary.json``: the status and what ran
    (``about``: method, configuration, commit) at the top, then the statistics of each start.

    Returns:
        The status; pass it to :func:`fail_if_invalid` once the run's other files are written.
    """
    status = run_status(summary, max_invalid_fraction)
    write_json(Path(run_dir) / "summary.json", {"status": status, **about, **summary})
    return status


def fail_if_invalid(run_dir: Path, status: dict) -> None:
    """Raise :class:`InvalidRunError` (the command then exits 1) for an invalid run."""
    if not status["valid"]:
        raise InvalidRunError(f"{run_dir}: {status_line(status)}")


def read_summary(folder: Path | str, what: str = "run", allow_invalid: bool = False) -> dict:
    """The per-start statistics of a run folder's ``summary.json``.

    Raises:
        ValueError: if there is none, it is not JSON or holds a non-finite number, or the run is
            marked invalid (unless ``allow_invalid``).
    """
    path = Path(folder) / "summary.json"
    if not path.is_file():
        raise ValueError(f"{what}: {folder} has no summary.json (not a finished run folder)")
    data = read_json_object(path, what)
    bad = _non_finite(data)
    if bad:  # write_json refuses NaN and infinities: the file was changed or corrupted
        raise ValueError(f"{what}: {path}: {bad} is not a finite number (a summary.json this "
                         "package writes has only finite numbers or null)")
    if data.get("method") == "calibration":
        raise ValueError(f"{what}: {folder} is a calibration run (its summary.json holds the "
                         "fit's estimates, not evaluation statistics); allowed: the folder of "
                         "an evaluate, train, solve or maps run")
    status = data.pop("status", None)
    for key in SUMMARY_HEAD[1:]:
        data.pop(key, None)
    if status is None:
        raise ValueError(f"{what}: {path} has no run status (written by an older version)")
    if not (isinstance(status, dict) and isinstance(status.get("valid"), bool)):
        raise ValueError(  # noqa: TRY004 (the file's content is wrong, not an argument)
            f"{what}: {path}: its status {str(status)[:60]} is not a run's (a JSON object with "
            "valid: true or false)")
    check_statistics(path, data, what)
    if not status["valid"] and not allow_invalid:
        raise ValueError(f"{what}: {folder} is an invalid run ({status_line(status)})")
    return data


def check_statistics(path: Path, summary: dict, what: str = "run") -> None:
    """Refuse (``ValueError`` naming the file and the key) a ``{start: statistics}`` whose
    entries are not a start's statistics (an object with its path counts)."""
    if not summary:
        raise ValueError(f"{what}: {path} holds no start's statistics")
    for start, stats in summary.items():
        if not (isinstance(stats, dict) and all(
                isinstance(stats.get(k), (int, float)) and not isinstance(stats.get(k), bool)
                for k in ("n_paths", "invalid_paths"))):
            raise ValueError(f"{what}: {path}: {start!r} is not a start's statistics (an "
                             "object with n_paths, invalid_paths and the statistics)")


def _non_finite(value, key: str = "") -> str | None:
    """The dotted key of the first NaN or infinity in parsed JSON, or None."""
    if isinstance(value, float) and not math.isfinite(value):
        return key or "a value"
    items = value.items() if isinstance(value, dict) else (
        enumerate(value) if isinstance(value, list) else ())
    for k, v in items:
        found = _non_finite(v, f"{key}.{k}" if key else str(k))
        if found:
            return found
    return None
