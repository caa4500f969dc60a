"""Table and figures of the development sweeps that sweep.sh ran (development paths only).

    python outputs/reports/tuning/summarise.py /work/runs/tuning outputs/reports/tuning

Per job: the development value (the equal-weight mean of the two starts' objectives on the 1,024
development paths per start, eval.dev_seed = 1) at 0 transitions and after the 2,097,152 of the
sweep, its best over the sweep, and from metrics/train.csv (averages over the last logged
episode of the 1,024 collecting paths): the critic's mean value of the visited decisions
beside their Monte Carlo return-to-go (training units, r / 50), the Human share, the mean
switching intensity and the Human's mean action and effort. Writes table.md, table.csv,
dev_curves.png and q_vs_mc.png.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import matplotlib

from oversight_rl.runs.record import RunRecord

matplotlib.use("Agg")
import matplotlib.pyplot as plt

COLUMNS = ("human_share", "switch_rate_mean", "human_action_mean", "human_effort_mean")


def read(run: Path) -> dict:
    info = RunRecord.read(run, "summarise").fields
    with open(run / "metrics" / "train.csv") as f:
        rows = list(csv.DictReader(f))
    dev = info["dev_history"]
    last = rows[-1]
    return {
        "job": run.name,
        "status": info["status"],
        "transitions": info["transitions"],
        "dev_start": dev[0]["value"],
        "dev_end": dev[-1]["value"],
        "dev_best": max(h["value"] for h in dev),
        "best_at": max(dev, key=lambda h: h["value"])["transitions"],
        "ai_end": dev[-1]["ai_start"],
        "human_end": dev[-1]["human_start"],
        "value_mean": float(last["value_mean"]),
        "return_to_go_mean": float(last["return_to_go_mean"]),
        **{k: float(last[k]) for k in COLUMNS},
        "alpha": float(last["alpha"]) if last.get("alpha") else None,
        "dev": dev,
        "rows": rows,
    }


def main(sweep: Path, out: Path) -> None:
    runs = [read(p.parent) for p in sorted(sweep.glob("*/run_info.json"))]
    out.mkdir(parents=True, exist_ok=True)
    fields = [k for k in runs[0] if k not in ("dev", "rows")]
    with open(out / "table.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fields)
        writer.writeheader()
        writer.writerows({k: r[k] for k in fields} for r in runs)
    lines = [
        ("| job | dev at 0 | dev at 2.1 M | best (at) | AI / Human start at 2.1 M "
         "| critic value / MC return-to-go | Human share | nu | a, e (Human) |"),
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in runs:
        lines.append(
            f"| {r['job']} | {r['dev_start']:.3f} | {r['dev_end']:.3f} | {r['dev_best']:.3f} "
            f"({r['best_at']:,}) | {r['ai_end']:.3f} / {r['human_end']:.3f} "
            f"| {r['value_mean']:+.3f} / {r['return_to_go_mean']:+.3f} "
            f"| {r['human_share']:.2f} | {r['switch_rate_mean']:.2f} "
            f"| {r['human_action_mean']:.2f}, {r['human_effort_mean']:.2f} |"
        )
    (out / "table.md").write_text("\n".join(lines) + "\n")

    groups = sorted({r["job"].split("_")[0] for r in runs})
    fig, axes = plt.subplots(1, len(groups), figsize=(5 * len(groups), 4), squeeze=False)
    for ax, group in zip(axes[0], groups):
        for r in runs:
            if r["job"].split("_")[0] == group:
                ax.plot([h["transitions"] / 1e6 for h in r["dev"]],
                        [h["value"] for h in r["dev"]], marker="o", ms=3, label=r["job"])
        ax.set(title=f"{group}: development value", xlabel="transitions (millions)",
               ylabel="objective (mean of the two starts)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "dev_curves.png", dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(1, len(groups), figsize=(5 * len(groups), 4), squeeze=False)
    for ax, group in zip(axes[0], groups):
        for i, r in enumerate(x for x in runs if x["job"].split("_")[0] == group):
            steps = [int(row["step"]) / 1e6 for row in r["rows"]]
            colour = f"C{i}"
            ax.plot(steps, [float(row["value_mean"]) for row in r["rows"]], color=colour,
                    label=f"{r['job']} critic")
            ax.plot(steps, [float(row["return_to_go_mean"]) for row in r["rows"]],
                    color=colour, ls="--", label=f"{r['job']} MC")
        ax.set(title=f"{group}: critic value vs Monte Carlo return-to-go",
               xlabel="transitions (millions)", ylabel="per-decision mean, units of r / 50")
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "q_vs_mc.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
