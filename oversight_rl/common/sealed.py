"""Sealed ``torch.save`` files: a SHA-256 digest of every tensor and value, checked at load.

Training checkpoints and solved DGM networks are written with :func:`save_sealed` and read
with :func:`load_sealed`, so that a corrupted file (a flipped bit in a weight, a truncated
copy) or a foreign one is refused with one clear line instead of loading and giving a wrong
number. Files are written atomically (temporary file, then rename).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

import torch


class CheckpointError(ValueError):
    """A file that is not an intact oversight_rl checkpoint."""


def digest(value: Any) -> str:
    """SHA-256 of a nest of dicts, lists, tensors and plain values (dict keys sorted)."""
    h = hashlib.sha256()
    _feed(h, value)
    return h.hexdigest()


def _feed(h, value: Any) -> None:
    if isinstance(value, torch.Tensor):
        data = value.detach().cpu().contiguous().reshape(-1)
        h.update(f"tensor:{data.dtype}:{tuple(value.shape)}:".encode())
        h.update(data.view(torch.uint8).numpy().tobytes())
    elif isinstance(value, dict):
        h.update(f"dict:{len(value)}:".encode())
        for key in sorted(value, key=repr):
            h.update(repr(key).encode())
            _feed(h, value[key])
    elif isinstance(value, (list, tuple)):
        h.update(f"{type(value).__name__}:{len(value)}:".encode())
        for item in value:
            _feed(h, item)
    else:
        h.update(f"{type(value).__name__}:{value!r};".encode())


def save_sealed(path: Path | str, kind: str, state: dict[str, Any]) -> None:
    """Write ``state`` with its digest and ``kind`` (e.g. ``"training checkpoint"``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save({"oversight_rl": kind, "digest": digest(state), "state": state}, tmp)
    os.replace(tmp, path)


def load_sealed(path: Path | str, kind: str) -> dict[str, Any]:
    """Read a file of :func:`save_sealed`, verifying its kind and digest.

    Raises:
        FileNotFoundError: if ``path`` does not exist.
        CheckpointError: ``"<path> is not an oversight_rl <kind>: <reason>"`` for an empty,
            truncated, foreign or corrupted file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist")

    def refuse(reason: str) -> CheckpointError:
        return CheckpointError(f"{path} is not an oversight_rl {kind}: {reason}")

    if path.stat().st_size == 0:
        raise refuse("the file is empty")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 (truncated zip, foreign pickles, ...: all refused)
        raise refuse(f"torch.load failed ({type(exc).__name__}: {str(exc)[:200]})") from None
    if not isinstance(data, dict) or data.get("oversight_rl") != kind or "digest" not in data:
        found = data.get("oversight_rl") if isinstance(data, dict) else type(data).__name__
        raise refuse(f"it holds {found!r}, not a sealed {kind}")
    if digest(data["state"]) != data["digest"]:
        raise refuse("its contents do not match their SHA-256 digest (the file is corrupted)")
    return data["state"]
