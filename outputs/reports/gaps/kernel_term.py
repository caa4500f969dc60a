"""The kernel term of issue 35's decomposition: every committed policy (the 11 rows) in the
simulator's world (the 20-term mixture) and in the exact power-law world
(``env.params.kernel=power_law``), on the same common-noise paths, and the paired difference
power law - mixture per method and start.

    .venv/bin/python outputs/reports/gaps/kernel_term.py [--paths 4096]   # from the repo root

Writes kernel.csv (columns method, start, term, mean, ci_low, ci_high; term one of kernel,
value_mixture, value_power_law), kernel.md and kernel.png beside this file.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import torch

from oversight_rl.dgm.checkpoint import load_policy as load_solved_policy
from oversight_rl.envs.factory import EnvSpec
from oversight_rl.evaluation.baselines import PureAIPolicy
from oversight_rl.evaluation.evaluator import Evaluator, paired_contrast
from oversight_rl.evaluation.stats import mean_interval
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.threads import use_threads
from oversight_rl.training.checkpoint import load_policy

HERE = Path(__file__).resolve().parent
REPORTS = HERE.parent
LEARNERS = ["hawkes_ppo", "ppo", "hawkes_sac", "sac", "hawkes_ddpg", "ddpg", "hawkes_ct_ddpg",
            "ct_ddpg"]


def policies():
    """(label, policy) of the committed rows, in the comparison table's order."""
    yield "Oracle", load_solved_policy(REPORTS / "oracle")
    yield "Pure AI", PureAIPolicy()
    yield "Pure Human", load_solved_policy(REPORTS / "pure_human")
    for name in LEARNERS:
        policy = load_policy(REPORTS / name / "best.pt")
        yield policy.label, policy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paths", type=int, default=4096, help="paths per start")
    args = parser.parse_args()
    use_threads(1, None)
    worlds = {"mixture": ModelParams(), "power_law": ModelParams(kernel="power_law")}
    lines = ["| method | start | mixture | power law | power law - mixture (paired) | s |",
             "| --- | --- | --- | --- | --- | --- |"]
    rows = []
    for label, policy in policies():
        start_time = time.perf_counter()
        records = {}
        for world, params in worlds.items():
            evaluator = Evaluator(EnvSpec(params), paths=args.paths, seed=2024,
                                  filters=policy.filters, progress=False)
            records[world] = evaluator.run(policy)
        wall = time.perf_counter() - start_time
        kernel = paired_contrast(records["power_law"], records["mixture"])
        for start in sorted(kernel):
            values = {}
            for world in worlds:
                r = records[world][start]
                values[world] = mean_interval(r["objective"][~r["invalid"]])
            for term, v in (("value_mixture", values["mixture"]),
                            ("value_power_law", values["power_law"]), ("kernel", kernel[start])):
                rows.append({"method": label, "start": start, "term": term, "mean": v["mean"],
                             "ci_low": v["ci_low"], "ci_high": v["ci_high"]})
            cell = [f"{v['mean']:.3f} [{v['ci_low']:.3f}, {v['ci_high']:.3f}]"
                    for v in (values["mixture"], values["power_law"])]
            k = kernel[start]
            lines.append(f"| {label} | {start} | {cell[0]} | {cell[1]} | {k['mean']:+.4f} "
                         f"[{k['ci_low']:+.4f}, {k['ci_high']:+.4f}] | {wall:.0f} |")
        print(lines[-1], flush=True)
    with open(HERE / "kernel.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["method", "start", "term", "mean", "ci_low",
                                               "ci_high"])
        writer.writeheader()
        writer.writerows(rows)
    header = (f"{args.paths:,} common-noise paths per start (eval.seed 2024), float32, eager, "
              f"threads=1, torch {torch.__version__}")
    (HERE / "kernel.md").write_text("\n".join([header, "", *lines]) + "\n")
    figure(rows)


def figure(rows: list[dict]) -> None:
    kernel = [r for r in rows if r["term"] == "kernel"]
    fig, ax = plt.subplots(figsize=(7, 0.32 * len(kernel) + 1.2))
    labels = [f"{r['method']} / {r['start']}" for r in kernel]
    means = [r["mean"] for r in kernel]
    errs = [[r["mean"] - r["ci_low"] for r in kernel], [r["ci_high"] - r["mean"] for r in kernel]]
    ax.errorbar(means, range(len(kernel)), xerr=errs, fmt="o", capsize=3)
    ax.axvline(0.0, color="grey", lw=0.8)
    ax.set_yticks(range(len(kernel)), labels, fontsize=7)
    ax.set_xlabel("kernel term: objective in the power-law world - in the mixture world "
                  "(paired, 90%)", fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "kernel.png", dpi=120)


if __name__ == "__main__":
    main()
