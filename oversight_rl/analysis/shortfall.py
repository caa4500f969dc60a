"""Where a policy loses value against a reference (the oracle), on the evaluation paths.

:class:`LoadRecorder` wraps a policy for the :class:`~oversight_rl.evaluation.Evaluator`: at every
decision of the policy's own paths it also asks the reference what it would do in the same
state, and records the incident load there, in the units of the delegation maps (the canonical
``k`` whose AI-mode intensity ``L = lambda^S + lambda^A`` is nearest the path's, from the
simulator's :meth:`~oversight_rl.physics.Simulator.intensity` of the path's active filters).
The two *disagree* at a decision when one of them makes a switch likely
(``nu > ln 2 / switch_horizon``, as the take-back rule) and the other does not. The largest
load at which they disagree on a path bins that path's paired objective difference (policy
minus reference on the same common-noise path, :func:`shortfall`): nearly every path sees a
disagreement at a low load (the hand-back after a quiet spell), so the largest one is what
tells the paths apart.

The recorder runs in an env with the filter bank on (the reference and the load need it); a
policy trained without filters gets them at zero, as its own evaluation does.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from oversight_rl.analysis.maps import LoadStates
from oversight_rl.envs.policy import Policy, as_policy
from oversight_rl.envs.transforms import filter_columns
from oversight_rl.evaluation.evaluator import Evaluator
from oversight_rl.evaluation.stats import mean_interval
from oversight_rl.physics.simulator import Simulator

NEVER = -1  # the disagreement load of a path on which the two never disagree


def without_filters(tensordict: TensorDictBase) -> TensorDictBase:
    """A shallow copy with the filter bank and the observation's filter coordinates at zero."""
    view = tensordict.copy()
    observation = view.get("observation").clone()
    observation[..., filter_columns(view.get("filters").shape[-2:].numel())] = 0.0
    view.set("observation", observation)
    return view.set("filters", torch.zeros_like(view.get("filters")))


