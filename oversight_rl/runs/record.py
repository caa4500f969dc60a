"""A run's record, ``run_info.json``: how it ended (its status), what ran, and where (the commit,
the versions, the command line, the machine). :class:`RunRecord` is its one writer and reader."""

from __future__ import annotations

import contextlib
import functools
import os
import platform
import shlex
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tensordict
import torch
import torchrl

import oversight_rl
from oversight_rl.common.files import read_json_object, write_json
from oversight_rl.physics import compiled

RECORD_FILE = "run_info.json"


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


@dataclass
class RunRecord:
    """A run folder's ``run_info.json``: ``fields`` as written (status, method, seed, versions,
    commit, command, machine and what the command adds, such as the training's history).

    Examples:
        >>> import tempfile
        >>> folder = Path(tempfile.mkdtemp())
        >>> RunRecord.new(folder, seed=3, status="finished", method="Oracle").write()
        >>> record = RunRecord.read(folder)
        >>> record.status, record.method, record.fields["seed"]
        ('finished', 'Oracle', 3)
    """

    folder: Path
    fields: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def new(cls, folder: Path | str, seed: int | None, **fields: Any) -> RunRecord:
        """A record of the current run: :func:`run_metadata` with ``fields``."""
        return cls(Path(folder), run_metadata(seed, **fields))

    @classmethod
    def read(cls, folder: Path | str, what: str = "run") -> RunRecord | None:
        """The folder's record, None if it has none.

        Raises:
            ValueError: naming the file, if it is not a JSON object (cut short or changed).
        """
        path = Path(folder) / RECORD_FILE
        if not path.is_file():
            return None
        return cls(Path(folder), read_json_object(path, what))

    @property
    def path(self) -> Path:
        return self.folder / RECORD_FILE

    @property
    def status(self) -> str | None:
        """``finished``, ``stopped``, ``failed``, ``interrupted``, ``terminated`` or None."""
        return self.fields.get("status")

    @property
    def method(self) -> str:
        """What ran (``Hawkes-PPO``, ``Oracle``, ``calibration``); the folder's name if the
        record does not say."""
        return self.fields.get("method") or self.folder.name

    def write(self) -> None:
        write_json(self.path, self.fields)


def method_of(folder: Path | str, what: str = "run") -> str:
    """The method of a run folder: its record's, else the folder's name."""
    record = RunRecord.read(folder, what)
    return record.method if record is not None else Path(folder).name
