"""Command line: delegation maps of a policy, beside the oracle's, and where it loses value.

    python -m oversight_rl.maps checkpoint=outputs/reports/hawkes_ppo/best.pt \\
        oracle=outputs/reports/oracle
    python -m oversight_rl.maps policy=dgm policy.run_dir=outputs/reports/oracle  # the oracle alone
    python -m oversight_rl.maps checkpoint=<best.pt> maps.times=[2,6] maps.loads=6

The run folder (``outputs/maps/<policy>/<date>``) receives, for the policy and (with
``oracle=<solve folder>``, solved for the same ``env.params``) the oracle:

* ``figures/<regime>_<control>.png``: ``nu`` in each regime and the Human's action and effort
  over ``(X, k)`` at each of ``maps.times``, the policy beside the oracle and their difference;
* ``maps.csv`` (every map value), ``rule.csv`` (the take-back and hand-back thresholds per
  ``(t, X)`` and their agreement);
* without an oracle, ``loads.csv``: the policy's decisions on ``eval.paths`` common-noise paths
  per start, by regime and load ``k`` (where its paths are);
* with an oracle, ``shortfall.csv``, ``disagreement.csv`` and ``figures/shortfall.png``: the
  paired objective difference (policy minus oracle) on ``eval.paths`` common-noise paths per
  start, binned by the largest load at which the two disagree on a path, and the share of
  decisions that disagree at each load;
* ``summary.json`` (the policy's statistics on those paths), ``table.md`` and
  ``run_info.json``, as every command.
"""

from __future__ import annotations

if __name__ == "__main__":  # before the imports below, which take seconds
    from oversight_rl.common.console import starting

    starting("maps")

import logging
import time
from pathlib import Path

from hydra.utils import instantiate
from omegaconf import DictConfig

from oversight_rl.analysis.map_figures import plot_map, plot_network_maps, plot_shortfall
from oversight_rl.analysis.maps import (
    NONE,
    REGIMES,
    DelegationMap,
    MapConfig,
    agreement,
    delegation_map,
    map_rows,
    rule_rows,
)
from oversight_rl.analysis.network_maps import network_map
from oversight_rl.analysis.shortfall import LoadRecorder, Shortfall, decision_rows, shortfall
from oversight_rl.app.command import hydra_command
from oversight_rl.common.checks import structured
from oversight_rl.common.files import write_csv, write_json
from oversight_rl.envs.factory import EnvConfig, EnvSpec
from oversight_rl.envs.policy import as_policy
from oversight_rl.evaluation.evaluator import EvalConfig, Evaluator, NetworkEvaluator
from oversight_rl.evaluation.stats import format_network_table, format_table
from oversight_rl.physics.configurations import configuration_label
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.regimes import AI, HUMAN
from oversight_rl.physics.simulator import Simulator
from oversight_rl.physics.threads import use_threads
from oversight_rl.runs.finish import finish
from oversight_rl.runs.folder import announce, claim

log = logging.getLogger(__name__)
FIGURES = ((AI, "switch_rate"), (HUMAN, "switch_rate"), (HUMAN, "action"), (HUMAN, "effort"))


def write_maps(run_dir: Path, maps: list[DelegationMap], params: ModelParams) -> list[Path]:
    """``maps.csv``, ``rule.csv`` and one figure per regime and control."""
    write_csv(run_dir / "maps.csv", [row for m in maps for row in map_rows(m)])
    write_csv(run_dir / "rule.csv", rule_rows(maps))
    return [plot_map(maps, regime, control, params,
                     run_dir / "figures" / f"{REGIMES[regime].lower()}_{control}.png")
            for regime, control in FIGURES]


def rule_table(maps: list[DelegationMap]) -> str:
    """Markdown: each map's take-back and hand-back thresholds at each time, per ``X``."""
    config = maps[0].config
    lines = []
    for kind in ("take_back", "hand_back"):
        lines += [f"{kind.replace('_', '-')} threshold k (-1: none on the grid)", "",
                  "| method | t | " + " | ".join(f"{x:g}" for x in config.qualities) + " |",
                  "| --- | --- |" + " --- |" * len(config.qualities)]
        for m in maps:
            rule = m.rule()[kind]
            for i, t in enumerate(config.times):
                lines.append(f"| {m.name} | {t:g} | "
                             + " | ".join(str(int(v)) for v in rule[i]) + " |")
        lines.append("")
    if len(maps) == 2:
        share = agreement(*maps)
        lines.append(f"agreement over the (t, X) grid: take-back {share['take_back']:.3f}, "
                     f"hand-back {share['hand_back']:.3f}; switch decisions over (t, regime, "
                     f"k, X): {share['switch_decision']:.3f}")
    return "\n".join(lines)


