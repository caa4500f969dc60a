"""Policy-agnostic batched Monte Carlo evaluation (spec section 9).

:class:`Evaluator` runs a policy on ``paths`` common-noise paths per initial regime in one
batched environment (the two starts share path identities, hence noise), collects the per-path
records of spec section 9 and summarises them with :mod:`oversight_rl.stats`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from tensordict import TensorDictBase
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.utils import step_mdp
from tqdm.auto import tqdm

from oversight_rl.config import STARTS
from oversight_rl.envs import TurbulentOversightEnv
from oversight_rl.params import ModelParams
from oversight_rl.recommender import NominalRecommender
from oversight_rl.stats import BurstTracker, paired_difference, summarise
from oversight_rl.transforms import HawkesFilterBank, PolicyObservation

Policy = Callable[[TensorDictBase], TensorDictBase]


def make_env(
    params: ModelParams,
    batch_size: int,
    initial_regime: int | str | torch.Tensor,
    *,
    filters: bool = True,
    path_ids: torch.Tensor | None = None,
    seed: int = 0,
    dtype: torch.dtype = torch.float32,
    device: str = "cpu",
    recommender: NominalRecommender | None = None,
    max_reported_incidents: int = 8,
) -> TransformedEnv:
    """The simulator with the filter bank and the 46-number policy observation."""
    base = TurbulentOversightEnv(
        params,
        batch_size=batch_size,
        initial_regime=initial_regime,
        path_ids=path_ids,
        seed=seed,
        dtype=dtype,
        device=device,
        recommender=recommender,
        max_reported_incidents=max_reported_incidents,
    )
    rates = params.filter_rates
    return TransformedEnv(base, Compose(HawkesFilterBank(rates, enabled=filters), PolicyObservation()))


class Evaluator:
    """Evaluates policies on common-noise paths from each initial regime.

    Args:
        params: model parameters.
        paths: paths per initial regime.
        seed: the evaluation seed (the same for every policy: common random numbers).
        starts: which of ``"ai_start"``, ``"human_start"`` to run.
        filters: compute the filter bank (False: the filter coordinates stay zero).
        dtype, device: of the simulation.
        recommender: a prebuilt nominal recommender (loaded from its cache if None).
        progress: show a progress bar.

    Examples:
        >>> from oversight_rl.policies import PureAIPolicy
        >>> evaluator = Evaluator(ModelParams(), paths=64, progress=False)
        >>> records = evaluator.run(PureAIPolicy())
        >>> sorted(records)
        ['ai_start']
        >>> summary = evaluator.summarise(records)  # doctest: +SKIP
    """

    def __init__(
        self,
        params: ModelParams,
        paths: int = 4096,
        seed: int = 2024,
        starts: Sequence[str] = tuple(STARTS),
        *,
        filters: bool = True,
        dtype: torch.dtype = torch.float32,
        device: str = "cpu",
        recommender: NominalRecommender | None = None,
        max_reported_incidents: int = 8,
        progress: bool = True,
    ) -> None:
        unknown = [s for s in starts if s not in STARTS]
        if unknown or not starts:
            raise ValueError(f"starts={list(starts)} is invalid; allowed: subsets of {list(STARTS)}")
        if paths < 2:
            raise ValueError(f"paths={paths} is out of range; allowed: integers >= 2")
        self.params, self.paths, self.seed, self.starts = params, int(paths), int(seed), tuple(starts)
        self.filters, self.dtype, self.device, self.progress = filters, dtype, device, progress
        self.max_reported_incidents = max_reported_incidents
        self.recommender = recommender if recommender is not None else NominalRecommender(params)

    def run(self, policy: Policy, starts: Sequence[str] | None = None) -> dict[str, dict]:
        """Per-path records of ``policy`` for each start it supports.

        Starts the policy does not list in its ``starts`` attribute (if it has one) are skipped.

        Returns:
            ``{start: records}`` with the record keys of :func:`oversight_rl.stats.summarise`
            plus ``"reward"`` (the summed rewards, equal to the objective).
        """
        starts = [s for s in (starts or self.starts) if s in getattr(policy, "starts", STARTS)]
        if not starts:
            raise ValueError(f"policy {policy!r} supports none of the starts {list(self.starts)}")
        n = self.paths
        regimes = torch.cat([torch.full((n,), STARTS[s], dtype=torch.long) for s in starts])
        env = make_env(
            self.params,
            n * len(starts),
            regimes,
            filters=self.filters,
            path_ids=torch.arange(n).repeat(len(starts)),
            seed=self.seed,
            dtype=self.dtype,
            device=self.device,
            recommender=self.recommender,
            max_reported_incidents=self.max_reported_incidents,
        )
        records = self._rollout(env, policy, f"evaluate {policy!r}")
        return {s: {k: v[i * n:(i + 1) * n] for k, v in records.items()} for i, s in enumerate(starts)}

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
                td = env.step(policy(td))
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
                td = step_mdp(td)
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
