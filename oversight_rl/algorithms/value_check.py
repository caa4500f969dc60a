"""What a critic believes against what happens: its value of the visited decisions beside their
Monte Carlo return-to-go, per episode of the collecting paths.

An off-policy learner hands :meth:`EpisodeValueCheck.add` each vector step's mean critic value
of the collected (observation, control) pairs and mean training reward (``r / 50``). When the
paths' episodes end (the batch runs in lockstep), :meth:`add` returns, for that episode,

* ``value_mean``: the mean over its decisions of the critic's value,
* ``return_to_go_mean``: the mean over its decisions of the realised return-to-go of the
  collecting (exploring) policy, ``G_t = sum_{s >= t} r_s / 50``,

so a curve of the two shows an overestimate (or a critic that has not yet learned the horizon)
at a glance. Averages over paths commute with the sums over time, so the per-step means are all
that is kept.

Examples:
    >>> check = EpisodeValueCheck()
    >>> check.add(-1.5, -0.5, False), check.add(-1.0, -1.0, True)
    ({}, {'value_mean': -1.25, 'return_to_go_mean': -1.25})
"""

from __future__ import annotations


class EpisodeValueCheck:
    """Per-episode mean critic value and mean Monte Carlo return-to-go (see the module)."""

    def __init__(self) -> None:
        self.values: list[float] = []
        self.rewards: list[float] = []

    def add(self, value: float, reward: float, episode_end: bool) -> dict[str, float]:
        """One vector step; the episode's two means when it ends, else ``{}``."""
        self.values.append(float(value))
        self.rewards.append(float(reward))
        if not episode_end:
            return {}
        to_go, total = [], 0.0
        for r in reversed(self.rewards):
            total += r
            to_go.append(total)
        n = len(self.values)
        out = {"value_mean": sum(self.values) / n, "return_to_go_mean": sum(to_go) / n}
        self.values, self.rewards = [], []
        return out

    def state_dict(self) -> dict[str, list[float]]:
        return {"values": list(self.values), "rewards": list(self.rewards)}

    def load_state_dict(self, state: dict[str, list[float]]) -> None:
        self.values, self.rewards = list(state["values"]), list(state["rewards"])