class LoadRecorder(Policy):
    """``policy`` for the evaluator, recording the load of each decision and, with a
    ``reference``, where the two policies' switch decisions differ.

    Args:
        policy: the evaluated policy (its ``filters``, if False, hides the filters).
        reference: the policy compared with, asked at the same states (None: loads only).
        loads: the canonical histories that name the load bins.
        simulator: the simulator whose intensity bookkeeping measures the load.
        threshold: a switch is likely when ``nu > threshold``.
    """

    def __init__(self, policy: Policy, reference: Policy | None, loads: LoadStates,
                 simulator: Simulator, threshold: float) -> None:
        policy = as_policy(policy)
        self.policy, self.reference, self.loads = policy, reference, loads
        self.sim, self.threshold = simulator, float(threshold)
        self.filters, self.starts, self.name = policy.filters, policy.starts, policy.label
        self.bins = len(loads.ages)
        self.decisions = torch.zeros(2, self.bins, dtype=torch.long)  # [regime, k]
        self.disagreements = torch.zeros(2, self.bins, dtype=torch.long)
        self.worst_load: torch.Tensor | None = None  # per path: the largest load of a
        self.worst_time: torch.Tensor | None = None  # disagreement, and when it came first

    def load(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The load bin ``k`` of each path's state (its AI-mode intensity, nearest canonical)."""
        z = tensordict.get("filters")[..., self.loads.active.to(tensordict.device)]
        effort = torch.full(z.shape[:1], self.sim.params.ai_effort, dtype=self.sim.dtype)
        return self.loads.bins(self.sim.intensity(z.to(self.sim.dtype), effort).sum(-1).double())

    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase:
        n = tensordict.batch_size[0]
        t = tensordict.get("t").squeeze(-1)
        if self.worst_load is None or bool((t == 0).all()):  # a new run of the evaluator
            self.worst_load = torch.full((n,), NEVER, dtype=torch.long)
            self.worst_time = torch.full((n,), float("nan"), dtype=torch.float64)
        action = self.policy(tensordict if self.filters else without_filters(tensordict))
        action = action.get("action")
        regime = tensordict.get("regime").squeeze(-1).long()
        k = self.load(tensordict)
        self.decisions.index_put_((regime, k), torch.ones_like(k), accumulate=True)
        if self.reference is not None:
            other = self.reference(tensordict.copy()).get("action")
            differ = (action[:, 2] > self.threshold) != (other[:, 2] > self.threshold)
            self.disagreements.index_put_((regime, k), differ.long(), accumulate=True)
            worse = differ & (k > self.worst_load)
            self.worst_load = torch.where(worse, k, self.worst_load)
            self.worst_time = torch.where(worse, t.double(), self.worst_time)
        return tensordict.set("action", action)

    def __repr__(self) -> str:
        return self.name


@dataclass
class Shortfall:
    """The paired objective differences (policy minus reference) of one start, by load.

    Attributes:
        start: the start.
        difference: per valid path, policy minus reference objective.
        worst_load: per valid path, the largest load bin of a disagreement (``NEVER``).
        worst_time: per valid path, when the path first disagreed at that load (NaN if never).
        decisions, disagreements: ``[regime, k]`` counts over the policy's decisions.
        invalid: paths dropped (invalid under either policy).
    """

    start: str
    difference: torch.Tensor
    worst_load: torch.Tensor
    worst_time: torch.Tensor
    decisions: torch.Tensor
    disagreements: torch.Tensor
    invalid: int

    def rows(self) -> list[dict]:
        """A row for all paths, then one per disagreement load (``never`` first, then
        ``k = 0..``): paths, their share, the mean paired difference with its 90% interval,
        and the bin's contribution to the mean difference over all paths (the bins'
        contributions sum to it)."""
        n = len(self.difference)
        out = []
        for k in ["all", NEVER, *range(self.decisions.shape[1])]:
            sel = torch.ones(n, dtype=torch.bool) if k == "all" else self.worst_load == k
            count = int(sel.sum())
            row = {"start": self.start, "disagreement_k": "never" if k == NEVER else k,
                   "paths": count, "share": count / n}
            stat = mean_interval(self.difference[sel]) if count >= 2 else None
            row.update({
                "mean_difference": float(self.difference[sel].mean()) if count else float("nan"),
                "ci_low": stat["ci_low"] if stat else float("nan"),
                "ci_high": stat["ci_high"] if stat else float("nan"),
                "contribution": float(self.difference[sel].sum()) / n,
            })
            out.append(row)
        return out

    def decision_rows(self) -> list[dict]:
        """Per regime and load ``k``: the policy's decisions there and the share on which the
        two policies' switch decisions differ."""
        return decision_rows(self.start, self.decisions, self.disagreements)


def decision_rows(start: str, decisions: torch.Tensor,
                  disagreements: torch.Tensor | None = None) -> list[dict]:
    """Per regime and load ``k``: the decisions (``[regime, k]`` counts) and, given the
    disagreements, the share of them on which two policies' switch decisions differ."""
    out = []
    for regime, label in ((0, "Human"), (1, "AI")):
        for k in range(decisions.shape[1]):
            d = int(decisions[regime, k])
            row = {"start": start, "regime": label, "k": k, "decisions": d}
            if disagreements is not None:
                row["disagree"] = int(disagreements[regime, k]) / d if d else float("nan")
            out.append(row)
    return out


def shortfall(evaluator: Evaluator, recorder_policy: Policy, reference: Policy,
              loads: LoadStates, simulator: Simulator, threshold: float
              ) -> tuple[dict[str, dict], dict[str, dict], dict[str, Shortfall]]:
    """Evaluate ``recorder_policy`` (with a :class:`LoadRecorder` beside ``reference``) and
    ``reference`` on the evaluator's common-noise paths, start by start.

    Returns:
        The policy's and the reference's per-path records (``{start: records}``, as
        :meth:`Evaluator.run`) and each start's :class:`Shortfall`.
    """
    mine, theirs, out = {}, {}, {}
    for start in evaluator.starts:
        recorder = LoadRecorder(recorder_policy, reference, loads, simulator, threshold)
        mine.update(evaluator.run(recorder, starts=[start]))
        theirs.update(evaluator.run(reference, starts=[start]))
        valid = ~(mine[start]["invalid"] | theirs[start]["invalid"])
        difference = mine[start]["objective"] - theirs[start]["objective"]
        out[start] = Shortfall(start, difference[valid], recorder.worst_load[valid],
                               recorder.worst_time[valid], recorder.decisions,
                               recorder.disagreements, int((~valid).sum()))
    return mine, theirs, out
