"""What a simulation needs from the machine, checked before anything is allocated: a device
that exists, and memory for the batch and the noise tables."""

from __future__ import annotations

import os

import torch

from oversight_rl.physics.noise import CANDIDATE_DRAWS, MICROSTEP_DRAWS
from oversight_rl.physics.params import ModelParams

# peak resident memory per path of an evaluation (env, transforms, records) by the simulation's
# bytes per float: measured 9.2 KB (float32) and 15.4 KB (float64) per path between 16,384 and
# 65,536 paths; with a margin
BYTES_PER_PATH = {4: 12 * 1024, 8: 20 * 1024}


def check_device(name: str, device: torch.device | str) -> torch.device:
    """``device`` as a ``torch.device``, or ``ValueError`` naming it if it does not parse or is
    not available on this machine."""
    try:
        resolved = torch.device(device)
    except (RuntimeError, TypeError) as err:
        raise ValueError(
            f"{name}={device!r} is not a torch device; allowed: cpu, cuda, cuda:<index>"
        ) from err
    if resolved.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"{name}={str(device)!r} is not available: this machine has no "
                             "CUDA device (torch.cuda.is_available() is False); allowed: cpu")
        if resolved.index is not None and resolved.index >= torch.cuda.device_count():
            raise ValueError(f"{name}={str(device)!r} is not available; allowed: cuda:0 to "
                             f"cuda:{torch.cuda.device_count() - 1}")
    elif resolved.type not in ("cpu", "mps"):
        raise ValueError(f"{name}={str(device)!r} is not supported; allowed: cpu, cuda")
    return resolved


def available_bytes() -> int | None:
    """Memory available to a new allocation (``MemAvailable`` of ``/proc/meminfo``), None if
    unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    pages = getattr(os, "sysconf_names", {}).get("SC_AVPHYS_PAGES")
    return os.sysconf(pages) * os.sysconf("SC_PAGE_SIZE") if pages is not None else None


def table_bytes(params: ModelParams) -> int:
    """Bytes of the hashed counter tables of the noise streams (int32)."""
    steps = params.microsteps_per_episode
    per_step = MICROSTEP_DRAWS + 2 * int(params.candidate_capacity) * CANDIDATE_DRAWS
    return 4 * steps * per_step


def check_memory(params: ModelParams, paths: int, name: str, dtype: torch.dtype = torch.float32,
                 available: int | None = None) -> None:
    """Refuse a simulation of ``paths`` paths that cannot fit in memory, naming the setting
    (``name`` for the paths, ``horizon`` when the noise tables alone do not fit).

    Examples:
        >>> check_memory(ModelParams(), 200_000_000, "eval.paths", available=16 * 2**30)
        Traceback (most recent call last):
        ...
        ValueError: eval.paths=200000000 needs about 2457.6 GB of memory (about 12 KB per path in
        float32), more than the 17.2 GB available; allowed: at most 1398084 paths here
    """
    available = available_bytes() if available is None else available
    if available is None:
        return
    tables = table_bytes(params)
    if tables > available:
        raise ValueError(
            f"ModelParams.horizon={params.horizon} needs noise tables of about "
            f"{tables / 1e9:.1f} GB ({params.microsteps_per_episode} microsteps per episode), "
            f"more than the {available / 1e9:.1f} GB available; allowed: at most "
            f"{params.horizon * available / tables:.4g} at this microstep"
        )
    per_path = BYTES_PER_PATH.get(getattr(dtype, "itemsize", 8), BYTES_PER_PATH[8])
    need = tables + int(paths) * per_path
    if need > available:
        fit = max((available - tables) // per_path, 0)
        raise ValueError(
            f"{name}={paths} needs about {need / 1e9:.1f} GB of memory (about "
            f"{per_path // 1024} KB per path in {str(dtype).removeprefix('torch.')}), more than "
            f"the {available / 1e9:.1f} GB available; allowed: at most {fit} paths here"
        )


BYTES_PER_COLLOCATION_POINT = 256 * 1024  # a DGM solve's batch (measured ~175 KB, float32)


def check_solve_memory(batch_size: int, available: int | None = None) -> None:
    """Refuse a DGM batch whose residual graph cannot fit in memory, naming ``solve.batch_size``.

    Examples:
        >>> check_solve_memory(10**10, available=16 * 2**30)
        Traceback (most recent call last):
        ...
        ValueError: solve.batch_size=10000000000 needs about 2621440.0 GB of memory (about 256 KB
        per collocation point), more than the 17.2 GB available; allowed: at most 65536 here
    """
    available = available_bytes() if available is None else available
    if available is not None and batch_size * BYTES_PER_COLLOCATION_POINT > available:
        need = batch_size * BYTES_PER_COLLOCATION_POINT
        raise ValueError(
            f"solve.batch_size={batch_size} needs about {need / 1e9:.1f} GB of memory (about "
            f"{BYTES_PER_COLLOCATION_POINT // 1024} KB per collocation point), more than the "
            f"{available / 1e9:.1f} GB available; allowed: at most "
            f"{available // BYTES_PER_COLLOCATION_POINT} here"
        )
