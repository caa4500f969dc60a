"""What a command says before its imports (PyTorch alone takes seconds to load)."""

from __future__ import annotations

import sys

# Hydra's flags that print something else (help, the config) instead of running the command
_QUIET = {"-h", "--help", "--hydra-help", "-c", "--cfg", "-i", "--info", "-sc",
          "--shell-completion"}


def starting(command: str) -> None:
    """Say on the terminal that ``command`` started, unless a program reads its output or it
    prints its help or config."""
    if sys.stdout.isatty() and not _QUIET & set(sys.argv[1:]):
        print(f"{command}: starting (loading PyTorch, TorchRL and Hydra takes a few seconds)",
              flush=True)