def shortfall_table(shortfalls: dict[str, Shortfall]) -> str:
    """The shortfall rows as a markdown table; a load bin without paths says so (its mean and
    interval are undefined), as does one path's (no interval)."""
    lines = [("| start | largest disagreement load k | paths | share | mean difference [90% CI] "
              "| contribution |"), "| --- | --- | --- | --- | --- | --- |"]
    for s in shortfalls.values():
        for r in s.rows():
            mean = ("no paths" if r["paths"] == 0 else f"{r['mean_difference']:+.3f} "
                    + ("(one path: no interval)" if r["paths"] == 1
                       else f"[{r['ci_low']:+.3f}, {r['ci_high']:+.3f}]"))
            lines.append(f"| {r['start']} | {r['disagreement_k']} | {r['paths']} | "
                         f"{r['share']:.3f} | {mean} | {r['contribution']:+.3f} |")
    return "\n".join(lines)


def maps(cfg: DictConfig, run_dir: Path) -> dict:
    """Draw the configured policy's maps (beside the oracle's, with ``oracle=``), evaluate it
    on the common-noise paths and write the run folder; returns the policy's summary."""
    claim(run_dir)
    grid: MapConfig = structured(MapConfig, cfg.maps, "maps")
    settings: EvalConfig = structured(EvalConfig, cfg.eval, "eval")
    spec = EnvSpec.from_config(structured(EnvConfig, cfg.env, "env"))
    grid.check(spec.params)
    use_threads(cfg.get("threads"), cfg.get("kernel_threads"))
    if cfg.get("checkpoint"):
        from oversight_rl.training.checkpoint import load_policy  # training stack only if needed

        policy = load_policy(cfg.checkpoint)
    else:
        policy = as_policy(instantiate(cfg.policy))
    if "single" not in policy.envs:
        return network_maps(cfg, run_dir, policy, spec, grid, settings)
    policy.check_params(spec.params)  # its settings against the model's, before any map
    oracle = None
    if cfg.get("oracle"):
        from oversight_rl.dgm.checkpoint import load_oracle  # the DGM stack only if needed

        oracle = load_oracle(cfg.oracle, spec.params)
    announce(run_dir, f"maps {policy!r}")
    began = time.perf_counter()
    found = [delegation_map(policy, spec, grid)]
    if oracle is not None:
        found.append(delegation_map(oracle, spec, grid))
    run_dir.mkdir(parents=True, exist_ok=True)
    write_maps(run_dir, found, spec.params)
    rules = rule_table(found)
    log.info("take-back rule (nu > %.3f):\n%s", grid.threshold, rules)

    evaluator = Evaluator(spec, paths=settings.paths, seed=settings.seed,
                          starts=list(settings.starts), progress=settings.progress)
    simulator = Simulator(spec.params, spec.recommender, spec.dtype)
    loads = found[0].loads
    if oracle is None:
        records, visits = {}, []
        for start in [s for s in evaluator.starts if s in policy.starts]:
            recorder = LoadRecorder(policy, None, loads, simulator, grid.threshold)
            records.update(evaluator.run(recorder, starts=[start]))
            visits += decision_rows(start, recorder.decisions)
        write_csv(run_dir / "loads.csv", visits)
        body = rules
    else:
        records, _, shortfalls = shortfall(evaluator, policy, oracle, loads, simulator,
                                           grid.threshold)
        write_csv(run_dir / "shortfall.csv", [r for s in shortfalls.values() for r in s.rows()])
        write_csv(run_dir / "disagreement.csv",
                  [r for s in shortfalls.values() for r in s.decision_rows()])
        write_json(run_dir / "shortfall.json", {s: v.rows() for s, v in shortfalls.items()})
        plot_shortfall(shortfalls, (found[0].name, found[1].name),
                       run_dir / "figures" / "shortfall.png")
        differences = shortfall_table(shortfalls)
        body = (f"{rules}\n\nPaired objective difference {found[0].name} - {found[1].name} "
                f"on {settings.paths} common-noise paths per start (seed {settings.seed}), by "
                f"the largest load at which the two disagree on a path:\n\n{differences}")
        log.info("shortfall against %s:\n%s", found[1].name, differences)
    summary = evaluator.summarise(records)
    table = format_table({f"{policy!r} / {s}": v for s, v in summary.items()}, markdown=True)
    wall = time.perf_counter() - began
    finish(run_dir, summary, settings.max_invalid_fraction, f"{body}\n\n{table}",
           seed=settings.seed, method=found[0].name,
           configuration=configuration_label(spec.params), wall_time_s=wall,
           title=f"Delegation maps: {' beside '.join(m.name for m in found)}",
           paths=records if settings.save_paths else None)
    return summary


