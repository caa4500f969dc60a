"""The network learners' runs against the network benchmarks on the same common-noise paths:
table.md and contrasts.csv beside this file.

    .venv/bin/python outputs/reports/network/learners/compare.py RUN [RUN ...]   # repo root

Each RUN is a training run folder of a network learner made with ``eval.save_paths=true`` (its
final evaluation on 4,096 paths per start, eval.seed 2024, as the benchmarks'); its
configuration (``N``, ``m``, ``c``) is read from its config and matched to the benchmarks' run
folder ``../benchmarks/runs/N{N}_m{m}_c{c}`` (their paths.csv: ``run.sh`` writes them; they
are not committed). Per run: the learned policy's network objective, per agent, the
supervisors' utilisation, each agent's Human time and the refused take-overs, with 90%
intervals; the paired contrasts ``learned - <benchmark>`` (``paired_runs``) in contrasts.csv
(columns ``config, agents, supervisors, coupling, contrast, start, mean, ci_low, ci_high``).
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

from omegaconf import OmegaConf

from oversight_rl.evaluation.paths import paired_runs
from oversight_rl.evaluation.stats import format_cell

HERE = Path(__file__).resolve().parent
BENCHMARKS = HERE.parent / "benchmarks" / "runs"
AGAINST = ("index_lambda0.8125", "index_lambda1.625", "index_oracle", "index_own_oracles",
           "static_oracle", "static", "pure_ai")
COLUMNS = ["config", "agents", "supervisors", "coupling", "contrast", "start", "mean", "ci_low",
           "ci_high"]
STARTS = {"ai_start": "all AI", "human_start": "supervised"}


def config_of(run: Path) -> tuple[str, int, int, float]:
    hydra = run / ".hydra" / "config.yaml"  # a run folder; a committed report: config.yaml
    env = OmegaConf.load(hydra if hydra.is_file() else run / "config.yaml").env
    coupling = float(env.coupling)
    scales = OmegaConf.to_container(env.agent_scales)["excitation_scale"]
    het = "_het" if isinstance(scales, list) and any(float(x) != 1.0 for x in scales) else ""
    return (f"N{env.agents}_m{env.supervisors}_c{round(coupling, 4):g}{het}", int(env.agents),
            int(env.supervisors), coupling)


def main(runs: list[Path]) -> None:
    rows, lines = [], []
    for run in runs:
        config, agents, supervisors, coupling = config_of(run)
        summary = json.loads((run / "summary.json").read_text())
        label = summary.get("method", run.name)
        lines += [f"## {label}: {config} ({run})", "",
                  ("| start | network objective | per agent | utilisation % | refused | Human "
                   "time % per agent |"), "| --- | --- | --- | --- | --- | --- |"]
        for start, name in STARTS.items():
            s = summary[start]
            net = s["network"]
            human = ", ".join(f"{a['human_time_pct']['mean']:.1f}" for a in s["agents"].values())
            lines.append(f"| {name} | {format_cell(net['objective'])} | "
                         f"{format_cell(net['per_agent_objective'])} | "
                         f"{format_cell(net['supervisor_utilisation_pct'])} | "
                         f"{format_cell(net['refused'])} | {human} |")
        lines += ["", "| paired contrast | all AI [90%] | supervised [90%] |",
                  "| --- | --- | --- |"]
        for other in AGAINST:
            folder = BENCHMARKS / config / other
            if not (folder / "paths.csv").is_file():
                continue
            cells = []
            for start in STARTS:
                if start not in json.loads((folder / "summary.json").read_text()):
                    cells.append("n/a")  # pure AI has no supervised start
                    continue
                c = paired_runs(run, folder, start)
                rows.append({"config": config, "agents": agents, "supervisors": supervisors,
                             "coupling": coupling, "contrast": f"learned - {other}",
                             "start": start, "mean": c["mean"], "ci_low": c["ci_low"],
                             "ci_high": c["ci_high"]})
                cells.append(f"{c['mean']:+.3f} [{c['ci_low']:+.3f}, {c['ci_high']:+.3f}]")
            lines.append(f"| learned - {other} | " + " | ".join(cells) + " |")
        lines.append("")
    with (HERE / "contrasts.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    (HERE / "table.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main([Path(p) for p in sys.argv[1:]])
