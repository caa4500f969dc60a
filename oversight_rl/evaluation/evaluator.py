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
from oversight_rl.envs.factory import EnvSpec, check_spec, make_env, make_network_env
from oversight_rl.envs.network import GROUP, network_regimes
from oversight_rl.envs.policy import Policy, as_policy
from oversight_rl.envs.resources import check_memory
from oversight_rl.evaluation.stats import (
    BurstTracker,
    paired_difference,
    summarise,
    summarise_network,
)
from oversight_rl.physics.regimes import AI, HUMAN, STARTS


@dataclass
class EvalConfig:
    """The ``eval`` config group: paths per initial regime, the common-noise seed, the starts,
    the fraction of invalid paths a valid run may have (none by default) and whether the run
    folder gets every path's objective (``paths.csv``, :mod:`oversight_rl.evaluation.paths`)."""

    paths: int = 4096
    seed: int = 2024
    starts: list[str] = field(default_factory=lambda: list(STARTS))
    progress: bool = True
    # fraction of invalid paths (broken simulator bounds, over all starts) a run may have and
    # still count as valid; above it the run is marked invalid and its entry point exits 1
    max_invalid_fraction: float = 0.0
    # write every path's objective (paths.csv) for paired contrasts between runs
    save_paths: bool = False

    def __post_init__(self) -> None:
        check_range("eval.paths", self.paths, 2, integer=True)
        check_range("eval.max_invalid_fraction", self.max_invalid_fraction, 0.0, 1.0)
        check_seed("eval.seed", self.seed)
        check_starts("eval.starts", self.starts)