def network_maps(cfg: DictConfig, run_dir: Path, policy, spec: EnvSpec, grid: MapConfig,
                 settings: EvalConfig) -> dict:
    """A network policy's maps (beside the index policy of ``oracle=``: docs/model.md section
    11.9): the rule table, network_rules.csv and the figure; the policy evaluated on the
    common-noise paths of the network."""
    if spec.network.agents < 2:
        raise ValueError(
            f"policy {policy!r} acts on a network of agents; its maps need one: allowed: "
            "env=network env.agents >= 2"
        )
    evaluator = NetworkEvaluator(spec, paths=settings.paths, seed=settings.seed,
                                 starts=list(settings.starts), filters=policy.filters,
                                 progress=settings.progress)
    evaluator.check_policy(policy)
    policies = [policy]
    if cfg.get("oracle"):
        from oversight_rl.dgm.index import index  # the DGM stack only if needed

        beside = index(cfg.oracle)
        beside.check_network(spec.network, spec.params)
        policies.append(beside)
    announce(run_dir, f"maps {policy!r}")
    began = time.perf_counter()
    found = [network_map(p, spec, grid) for p in policies]
    run_dir.mkdir(parents=True, exist_ok=True)
    rows = [r for m in found for r in m.rule_rows()]
    write_csv(run_dir / "network_rules.csv", rows)
    plot_network_maps(found, run_dir / "figures" / "network_maps.png")
    rules = network_rule_table(rows)
    log.info("network take-over and hand-back rules (nu > %.3f):\n%s", grid.threshold, rules)
    records = evaluator.run(policy)
    summary = evaluator.summarise(records)
    table = format_network_table({f"{policy!r} / {s}": v for s, v in summary.items()})
    finish(run_dir, summary, settings.max_invalid_fraction, f"{rules}\n\n{table}",
           seed=settings.seed, method=found[0].name,
           configuration=configuration_label(spec.params),
           wall_time_s=time.perf_counter() - began,
           title=f"Network delegation maps: {' beside '.join(m.name for m in found)}",
           paths=records if settings.save_paths else None)
    return summary


def network_rule_table(rows: list[dict]) -> str:
    """The rules as markdown: per policy, time and busy flag, the take-over and hand-back
    thresholds for each neighbours' load (``-`` where no load of the grid reaches them)."""
    loads = sorted({r["neighbour_load"] for r in rows})
    lines = ["| policy | t | supervisor busy elsewhere | rule | "
             + " | ".join(f"k'={k}" for k in loads) + " |",
             "| --- | --- | --- | --- |" + " --- |" * len(loads)]
    keys = dict.fromkeys((r["policy"], r["t"], r["busy_elsewhere"]) for r in rows)
    for name, t, busy in keys:
        mine = {r["neighbour_load"]: r for r in rows
                if (r["policy"], r["t"], r["busy_elsewhere"]) == (name, t, busy)}
        for rule, label in (("take_back_at", "take over at own k >="),
                            ("hand_back_at", "hand back at own k <=")):
            cells = [str(mine[k][rule]) if mine[k][rule] != NONE else "-" for k in loads]
            lines.append(f"| {name} | {t:g} | {'yes' if busy else 'no'} | {label} | "
                         + " | ".join(cells) + " |")
    return "\n".join(lines)


main = hydra_command("maps", maps)


if __name__ == "__main__":
    main()
