"""Training checkpoints: save, load, resume, and re-load a trained policy for evaluation.

A checkpoint is one sealed file (:mod:`oversight_rl.common.sealed`: plain containers and tensors
with their SHA-256 digest, verified at load). ``checkpoints/last.pt`` is the full resumable state:
the composed config, the learner's state (networks, optimisers, targets, temperature, replay
with its generator), the collector's state (carried tensordict, simulator state, episode
counters), the loop's position (rounds, transitions, next evaluation, checkpoint and log, best
value so far, the metrics pending for the next log), the RNG state and the accumulated timings;
it is rewritten every ``checkpoint_interval`` transitions and at the end, a stop or a Ctrl-C.
``checkpoints/best.pt`` is policy-only (the config, the deployed actor, where it was
selected), rewritten whenever the development value improves. Both are written atomically
(temporary file, then rename).

    >>> policy = load_policy("outputs/train/hawkes_ppo/<date>")  # doctest: +SKIP
    >>> Evaluator(EnvSpec(), paths=4096, filters=policy.filters).run(policy)  # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from oversight_rl.algorithms import make_learner
from oversight_rl.common.checks import structured
from oversight_rl.common.sealed import load_sealed, save_sealed
from oversight_rl.envs.factory import EnvConfig
from oversight_rl.models.actor_critic import DeterministicPolicy

KIND = "training checkpoint"


def save_checkpoint(path: Path, state: dict[str, Any]) -> None:
    """Write ``state`` to ``path`` atomically, sealed with its digest."""
    save_sealed(path, KIND, state)


def load_checkpoint(path: Path | str) -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint` (digest verified).

    Raises:
        FileNotFoundError: if ``path`` does not exist.
        CheckpointError: if it is not an intact training checkpoint.
    """
    return load_sealed(path, KIND)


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
        to the :class:`~oversight_rl.evaluation.evaluator.Evaluator`) and ``starts`` attributes.
    """
    state = load_checkpoint(resolve_checkpoint(checkpoint_path, "best.pt"))
    cfg = state["config"]
    env = structured(EnvConfig, cfg["env"], "env")
    learner = make_learner(
        cfg["algo"], cfg["model"], state["observation_dim"], state["control_high"],
        env.params, agents=env.agents,
    )
    learner.load_state_dict(state["learner"])
    policy = learner.deploy_policy()
    policy.observation = cfg["env"].get("observation", "public")  # what it was trained on
    if name is not None:
        policy.name = name
    return policy
