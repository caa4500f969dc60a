"""The simple rule's settings chosen on development paths (oversight_rl.evaluation.rule), in
two stages on the same 1,024 development paths per start (seed 1, not the evaluation seed
2024), each setting ranked by the mean of the two starts' objectives:

1. the full grid take_back_at x window x hand_back_after x action x effort (3^5 = 243
   settings, the switching rate at nu_max = 4, the oracle's);
2. a finer grid around the first stage's best where it lay on the grid's edge (hand_back_after
   and action): window x hand_back_after x action, take_back_at and effort kept.

    .venv/bin/python outputs/reports/gaps/rule/sweep.py   # dev.csv, best.json (about 9 min)
"""

from __future__ import annotations

import itertools
import json
import time
from pathlib import Path

import torch

from oversight_rl.common.files import write_csv
from oversight_rl.envs.factory import EnvSpec
from oversight_rl.evaluation.evaluator import Evaluator
from oversight_rl.evaluation.rule import RulePolicy

HERE = Path(__file__).resolve().parent
GRID = {"take_back_at": [1, 2, 3], "window": [0.5, 1.0, 2.0], "hand_back_after": [0.5, 1.0, 2.0],
        "action": [0.5, 0.75, 1.0], "effort": [0.5, 0.75, 1.0]}
PATHS, SEED = 1024, 1
REFINE = {"window": [0.75, 1.0, 1.5], "hand_back_after": [1.5, 2.0, 3.0, 4.0],
          "action": [0.25, 0.4, 0.5, 0.6]}


def grid(axes: dict[str, list]) -> list[dict]:
    """Every combination of the axes' values."""
    return [dict(zip(axes, values, strict=True)) for values in itertools.product(*axes.values())]


def main() -> None:
    torch.set_num_threads(1)
    evaluator = Evaluator(EnvSpec(), paths=PATHS, seed=SEED, progress=False)
    began = time.perf_counter()
    first = sweep(evaluator, grid(GRID), 1, began)
    best = max(first, key=lambda r: r["mean_of_starts"])
    fixed = {k: best[k] for k in GRID if k not in REFINE}
    second = sweep(evaluator, [{**fixed, **s} for s in grid(REFINE)], 2, began)
    rows = sorted(first + second, key=lambda r: -r["mean_of_starts"])
    write_csv(HERE / "dev.csv", rows)
    chosen = {k: rows[0][k] for k in GRID}
    (HERE / "best.json").write_text(json.dumps(
        {"best": chosen, "dev_paths": PATHS, "dev_seed": SEED, "settings": len(rows),
         "stage1_best": {k: best[k] for k in GRID}, "wall_s": time.perf_counter() - began,
         "top5": rows[:5]}, indent=2) + "\n")
    print("best", chosen, rows[0]["mean_of_starts"])


def sweep(evaluator: Evaluator, settings: list[dict], stage: int, began: float) -> list[dict]:
    """Every setting's development objectives (rows of dev.csv)."""
    rows = []
    for i, setting in enumerate(settings):
        summary = evaluator.summarise(evaluator.run(RulePolicy(**setting)))
        ai, human = (summary[s]["objective"] for s in ("ai_start", "human_start"))
        rows.append({"stage": stage, **setting, "ai_start": ai["mean"], "ai_se": ai["se"],
                     "human_start": human["mean"], "human_se": human["se"],
                     "mean_of_starts": (ai["mean"] + human["mean"]) / 2,
                     "human_time_pct_ai_start": summary["ai_start"]["human_time_pct"]["mean"]})
        print(f"stage {stage} {i + 1}/{len(settings)} {setting} "
              f"{rows[-1]['mean_of_starts']:.3f} ({time.perf_counter() - began:.0f} s)",
              flush=True)
    return rows


if __name__ == "__main__":
    main()
