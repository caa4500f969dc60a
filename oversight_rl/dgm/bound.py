"""The Lagrangian bound estimate of a network at ``c = 0`` (docs/model.md section 11.6).

For every price ``lambda >= 0``, ``V <= sum_i V^i_lambda(s^i_0) + lambda m T``, with
``V^i_lambda`` the single-agent oracle value at the human cost ``k0 + lambda``. With the solved
oracles' DGM values in place of the exact ones, and the minimum over the solved prices only,
the result is an estimate.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from oversight_rl.dgm.checkpoint import load_solved, start_values
from oversight_rl.dgm.index import oracle_prices
from oversight_rl.evaluation.stats import Z90
from oversight_rl.physics.network import Network
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.regimes import STARTS


def lagrangian_bound(oracles: Sequence[str | Path | Sequence[str | Path]], network: Network,
                     params: ModelParams) -> dict[str, dict]:
    """The bound estimate for each start (``ai_start``: every agent AI; ``human_start``: the
    first ``m`` agents Human).

    Args:
        oracles: one entry per price: a solve folder of ``benchmark=oracle`` for every agent
            (each agent's parameters but for ``human_cost_scale``, which sets the price), or a
            list of one such folder per agent (agents of different parameters, one price).
        network: an uncoupled network whose agents share the price of each entry.
        params: the base parameters.

    Returns:
        ``{start: {"estimate", "lambda", "prices": [{"lambda", "oracle", "dgm", "monte_carlo",
        "mc_ci_low", "mc_ci_high"}, ...]}}`` (``oracle``: the entry, a folder or the list):
        ``dgm`` is ``sum_i V^i_lambda + lambda m T`` with
        the networks' values at the start state, ``monte_carlo`` the same with the oracle's
        Monte Carlo values (its ``benchmark.json``; the interval adds the agents' standard
        errors, a conservative width); ``estimate`` is the smallest ``dgm``.

    Raises:
        ValueError: for a coupled network, an oracle of other parameters, or agents of
            different prices.
    """
    if network.coupled:
        raise ValueError(f"coupling={network.coupling:g}: the Lagrangian bound holds for "
                         "uncoupled agents only; allowed: coupling=0 (or a graph without edges)")
    if not oracles:
        raise ValueError("oracles is empty; allowed: one or more solve folders of "
                         "benchmark=oracle")
    m, n_agents, horizon = network.supervisors, network.agents, params.horizon
    rows = {start: [] for start in STARTS}
    solved = {}
    for entry in oracles:
        folders = [entry] * n_agents if isinstance(entry, (str, Path)) else list(entry)
        for folder in folders:
            if str(folder) not in solved:
                solved[str(folder)] = _solved(folder)
        mine = [solved[str(f)] for f in folders]
        prices = oracle_prices([s[0] for s in mine], network, params)
        if max(prices) - min(prices) > 1e-12:
            raise ValueError(f"oracles: {entry} gives the agents different prices {prices}; "
                             "allowed: agents of one human cost")
        shift = prices[0] * m * horizon
        for start in STARTS:  # the first m agents start Human at the supervised start
            own = ["human_start" if start == "human_start" and i < m else "ai_start"
                   for i in range(n_agents)]
            dgm = sum(s[1][o] for s, o in zip(mine, own, strict=True)) + shift
            mean = sum(s[2][o]["mean"] for s, o in zip(mine, own, strict=True)) + shift
            se = sum(s[2][o]["se"] for s, o in zip(mine, own, strict=True))
            rows[start].append({
                "lambda": prices[0],
                "oracle": str(entry) if isinstance(entry, (str, Path)) else [str(f) for f in entry],
                "dgm": dgm,
                "monte_carlo": mean,
                "mc_ci_low": mean - Z90 * se,
                "mc_ci_high": mean + Z90 * se,
            })
    out = {}
    for start, prices in rows.items():
        best = min(prices, key=lambda r: r["dgm"])
        out[start] = {"estimate": best["dgm"], "lambda": best["lambda"], "prices": prices}
    return out


def _solved(folder: str | Path) -> tuple[ModelParams, dict[str, float], dict[str, dict]]:
    """An oracle solve's parameters, its networks' start values and its Monte Carlo values."""
    hjb, values, spec, _ = load_solved(folder)
    if spec.benchmark != "oracle":
        raise ValueError(f"oracles: {folder} holds the {spec.benchmark} benchmark; allowed: "
                         "solve folders of benchmark=oracle")
    mc = json.loads((Path(folder) / "benchmark.json").read_text())["value"]
    return hjb.params, start_values(hjb, values, list(STARTS)), mc
