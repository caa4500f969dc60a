"""Training checkpoints: save, load, resume, and re-load a trained policy for evaluation.

A checkpoint is one ``torch.save`` file of plain containers and tensors (loadable with
``weights_only=True``): the composed config, the learner's networks and optimiser states, the
collector's state (carried tensordict, simulator state, episode counters), the loop's position
(rollouts, transitions, next development evaluation, best value so far), the RNG state and the
accumulated timings. ``checkpoints/last.pt`` is rewritten after every
``checkpoint_every_rollouts`` rollouts; ``checkpoints/best.pt`` whenever the development value
improves. Both are written atomically (temporary file, then rename).

    >>> policy = load_policy("outputs/train/hawkes_ppo/<date>")  # doctest: +SKIP
    >>> Evaluator(params, paths=4096, filters=policy.filters).run(policy)  # doctest: +SKIP
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from oversight_rl.algorithms import make_learner
from oversight_rl.models.policy import DeterministicPolicy

FORMAT = 1


def save_checkpoint(path: Path, state: dict[str, Any]) -> None:
    """Write ``state`` (plus the format version) to ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save({"format": FORMAT, **state}, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: Path | str) -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint`.

    Raises:
        FileNotFoundError: if ``path`` does not exist.
        ValueError: if it is not a checkpoint of this format.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    state = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise ValueError(f"{path} is not an oversight_rl training checkpoint (format {FORMAT})")
    return state


def resolve_checkpoint(path: Path | str, name: str = "last.pt") -> Path:
    """A checkpoint file from a file path or a run folder (``<run>/checkpoints/<name>``)."""
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoints" / name
    return path


def load_policy(checkpoint_path: Path | str, name: str | None = None) -> DeterministicPolicy:
    """The deterministic policy of a training checkpoint, ready for the Evaluator.

    Args:
        checkpoint_path: a checkpoint file, or a run folder (its ``checkpoints/best.pt``).
        name: the label in tables (default: the algorithm's label, e.g. ``Hawkes-PPO``).

    Returns:
        A callable ``tensordict -> tensordict`` writing ``"action"``, with ``filters`` (pass it
        to the :class:`~oversight_rl.evaluation.Evaluator`) and ``starts`` attributes.
    """
    state = load_checkpoint(resolve_checkpoint(checkpoint_path, "best.pt"))
    cfg = state["config"]
    learner = make_learner(
        cfg["algo"], cfg["model"], state["observation_dim"], state["control_high"]
    )
    learner.load_state_dict(state["learner"])
    policy = learner.deploy_policy()
    if name is not None:
        policy.name = name
    return policy
