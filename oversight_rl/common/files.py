"""Plain result files: JSON without NaN or infinities, CSV tables with their columns in order;
a run's JSON object read back naming the file when it is not one."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path


def non_finite_as(value, replace):
    """A copy of nested dicts, lists and tuples with each non-finite float ``f`` replaced by
    ``replace(f)``."""
    if isinstance(value, dict):
        return {k: non_finite_as(v, replace) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [non_finite_as(v, replace) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return replace(value)
    return value


def _plain(value):
    """JSON-safe copy: NaN and infinities become null."""
    return non_finite_as(value, lambda _: None)


def write_json(path: Path, data) -> None:
    path.write_text(json.dumps(_plain(data), indent=2, allow_nan=False) + "\n")


def read_json_object(path: Path, what: str = "run") -> dict:
    """A run folder's JSON file that holds an object, or ``ValueError`` naming the file (not
    JSON, not text, or another JSON value: the file was cut short or changed)."""
    try:
        data = json.loads(Path(path).read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{what}: {path} is not valid JSON ({err}); is the run finished, or "
                         "was the file cut short?") from None
    if not isinstance(data, dict):  # the file's content is wrong, not an argument
        raise ValueError(  # noqa: TRY004
            f"{what}: {path} holds a {type(data).__name__}; allowed: the JSON object a run "
            "writes")
    return data


def write_csv(path: Path, rows: list[dict]) -> None:
    """``rows`` as a CSV table, the columns in the order they first appear."""
    columns = list(dict.fromkeys(key for row in rows for key in row))
    with Path(path).open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
