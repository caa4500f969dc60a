"""The development curves of the default Hawkes-PPO run on two CPUs, beside five training seeds.

    python outputs/reports/cross_cpu/plot_dev_curves.py    # from the repository root

Reads the committed runs' development CSVs and writes ``figures/dev_curves.png`` here.
"""

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

reports = Path(__file__).resolve().parent.parent
here = Path(__file__).resolve().parent


def curve(path: Path) -> tuple[list[float], list[float]]:
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return [int(r["step"]) / 1e6 for r in rows], [float(r["objective"]) for r in rows]


fig, ax = plt.subplots(figsize=(7, 4.2))
for i, path in enumerate(sorted((reports / "seeds" / "runs").glob("*/dev_eval.csv"))):
    ax.plot(*curve(path), color="0.75", lw=1,
            label="seeds 10-14 (AMD EPYC, AVX2)" if i == 0 else None)
ax.plot(*curve(reports / "hawkes_ppo" / "metrics" / "eval.csv"), color="C0", lw=2,
        label="seed 0, AMD EPYC (AVX2): the committed report")
ax.plot(*curve(here / "xeon_main_job" / "metrics" / "eval.csv"), color="C3", lw=2, ls="--",
        label="seed 0, Intel Xeon (AVX-512): the same command")
ax.set_xlabel("transitions (millions)")
ax.set_ylabel("development value (mean objective)")
ax.set_title("Hawkes-PPO on two CPUs: same seed, same code, different last bits")
ax.legend(loc="lower right", fontsize=8)
ax.grid(alpha=0.3)
(here / "figures").mkdir(exist_ok=True)
fig.tight_layout()
fig.savefig(here / "figures" / "dev_curves.png", dpi=120)
