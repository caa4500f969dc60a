"""Policy-agnostic batched Monte Carlo evaluation (docs/model.md section 8).

:class:`Evaluator` runs a policy on ``paths`` common-noise paths per initial regime in one
batched environment (the two starts share path identities, hence noise), collects the per-path
records of docs/model.md section 8 and summarises them with :mod:`oversight_rl.evaluation.stats`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import torch
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv
from tqdm.auto import tqdm

from oversight_rl.common.checks import check_range, check_seed, short_repr
from oversight_rl.envs.factory import EnvSpec, check_spec, make_env
from oversight_rl.envs.policy import Policy, as_policy
from oversight_rl.envs.resources import check_memory
from oversight_rl.evaluation.stats import BurstTracker, paired_difference, summarise
from oversight_rl.physics.regimes import STARTS


@dataclass
class EvalConfig:
    """The ``eval`` config group: paths per initial regime, the common-noise seed, the starts
    and the fraction of invalid paths a valid run may have (none by default)."""

    paths: int = 4096
    seed: int = 2024
    starts: list[str] = field(default_factory=lambda: list(STARTS))
    progress: bool = True
    # fraction of invalid paths (broken simulator bounds, over all starts) a run may have and
    # still count as valid; above it the run is marked invalid and its entry point exits 1
    max_invalid_fraction: float = 0.0

    def __post_init__(self) -> None:
        check_range("eval.paths", self.paths, 2, integer=True)
        check_range("eval.max_invalid_fraction", self.max_invalid_fraction, 0.0, 1.0)
        check_seed("eval.seed", self.seed)
        check_starts("eval.starts", self.starts)


def check_starts(name: str, starts: Sequence[str]) -> None:
    """Raise ``ValueError`` unless ``starts`` is a non-empty list of distinct known starts."""
    if not starts or any(s not in STARTS for s in starts) or len(set(starts)) != len(starts):
        raise ValueError(
            f"{name}={list(starts)} is invalid; allowed: a non-empty subset of {list(STARTS)}"
        )


class Evaluator:
    """Evaluates policies on common-noise paths from each initial regime.

    Args:
        spec: the simulated environment (parameters, dtype, device, recommender).
        paths: paths per initial regime.
        seed: the evaluation seed (the same for every policy: common random numbers).
        starts: which of ``"ai_start"``, ``"human_start"`` to run.
        filters: compute the filter bank (False: the filter coordinates stay zero).
        progress: show a progress bar.

    Examples:
        >>> from oversight_rl.evaluation.baselines import PureAIPolicy
        >>> evaluator = Evaluator(EnvSpec(), paths=64, progress=False)
        >>> records = evaluator.run(PureAIPolicy())
        >>> sorted(records)
        ['ai_start']
        >>> summary = evaluator.summarise(records)  # doctest: +SKIP
    """

    def __init__(
        self,
        spec: EnvSpec,
        paths: int = 4096,
        seed: int = 2024,
        starts: Sequence[str] = tuple(STARTS),
        *,
        filters: bool = True,
        progress: bool = True,
    ) -> None:
        check_spec(spec, "Evaluator")
        check_starts("starts", starts)
        check_range("paths", paths, 2, integer=True)
        seed = check_seed("seed", seed)
        check_memory(spec.params, int(paths) * len(starts), "paths", spec.dtype)
        self.spec, self.params = spec, spec.params
        self.paths, self.seed, self.starts = int(paths), seed, tuple(starts)
        self.filters, self.device, self.progress = filters, spec.device, progress

    def run(self, policy: Policy, starts: Sequence[str] | None = None) -> dict[str, dict]:
        """Per-path records of ``policy`` for each start it supports.

        Starts the policy is not meaningful for (its ``starts``) are skipped
        (:meth:`check_policy`).

        Returns:
            ``{start: records}`` with the record keys of
            :func:`oversight_rl.evaluation.stats.summarise` plus ``"reward"`` (the summed
            rewards, equal to the objective).
        """
        starts = self.check_policy(policy, starts)
        n = self.paths
        regimes = torch.cat([torch.full((n,), STARTS[s], dtype=torch.long) for s in starts])
        env = make_env(
            self.spec,
            n * len(starts),
            regimes,
            filters=self.filters,
            path_ids=torch.arange(n).repeat(len(starts)),
            seed=self.seed,
        )
        records = self._rollout(env, policy, f"evaluate {policy!r}")
        return {s: {k: v[i * n:(i + 1) * n] for k, v in records.items()}
                for i, s in enumerate(starts)}

    def check_policy(self, policy: Policy, starts: Sequence[str] | None = None) -> list[str]:
        """The starts (of ``starts``, default the evaluator's) that ``policy`` is meaningful for
        (its ``starts``); the policy checks its settings against the model's (``check_params``;
        :mod:`oversight_rl.envs.policy` is the contract).

        Raises:
            ValueError: if it supports none of them, or its settings do not fit the model.
        """
        policy = as_policy(policy)
        supported = [s for s in (starts or self.starts) if s in policy.starts]
        if not supported:
            raise ValueError(f"policy {policy!r} supports none of the starts {list(self.starts)}")
        policy.check_params(self.params)
        return supported

    def _rollout(self, env: TransformedEnv, policy: Policy, label: str) -> dict[str, torch.Tensor]:
        p = self.params
        n = env.batch_size[0]
        env.set_seed(self.seed)
        td = env.reset()
        f64 = {"dtype": torch.float64, "device": self.device}
        components = torch.zeros(n, 8, **f64)
        reward = torch.zeros(n, **f64)
        human_time = torch.zeros(n, **f64)
        human_effort = torch.zeros(n, **f64)
        switches = torch.zeros(n, **f64)
        burst = BurstTracker(n, device=self.device)
        decisions = p.decisions_per_episode
        with torch.no_grad():
            for k in tqdm(range(decisions), desc=label, unit="decision", disable=not self.progress,
                          leave=False):
                out = policy(td)
                if not isinstance(out, TensorDictBase):
                    raise TypeError(f"policy={policy!r} returned a {type(out).__name__}; allowed: "
                                    'the tensordict it was given, with "action" set')
                td = env.step(out)
                nxt = td.get("next")
                info = nxt.get("info")
                components += info.get("reward_components").double()
                reward += nxt.get("reward").double().squeeze(-1)
                human_time += info.get("human_time").double().squeeze(-1)
                human_effort += info.get("human_effort").double().squeeze(-1)
                switches += info.get("switches").double().squeeze(-1)
                epoch = (k + 1) * p.decision_interval
                burst.update(
                    (epoch - nxt.get("incident_ages").double()).flatten(1),
                    nxt.get("incident_mask").flatten(1),
                )
                td = env.step_mdp(td)
        if not bool(td.get("done").all()):
            raise RuntimeError("evaluation ended before the horizon on some paths")
        qv = info.get("qv").double().squeeze(-1)
        return {
            "objective": components.sum(-1),
            "reward": reward,
            "terminal_quality": td.get("quality").double().squeeze(-1),
            "volatility": torch.sqrt(qv / p.horizon),
            "qv": qv,
            "human_time": human_time,
            "human_effort": human_effort,
            "switches": switches,
            "incidents": td.get("incident_counts").double().sum(-1),
            "burst": burst.burst,
            "reward_components": components,
            "invalid": info.get("invalid").squeeze(-1),
        }

    def summarise(self, records: dict[str, dict]) -> dict[str, dict]:
        """The spec's summary statistics for each start (invalid paths excluded and counted)."""
        if not (isinstance(records, dict) and all(isinstance(r, dict) for r in records.values())):
            raise TypeError(f"records={short_repr(records)} is a {type(records).__name__}; "
                            "allowed: the {start: records} dict that run returns")
        return {s: summarise(r, self.params.horizon) for s, r in records.items()}


def paired_contrast(first: dict[str, dict], second: dict[str, dict], key: str = "objective"):
    """Paired path differences ``first - second`` of ``key`` for each start both have.

    Paths invalid under either policy are excluded.
    """
    out = {}
    for start in first.keys() & second.keys():
        valid = ~(first[start]["invalid"] | second[start]["invalid"])
        out[start] = paired_difference(first[start][key][valid], second[start][key][valid])
    return out
