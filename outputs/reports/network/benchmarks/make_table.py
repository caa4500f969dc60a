"""table.csv, table.md and figure.png of the network benchmarks from the run folders of run.sh,
with the Lagrangian bound estimate at c = 0 (oversight_rl.dgm.bound); dev.md, the index
policy's development sweep (dev.sh) and each configuration's best setting; contrasts.csv, the
paired differences of the best index policy against the other benchmarks on the common-noise
paths (every run's paths.csv, oversight_rl.evaluation.paths.paired_runs).

    .venv/bin/python outputs/reports/network/benchmarks/make_table.py   # from the repository root
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from oversight_rl.dgm.bound import lagrangian_bound
from oversight_rl.evaluation.paths import paired_runs, read_paths
from oversight_rl.physics.network import Network
from oversight_rl.physics.params import ModelParams

HERE = Path(__file__).resolve().parent
ORACLES = ["outputs/reports/oracle", "outputs/reports/maps/oracles/human_cost_1.25",
           "outputs/reports/network/oracles/human_cost_1.5"]
HETEROGENEOUS = {"N4_m1_c0_het": [["outputs/reports/oracle"] * 3
                                  + ["outputs/reports/maps/oracles/excitation_1.5"]]}
RUN_OF_DEV = {"index_oracle_threshold0": "index_oracle",  # dev setting -> evaluation run
              "index_lambda0.8125_threshold0": "index_lambda0.8125",
              "index_lambda1.625_threshold0": "index_lambda1.625"}
CONTRAST_COLUMNS = ["config", "agents", "supervisors", "coupling", "contrast", "start", "mean",
                    "ci_low", "ci_high"]
START_NAMES = {"ai_start": "all_ai", "human_start": "supervised"}
COLUMNS = ["config", "agents", "supervisors", "coupling", "policy", "start", "objective_mean",
           "ci_low", "ci_high", "per_agent_mean"]


def main() -> None:
    rows, md, walls, networks = [], [], [], {}
    for run in sorted((HERE / "runs").glob("*/*/summary.json")):
        summary = json.loads(run.read_text())
        info = json.loads((run.parent / "run_info.json").read_text())
        net = info["network"]
        config, policy = run.parent.parent.name, summary["method"]
        networks[config] = Network(**net)
        walls.append((config, run.parent.name, policy, info["wall_time_s"]))
        for start, name in START_NAMES.items():
            if start not in summary:
                continue
            s = summary[start]
            obj, per = s["network"]["objective"], s["network"]["per_agent_objective"]
            rows.append({"config": config, "agents": net["agents"],
                         "supervisors": net["supervisors"], "coupling": net["coupling"],
                         "policy": policy, "start": name, "objective_mean": obj["mean"],
                         "ci_low": obj["ci_low"], "ci_high": obj["ci_high"],
                         "per_agent_mean": per["mean"]})
            human = ", ".join(f"{a['human_time_pct']['mean']:.1f}" for a in s["agents"].values())
            md.append(f"| {config} | {policy} | {name} | {obj['mean']:.3f} "
                      f"[{obj['ci_low']:.3f}, {obj['ci_high']:.3f}] | {per['mean']:.3f} | "
                      f"{s['network']['supervisor_utilisation_pct']['mean']:.1f} | "
                      f"{s['network']['refused']['mean']:.3f} | {human} |")
    configs = {(r["config"], r["agents"], r["supervisors"], r["coupling"]) for r in rows}
    for config, agents, supervisors, coupling in sorted(configs):
        if networks[config].coupled:
            continue  # the bound of uncoupled agents
        oracles = HETEROGENEOUS.get(config, ORACLES)
        bound = lagrangian_bound(oracles, networks[config], ModelParams())
        for start, name in START_NAMES.items():
            b = bound[start]
            mc = next(p for p in b["prices"] if p["lambda"] == b["lambda"])
            for policy, mean, low, high in (
                    (f"lagrangian_bound_dgm(lambda={b['lambda']:g})", b["estimate"], "", ""),
                    (f"lagrangian_bound_mc(lambda={b['lambda']:g})", mc["monte_carlo"],
                     mc["mc_ci_low"], mc["mc_ci_high"])):
                rows.append({"config": config, "agents": agents, "supervisors": supervisors,
                             "coupling": coupling, "policy": policy, "start": name,
                             "objective_mean": mean, "ci_low": low, "ci_high": high,
                             "per_agent_mean": mean / agents})
                interval = "" if low == "" else f" [{low:.3f}, {high:.3f}]"
                md.append(f"| {config} | {policy} | {name} | {mean:.3f}{interval} | "
                          f"{mean / agents:.3f} | | | |")
    with open(HERE / "table.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    head = [("| config | policy | start | objective (total) [90%] | per agent | supervisor "
             "utilisation % | refused take-overs | Human time % per agent |"),
            "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    timing = ["", "| config | run | method | wall time s |", "| --- | --- | --- | --- |",
              *(f"| {c} | {r} | {m} | {w:.1f} |" for c, r, m, w in walls)]
    best = development()
    contrasts = paired_contrasts(best, networks)
    with open(HERE / "contrasts.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CONTRAST_COLUMNS)
        writer.writeheader()
        writer.writerows(contrasts)
    paired = ["", "| config | contrast | start | mean [90%] (paired, network total) |",
              "| --- | --- | --- | --- |",
              *(f"| {c['config']} | {c['contrast']} | {START_NAMES[c['start']]} | "
                f"{c['mean']:.3f} [{c['ci_low']:.3f}, {c['ci_high']:.3f}] |" for c in contrasts)]
    (HERE / "table.md").write_text("\n".join(head + md + timing + paired) + "\n")
    figure(rows)
    print(f"wrote {HERE / 'table.csv'} ({len(rows)} rows), table.md, figure.png, dev.md, "
          f"contrasts.csv ({len(contrasts)} rows)")


def paired_contrasts(best: dict[str, str], networks: dict[str, Network]) -> list[dict]:
    """The best index run of each configuration (its development choice; the heterogeneous
    network's one index run) minus every other run of the configuration, per start both ran,
    paired path by path."""
    rows = []
    for config, net in sorted(networks.items()):
        folder = HERE / "runs" / config
        runs = {run.parent.name: run.parent for run in folder.glob("*/paths.csv")}
        chosen = RUN_OF_DEV.get(best.get(config, ""), "index_own_oracles")
        if chosen not in runs:
            raise ValueError(f"{config}: the development choice {best.get(config)} has no "
                             "evaluation run (run.sh evaluates threshold 0 only)")
        for name, other in sorted(runs.items()):
            if name == chosen:
                continue
            both = read_paths(runs[chosen]).keys() & read_paths(other).keys()
            for start in [s for s in START_NAMES if s in both]:  # pure AI: the all-AI start
                c = paired_runs(runs[chosen], other, start)
                rows.append({"config": config, "agents": net.agents,
                             "supervisors": net.supervisors, "coupling": net.coupling,
                             "contrast": f"{chosen} - {name}", "start": start,
                             "mean": c["mean"], "ci_low": c["ci_low"], "ci_high": c["ci_high"]})
    return rows


def development() -> dict[str, str]:
    """dev.md: the index sweep of dev.sh (256 development paths per start, seed 1) and each
    configuration's best setting by the mean of the two starts' objectives; returns
    ``{config: the best setting's run name}``."""
    best, lines = {}, ["| config | policy | all_ai | supervised | mean of the starts |",
                       "| --- | --- | --- | --- | --- |"]
    for run in sorted((HERE / "dev").glob("*/*/summary.json")):
        summary = json.loads(run.read_text())
        config = run.parent.parent.name
        cells = [summary[s]["network"]["objective"] for s in START_NAMES]
        mean = sum(c["mean"] for c in cells) / len(cells)
        lines.append(f"| {config} | {summary['method']} | "
                     + " | ".join(f"{c['mean']:.3f} [{c['ci_low']:.3f}, {c['ci_high']:.3f}]"
                                  for c in cells) + f" | {mean:.3f} |")
        if config not in best or mean > best[config][1]:
            best[config] = (summary["method"], mean, run.parent.name)
    lines += ["", "Best by the mean of the starts:", "",
              *(f"* {config}: {method} ({mean:.3f})"
                for config, (method, mean, _) in best.items())]
    (HERE / "dev.md").write_text("\n".join(lines) + "\n")
    return {config: name for config, (_, _, name) in best.items()}


def figure(rows: list[dict]) -> None:
    configs = sorted({r["config"] for r in rows})
    fig, axes = plt.subplots(1, len(configs), figsize=(4.2 * len(configs), 4.2), squeeze=False)
    for ax, config in zip(axes[0], configs, strict=True):
        mine = [r for r in rows if r["config"] == config]
        labels = [f"{r['policy']}\n{r['start']}" for r in mine]
        means = [r["per_agent_mean"] for r in mine]
        n = mine[0]["agents"]
        errs = [[(r["objective_mean"] - r["ci_low"]) / n if r["ci_low"] != "" else 0
                 for r in mine],
                [(r["ci_high"] - r["objective_mean"]) / n if r["ci_high"] != "" else 0
                 for r in mine]]
        ax.errorbar(means, range(len(mine)), xerr=errs, fmt="o", color="tab:blue", capsize=3)
        ax.set_yticks(range(len(mine)), labels, fontsize=6)
        ax.grid(axis="x", alpha=0.3)
        ax.set_title(config, fontsize=9)
        ax.set_xlabel("objective per agent (90% interval)", fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "figure.png", dpi=120)


if __name__ == "__main__":
    main()
