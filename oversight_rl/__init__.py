"""oversight_rl: learning when a human should take back control from an AI (TorchRL + Hydra)."""

from oversight_rl.physics.params import ModelParams

__all__ = ["ModelParams"]
__version__ = "0.1.0"
