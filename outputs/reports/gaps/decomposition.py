"""The error decomposition of issue 35 with what is measured so far: the kernel term of every row
(kernel.csv, kernel_term.py), the information term (the full-information Hawkes-PPO against
Hawkes-PPO), the learning term of every observable method (the rest of its gap to the oracle)
and the rows of the simple rule and the full-information learner.

    .venv/bin/python outputs/reports/gaps/decomposition.py   # from the repository root

On the same 4,096 common-noise paths per start (eval.seed 2024, the mixture world, float32,
eager, threads=1), path by path (docs/model.md section 8):

    gap_m       = J(oracle) - J(m)                          the method's shortfall
    information = J(full-information Hawkes-PPO) - J(Hawkes-PPO)
    learning_m  = gap_m - information                       (per path, then its interval)

and for the full-information learner, which sees what the oracle sees, learning = its gap.

The rows that kernel.csv lacks (the rule, the full-information learner, the anchored CT-DDPG
variants) are also evaluated in the exact power-law world for their kernel term. Writes
decomposition.csv (columns method, start, term, mean, ci_low, ci_high; term one of kernel,
information, learning, value_mixture, value_power_law), decomposition.md and decomposition.png
beside this file.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from oversight_rl.dgm.checkpoint import load_policy as load_solved_policy
from oversight_rl.envs.factory import EnvSpec
from oversight_rl.evaluation.evaluator import Evaluator, paired_contrast
from oversight_rl.evaluation.rule import RulePolicy
from oversight_rl.evaluation.stats import mean_interval
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.threads import use_threads
from oversight_rl.training.checkpoint import load_policy

HERE = Path(__file__).resolve().parent
REPORTS = HERE.parent
LEARNERS = ["hawkes_ppo", "ppo", "hawkes_sac", "sac", "hawkes_ddpg", "ddpg", "hawkes_ct_ddpg",
            "ct_ddpg", "hawkes_ct_ddpg_anchored", "ct_ddpg_anchored"]
SEED = 2024
COLUMNS = ["method", "start", "term", "mean", "ci_low", "ci_high"]


def records_of(policy, paths: int, observation: str = "public", kernel: str = "mixture") -> dict:
    spec = EnvSpec(ModelParams(kernel=kernel), observation=observation)
    return Evaluator(spec, paths=paths, seed=SEED, filters=policy.filters,
                     progress=False).run(policy)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paths", type=int, default=4096, help="paths per start")
    parser.add_argument("--full", type=Path, default=REPORTS / "hawkes_ppo_full",
                        help="the full-information learner's run folder")
    args = parser.parse_args()
    use_threads(1, None)
    began = time.perf_counter()
    rule = RulePolicy(**json.loads((HERE / "rule" / "best.json").read_text())["best"])
    checkpoint = args.full / "best.pt" if (args.full / "best.pt").is_file() else args.full
    full = load_policy(checkpoint, name="Hawkes-PPO (full observation)")
    methods = {"Oracle": (load_solved_policy(REPORTS / "oracle"), "public")}
    for name in LEARNERS:
        policy = load_policy(REPORTS / name / "best.pt")
        methods[policy.label] = (policy, "public")
    methods["Rule"] = (rule, "public")
    methods[full.label] = (full, "full")
    records, walls = {}, {}
    for label, (policy, observation) in methods.items():
        t0 = time.perf_counter()
        records[label] = records_of(policy, args.paths, observation)
        walls[label] = time.perf_counter() - t0
        print(f"{label}: {walls[label]:.0f} s", flush=True)
    kernel_rows = list(csv.DictReader((HERE / "kernel.csv").open()))
    rows = [{k: (float(v) if k in COLUMNS[3:] else v) for k, v in r.items()} for r in kernel_rows
            if r["method"] in methods]
    in_kernel_csv = {row["method"] for row in kernel_rows}
    for label in [m for m in methods if m not in in_kernel_csv]:  # the rows kernel.csv lacks
        policy, observation = methods[label]
        exact = records_of(policy, args.paths, observation, "power_law")
        kernel = paired_contrast(exact, records[label])
        for start in sorted(kernel):
            r = exact[start]
            rows += [_row(label, start, "value_power_law",
                          mean_interval(r["objective"][~r["invalid"]])),
                     _row(label, start, "kernel", kernel[start])]
    oracle, hppo, seen = records["Oracle"], records["Hawkes-PPO"], records[full.label]
    information = paired_contrast(seen, hppo)
    for label, mine in records.items():
        for start in sorted(mine):
            r = mine[start]
            if label not in in_kernel_csv:
                rows.append(_row(label, start, "value_mixture",
                                 mean_interval(r["objective"][~r["invalid"]])))
            if label == "Oracle":
                continue
            gap = oracle[start]["objective"] - r["objective"]
            valid = ~(oracle[start]["invalid"] | r["invalid"])
            if label != full.label:  # it sees what the oracle sees: no information term
                rows.append(_row(label, start, "information", information[start]))
                gap = gap - (seen[start]["objective"] - hppo[start]["objective"])
                valid &= ~(hppo[start]["invalid"] | seen[start]["invalid"])
            rows.append(_row(label, start, "learning", mean_interval(gap[valid])))
    with (HERE / "decomposition.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    pairs = [("Rule", "Oracle"), ("Rule", "Hawkes-PPO"), ("Rule", "Hawkes-SAC"),
             (full.label, "Oracle"), (full.label, "Hawkes-PPO"),
             ("Hawkes-CT-DDPG-anchored", "Hawkes-CT-DDPG"), ("CT-DDPG-anchored", "CT-DDPG")]
    contrasts = [(f"{x} - {y}", paired_contrast(records[x], records[y])) for x, y in pairs]
    table(rows, walls, time.perf_counter() - began, contrasts)
    figure(rows)
    print(f"wrote decomposition.csv ({len(rows)} rows), decomposition.md, decomposition.png "
          f"({time.perf_counter() - began:.0f} s)")


def _row(method: str, start: str, term: str, stat: dict) -> dict:
    return {"method": method, "start": start, "term": term, "mean": stat["mean"],
            "ci_low": stat["ci_low"], "ci_high": stat["ci_high"]}


def _cell(rows: list[dict], method: str, start: str, term: str) -> str:
    hit = [r for r in rows if (r["method"], r["start"], r["term"]) == (method, start, term)]
    if not hit:
        return ""
    r = hit[0]
    return f"{r['mean']:+.3f} [{r['ci_low']:+.3f}, {r['ci_high']:+.3f}]"


def table(rows: list[dict], walls: dict[str, float], total: float,
          contrasts: list[tuple[str, dict]]) -> None:
    terms = ["value_mixture", "value_power_law", "kernel", "information", "learning"]
    lines = ["| method | start | " + " | ".join(terms) + " |",
             "| --- | --- | " + " | ".join("---" for _ in terms) + " |"]
    for method in dict.fromkeys(r["method"] for r in rows):
        for start in ("ai_start", "human_start"):
            cells = [_cell(rows, method, start, t) for t in terms]
            if any(cells):
                lines.append(f"| {method} | {start} | " + " | ".join(cells) + " |")
    lines += ["", "| paired contrast | AI start [90%] | Human start [90%] |", "| --- | --- | --- |",
              *(f"| {name} | " + " | ".join(
                  f"{c[s]['mean']:+.3f} [{c[s]['ci_low']:+.3f}, {c[s]['ci_high']:+.3f}]"
                  for s in ("ai_start", "human_start")) + " |" for name, c in contrasts)]
    lines += ["", "| method | evaluation wall s (mixture world, both starts) |", "| --- | --- |",
              *(f"| {m} | {w:.0f} |" for m, w in walls.items()),
              "", f"Total wall time {total:.0f} s."]
    (HERE / "decomposition.md").write_text("\n".join(lines) + "\n")


def figure(rows: list[dict]) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(12, 5), sharey=True)
    methods = [m for m in dict.fromkeys(r["method"] for r in rows) if m != "Oracle"]
    colours = {"kernel": "tab:grey", "information": "tab:blue", "learning": "tab:orange"}
    for ax, start in zip(axes, ("ai_start", "human_start"), strict=True):
        for i, method in enumerate(methods):
            left = 0.0
            for term, colour in colours.items():
                hit = [r for r in rows if (r["method"], r["start"], r["term"])
                       == (method, start, term)]
                if hit:
                    width = hit[0]["mean"] if term != "kernel" else -hit[0]["mean"]
                    ax.barh(i, width, left=left, color=colour,
                            label=term if i == 0 else None)
                    left += width
        ax.set_yticks(range(len(methods)), methods, fontsize=8)
        ax.axvline(0.0, color="black", lw=0.8)
        ax.set_xlabel("objective units below the oracle (mixture world); kernel: mixture - "
                      "power law", fontsize=8)
        ax.set_title(start.replace("_", " "))
        ax.grid(axis="x", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "decomposition.png", dpi=120)


if __name__ == "__main__":
    main()
