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


def lagrangian_bound(oracles: Sequence[str | Path], network: Network,
                     params: ModelParams) -> dict[str, dict]:
    """The bound estimate for each start (``ai_start``: every agent AI; ``human_start``: the
    first ``m`` agents Human).

    Args:
        oracles: solve folders of ``benchmark=oracle``, one per price (each agent's parameters
            but for ``human_cost_scale``, which sets the price).
        network: an uncoupled network whose agents share one price per oracle.
        params: the base parameters.

    Returns:
        ``{start: {"estimate", "lambda", "prices": [{"lambda", "oracle", "dgm", "monte_carlo",
        "mc_ci_low", "mc_ci_high"}, ...]}}``: ``dgm`` is ``sum_i V^i_lambda + lambda m T`` with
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
    humans = {"ai_start": 0, "human_start": m}
    rows = {start: [] for start in STARTS}
    for folder in oracles:
        hjb, values, spec, _ = load_solved(folder)
        if spec.benchmark != "oracle":
            raise ValueError(f"oracles: {folder} holds the {spec.benchmark} benchmark; allowed: "
                             "solve folders of benchmark=oracle")
        prices = oracle_prices(hjb.params, network, params)
        if max(prices) - min(prices) > 1e-12:
            raise ValueError(f"oracles: {folder} gives the agents different prices {prices}; "
                             "allowed: agents of one human cost")
        price = prices[0]
        dgm = start_values(hjb, values, list(STARTS))
        mc = json.loads((Path(folder) / "benchmark.json").read_text())["value"]
        for start, h in humans.items():
            ai = n_agents - h
            shift = price * m * horizon
            mean = h * mc["human_start"]["mean"] + ai * mc["ai_start"]["mean"] + shift
            se = h * mc["human_start"]["se"] + ai * mc["ai_start"]["se"]
            rows[start].append({
                "lambda": price,
                "oracle": str(folder),
                "dgm": h * dgm["human_start"] + ai * dgm["ai_start"] + shift,
                "monte_carlo": mean,
                "mc_ci_low": mean - Z90 * se,
                "mc_ci_high": mean + Z90 * se,
            })
    out = {}
    for start, prices in rows.items():
        best = min(prices, key=lambda r: r["dgm"])
        out[start] = {"estimate": best["dgm"], "lambda": best["lambda"], "prices": prices}
    return out
