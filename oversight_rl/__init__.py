"""oversight_rl: learning when a human should take back control from an AI (TorchRL + Hydra)."""

import os as _os
import sys as _sys

if "torch" not in _sys.modules:
    # OpenMP reads this once, when torch loads it: idle workers then sleep instead of spinning,
    # so that threads > 1 do not stall beside other busy processes (oversight_rl.physics.threads).
    # A value the user set wins.
    _os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__all__ = ["ModelParams"]
__version__ = "0.1.0"


def __getattr__(name: str):
    """``oversight_rl.ModelParams`` on first use: importing the package loads no PyTorch, so a
    command can say that it started before its imports (:mod:`oversight_rl.common.console`)."""
    if name == "ModelParams":
        from oversight_rl.physics.params import ModelParams

        return ModelParams
    raise AttributeError(f"module 'oversight_rl' has no attribute {name!r}")
