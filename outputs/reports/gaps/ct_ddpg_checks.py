"""The learner checks of CT-DDPG and its anchored variant over their paper-budget trainings:
what the value network believes against what the collecting policy earns, the mean replayed
advantage, and the Human's controls and the switching intensity over training.

    .venv/bin/python outputs/reports/gaps/ct_ddpg_checks.py   # from the repository root

Reads the committed runs' metrics/train.csv (../hawkes_ct_ddpg, ../ct_ddpg,
../hawkes_ct_ddpg_anchored, ../ct_ddpg_anchored; every logged point averages one whole episode
of the 1,024 collecting paths) and writes ct_ddpg_checks.md and ct_ddpg_checks.png beside this
file: per run, the critic's mean V of the visited decisions minus their Monte Carlo
return-to-go (training units r / 50) at the end and averaged over the last quarter of
training, the mean replayed advantage A, and the Human's action, effort and the switching
intensity at the end.
"""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

HERE = Path(__file__).resolve().parent
RUNS = {"Hawkes-CT-DDPG": "hawkes_ct_ddpg", "CT-DDPG": "ct_ddpg",
        "Hawkes-CT-DDPG-anchored": "hawkes_ct_ddpg_anchored",
        "CT-DDPG-anchored": "ct_ddpg_anchored"}
PANELS = (("optimism", "critic V - Monte Carlo return-to-go (r / 50, per decision)"),
          ("advantage", "mean replayed advantage A (r / 50 per time unit)"),
          ("human_action_mean", "Human action a"), ("human_effort_mean", "Human effort e"),
          ("switch_rate_mean", "switching intensity nu"))


def read(folder: str) -> list[dict[str, float]]:
    with open(HERE.parent / folder / "metrics" / "train.csv") as f:
        rows = [{k: float(v) for k, v in r.items() if v != ""} for r in csv.DictReader(f)]
    for r in rows:
        r["optimism"] = r["value_mean"] - r["return_to_go_mean"]
    return rows


def main() -> None:
    runs = {label: read(folder) for label, folder in RUNS.items()}
    lines = [("| run | V - MC at the end | V - MC, last quarter | mean A at the end | a, e at "
             "the end (Human) | nu at the end |"), "| --- | --- | --- | --- | --- | --- |"]
    for label, rows in runs.items():
        last = rows[-1]
        quarter = rows[len(rows) * 3 // 4:]
        late = sum(r["optimism"] for r in quarter) / len(quarter)
        lines.append(f"| {label} | {last['optimism']:+.3f} | {late:+.3f} | "
                     f"{last['advantage']:+.4f} | {last['human_action_mean']:.2f}, "
                     f"{last['human_effort_mean']:.2f} | {last['switch_rate_mean']:.2f} |")
    (HERE / "ct_ddpg_checks.md").write_text("\n".join(lines) + "\n")
    fig, axes = plt.subplots(1, len(PANELS), figsize=(4.2 * len(PANELS), 3.6))
    for ax, (key, title) in zip(axes, PANELS, strict=True):
        for label, rows in runs.items():
            ax.plot([r["step"] / 1e6 for r in rows], [r[key] for r in rows], label=label,
                    ls="-" if "anchored" in label else "--")
        ax.set(title=title, xlabel="transitions (millions)")
        ax.title.set_fontsize(8)
        ax.grid(alpha=0.3)
    axes[0].axhline(0.0, color="black", lw=0.8)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(HERE / "ct_ddpg_checks.png", dpi=120)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