def check_policy_observation(policy: Policy, spec: EnvSpec) -> None:
    """Refuse a policy that reads another observation vector than ``spec``'s env gives."""
    if policy.observation not in (None, spec.observation):
        raise ValueError(
            f"policy {policy!r} reads the {policy.observation} observation, the env gives the "
            f"{spec.observation} one; allowed: env.observation={policy.observation}")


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
            ValueError: if it supports none of them, reads another observation than the env
                gives, or its settings do not fit the model.
        """
        policy = as_policy(policy)
        if "single" not in policy.envs:
            raise ValueError(f"policy {policy!r} acts on a network of agents only; allowed here "
                             "(one agent): a single-agent policy, or NetworkEvaluator")
        check_policy_observation(policy, self.spec)
        supported = [s for s in (starts or self.starts) if s in policy.starts]
        if not supported:
            raise ValueError(f"policy {policy!r} supports none of the starts {list(self.starts)}")
        policy.check_params(self.params)
        return supported

    def _rollout(self, env: TransformedEnv, policy: Policy, label: str,
                 group: str | None = None) -> dict[str, torch.Tensor]:
        """Per-path records (``[n]``), or per path and agent (``[n, N]``) with the per-agent
        entries under ``group`` (the network env's ``"agents"``; it adds ``"refused"``)."""
        p = self.params

        def key(name: str):
            return name if group is None else (group, name)

        env.set_seed(self.seed)
        td = env.reset()
        shape = td.get(key("quality")).shape[:-1]  # [n] or [n, N]
        f64 = {"dtype": torch.float64, "device": self.device}
        components = torch.zeros(*shape, 8, **f64)
        reward = torch.zeros(shape, **f64)
        human_time = torch.zeros(shape, **f64)
        human_effort = torch.zeros(shape, **f64)
        switches = torch.zeros(shape, **f64)
        refused = torch.zeros(shape, **f64)
        burst = BurstTracker(shape.numel(), device=self.device)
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
                info = nxt.get(key("info"))
                components += info.get("reward_components").double()
                reward += nxt.get(key("reward")).double().squeeze(-1)
                human_time += info.get("human_time").double().squeeze(-1)
                human_effort += info.get("human_effort").double().squeeze(-1)
                switches += info.get("switches").double().squeeze(-1)
                if group is not None:
                    refused += info.get("refused").double().squeeze(-1)
                epoch = (k + 1) * p.decision_interval
                burst.update(
                    (epoch - nxt.get(key("incident_ages")).double()).flatten(-2)
                    .reshape(shape.numel(), -1),
                    nxt.get(key("incident_mask")).flatten(-2).reshape(shape.numel(), -1),
                )
                td = env.step_mdp(td)
        if not bool(td.get("done").all()):
            raise RuntimeError("evaluation ended before the horizon on some paths")
        qv = info.get("qv").double().squeeze(-1)
        records = {
            "objective": components.sum(-1),
            "reward": reward,
            "terminal_quality": td.get(key("quality")).double().squeeze(-1),
            "volatility": torch.sqrt(qv / p.horizon),
            "qv": qv,
            "human_time": human_time,
            "human_effort": human_effort,
            "switches": switches,
            "incidents": td.get(key("incident_counts")).double().sum(-1),
            "burst": burst.burst.view(shape),
            "reward_components": components,
            "invalid": info.get("invalid").squeeze(-1),
        }
        if group is not None:
            records["refused"] = refused
        return records

    def summarise(self, records: dict[str, dict]) -> dict[str, dict]:
        """The spec's summary statistics for each start (invalid paths excluded and counted)."""
        if not (isinstance(records, dict) and all(isinstance(r, dict) for r in records.values())):
            raise TypeError(f"records={short_repr(records)} is a {type(records).__name__}; "
                            "allowed: the {start: records} dict that run returns")
        return {s: summarise(r, self.params.horizon) for s, r in records.items()}


class NetworkEvaluator(Evaluator):
    """Evaluates network policies (``envs`` holding ``"network"``) on common-noise paths of a
    network of agents (``spec.network``; docs/model.md section 11.7).

    The starts: ``ai_start`` (every agent AI) and ``human_start`` (the first ``m`` agents Human,
    the others AI: the network env's ``supervised``). Agent ``i`` of path ``p`` draws from the
    same streams under every policy and in both starts. Records are per path and agent
    ``[n, N]``, with ``"refused"`` (take-overs refused for want of a supervisor); the summary
    holds the network's statistics and every agent's (:func:`summarise_network`).

    Examples:
        >>> from oversight_rl.evaluation.baselines import PureAIPolicy
        >>> from oversight_rl.physics.network import Network
        >>> spec = EnvSpec(network=Network(agents=2))
        >>> records = NetworkEvaluator(spec, paths=8, progress=False).run(PureAIPolicy())
        >>> records["ai_start"]["objective"].shape
        torch.Size([8, 2])
    """

    def __init__(self, spec: EnvSpec, *args, **kwargs) -> None:
        super().__init__(spec, *args, **kwargs)
        self.network = spec.network
        check_memory(spec.params, self.paths * len(self.starts) * self.network.agents,
                     "paths x agents", spec.dtype)

    def run(self, policy: Policy, starts: Sequence[str] | None = None) -> dict[str, dict]:
        """Per-path, per-agent records ``[n, N]`` of ``policy`` for each start it supports."""
        policy = as_policy(policy)
        starts = self.check_policy(policy, starts)
        n, net = self.paths, self.network
        supervised = torch.full((net.agents,), AI, dtype=torch.long)
        supervised[: net.supervisors] = HUMAN
        regimes = torch.cat([
            (supervised if STARTS[s] == HUMAN else torch.full_like(supervised, AI)).expand(n, -1)
            for s in starts
        ])
        env = make_network_env(
            self.spec,
            n * len(starts),
            network_regimes(regimes, n * len(starts), net),
            filters=self.filters,
            path_ids=torch.arange(n).repeat(len(starts)),
            seed=self.seed,
        )
        records = self._rollout(env, policy, f"evaluate {policy!r}", group=GROUP)
        return {s: {k: v[i * n:(i + 1) * n] for k, v in records.items()}
                for i, s in enumerate(starts)}

    def check_policy(self, policy: Policy, starts: Sequence[str] | None = None) -> list[str]:
        """As :meth:`Evaluator.check_policy` for a network policy, which is also told the
        network (``check_network``).

        Raises:
            ValueError: for a policy that does not act on a network, supports none of the
                starts, or whose settings do not fit the model or the network.
        """
        policy = as_policy(policy)
        if "network" not in policy.envs:
            raise ValueError(
                f"policy {policy!r} is a single-agent policy; allowed on a network of "
                f"agents={self.network.agents}: a network policy (policy=pure_ai, static, "
                "index, or a network learner's checkpoint: algo=network_hawkes_ppo)")
        supported = [s for s in (starts or self.starts) if s in policy.starts]
        if not supported:
            raise ValueError(f"policy {policy!r} supports none of the starts {list(self.starts)}")
        policy.check_params(self.params)
        policy.check_network(self.network, self.params)
        return supported

    def summarise(self, records: dict[str, dict]) -> dict[str, dict]:
        """The network's and every agent's statistics for each start."""
        return {s: summarise_network(r, self.params.horizon, self.network.supervisors)
                for s, r in records.items()}


def paired_contrast(first: dict[str, dict], second: dict[str, dict], key: str = "objective"):
    """Paired path differences ``first - second`` of ``key`` for each start both have.

    Paths invalid under either policy are excluded.
    """
    out = {}
    for start in first.keys() & second.keys():
        valid = ~(first[start]["invalid"] | second[start]["invalid"])
        out[start] = paired_difference(first[start][key][valid], second[start][key][valid])
    return out
