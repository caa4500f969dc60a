"""What a run records of where it ran: the commit, the versions, the command line, the machine."""

from __future__ import annotations

import contextlib
import functools
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path

import tensordict
import torch
import torchrl

import oversight_rl
from oversight_rl.physics import compiled


@functools.cache
def git_commit() -> str | None:
    """The commit of the source tree when the process first asked (a long run calls it at its
    start), with ``+modified`` if tracked files differ from it; None outside a git checkout."""
    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=Path(oversight_rl.__file__).parent, capture_output=True,
            text=True, timeout=10, check=True,
        ).stdout.strip()

    try:
        commit = git("rev-parse", "HEAD")
        modified = bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{commit}+modified" if commit and modified else commit or None


def cpu_name() -> str:
    """The CPU's model name (``/proc/cpuinfo`` where there is one)."""
    cpu = platform.processor() or ""
    with contextlib.suppress(OSError), open("/proc/cpuinfo") as f:
        cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), cpu)
    return cpu


def machine() -> dict:
    """What of the machine a run's last bits depend on: the CPU and the vectorised kernels torch
    picked for it (``ATEN_CPU_CAPABILITY``), the threads and OpenMP's wait policy."""
    return {"platform": platform.platform(), "cpu": cpu_name(),
            "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "threads": torch.get_num_threads(), "kernel_threads": compiled.threads_if_loaded(),
            "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY")}


def command_line() -> str:
    """The command as typed (interpreter, ``-m module`` and arguments), shell-quoted."""
    return shlex.join(getattr(sys, "orig_argv", sys.argv))


def run_metadata(seed: int | None, **extra) -> dict:
    """Seed, versions, commit, command line and machine of the current run."""
    return {
        "seed": seed,
        "command": command_line(),
        "commit": git_commit(),
        "versions": {
            "oversight_rl": oversight_rl.__version__,
            "python": platform.python_version(),
            "torch": torch.__version__,
            "torchrl": torchrl.__version__,
            "tensordict": tensordict.__version__,
            "numba": compiled.numba_version(),
        },
        "machine": machine(),
        **extra,
    }
