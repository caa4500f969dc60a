"""Small helpers shared by the tests."""

from __future__ import annotations

import math

import torch

from oversight_rl.envs import TurbulentOversightEnv
from oversight_rl.physics.simulator import IntervalOutcome, SimState

Z_TEST = 4.0  # tolerance in Monte Carlo standard errors (two-sided p ~ 6e-5 per check)


def constant_action(n: int, a: float, e: float, nu: float, dtype=torch.float64) -> torch.Tensor:
    return torch.tensor([a, e, nu], dtype=dtype).expand(n, 3).clone()


def run_constant(
    env: TurbulentOversightEnv, a: float, e: float, nu: float, steps: int | None = None
) -> tuple[SimState, list[IntervalOutcome]]:
    """Reset ``env`` and advance its simulator with constant controls; returns the final state
    and the outcome of every interval."""
    env.reset()
    state, outcomes = env.state, []
    steps = env.params.decisions_per_episode if steps is None else steps
    action = constant_action(env.numel(), a, e, nu, env.dtype)
    for _ in range(steps):
        state, outcome = env.sim.advance(state, action)
        outcomes.append(outcome)
    return state, outcomes


def assert_mean_close(sample: torch.Tensor, expected: float, extra: float = 0.0, what: str = ""):
    """``|mean - expected| <= Z_TEST * se + extra`` with the sample's standard error."""
    sample = sample.double()
    se = sample.std().item() / math.sqrt(sample.numel())
    err = abs(sample.mean().item() - expected)
    assert err <= Z_TEST * se + extra, (
        f"{what}: mean {sample.mean().item():.6g} vs exact {expected:.6g} "
        f"(|error| {err:.3g} > {Z_TEST} se {se:.3g} + {extra:.3g})"
    )
