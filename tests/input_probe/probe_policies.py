"""Policies for the input probe's cases (importable by Hydra's ``_target_`` in a probe case:
the probe's folder is on the path of every case it forks)."""

from __future__ import annotations

from oversight_rl.evaluation.baselines import PureAIPolicy


class FailingPolicy(PureAIPolicy):
    """Pure AI for 40 decisions, then a ``ValueError``: an error raised during an evaluation
    (while its progress bar is drawn)."""

    calls = 0

    def __call__(self, tensordict):
        FailingPolicy.calls += 1
        if FailingPolicy.calls > 40:
            raise ValueError("FailingPolicy: policy.fail_at=40 decisions reached (a probe case)")
        return super().__call__(tensordict)
