"""What every run writes in its folder: metadata (seed, versions, commit) and JSON results."""

from __future__ import annotations

import json
import math
import platform
import subprocess
import sys
from pathlib import Path

import tensordict
import torch
import torchrl

import oversight_rl


def _plain(value):
    """JSON-safe copy: NaN and infinities become null."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, data) -> None:
    path.write_text(json.dumps(_plain(data), indent=2, allow_nan=False) + "\n")


def git_commit() -> str | None:
    """The commit of the source tree, if it is a git checkout."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(oversight_rl.__file__).parent,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def run_metadata(seed: int, **extra) -> dict:
    """Seed, versions, commit and command line of the current run."""
    return {
        "seed": seed,
        "command": " ".join(sys.argv),
        "commit": git_commit(),
        "versions": {
            "oversight_rl": oversight_rl.__version__,
            "python": platform.python_version(),
            "torch": torch.__version__,
            "torchrl": torchrl.__version__,
            "tensordict": tensordict.__version__,
        },
        "machine": {"platform": platform.platform(), "threads": torch.get_num_threads()},
        **extra,
    }
