"""oversight_rl: learning when a human should take back control from an AI (TorchRL + Hydra)."""

import os as _os
import sys as _sys

if "torch" not in _sys.modules:
    # OpenMP reads this once, when torch loads it: idle workers then sleep instead of spinning,
    # so that threads > 1 do not stall beside other busy processes (oversight_rl.physics.threads).
    # A value the user set wins.
    _os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

# imported after the OpenMP setting above (torch reads it once, when it is first imported)
from oversight_rl.physics.params import ModelParams

__all__ = ["ModelParams"]
__version__ = "0.1.0"
