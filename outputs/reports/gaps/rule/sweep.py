"""The simple rule's settings chosen on development paths (oversight_rl.evaluation.rule): the
full grid take_back_at x window x hand_back_after x action x effort (3^5 = 243 settings, the
switching rate at nu_max = 4, the oracle's), each on the same 1,024 development paths per start
(seed 1, not the evaluation seed 2024), ranked by the mean of the two starts' objectives.

    .venv/bin/python outputs/reports/gaps/rule/sweep.py   # dev.csv, best.json (about 7 min)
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


def main() -> None:
    torch.set_num_threads(1)
    evaluator = Evaluator(EnvSpec(), paths=PATHS, seed=SEED, progress=False)
    rows, began = [], time.perf_counter()
    settings = [dict(zip(GRID, values, strict=True))
                for values in itertools.product(*GRID.values())]
    for i, setting in enumerate(settings):
        summary = evaluator.summarise(evaluator.run(RulePolicy(**setting)))
        ai, human = (summary[s]["objective"] for s in ("ai_start", "human_start"))
        rows.append({**setting, "ai_start": ai["mean"], "ai_se": ai["se"],
                     "human_start": human["mean"], "human_se": human["se"],
                     "mean_of_starts": (ai["mean"] + human["mean"]) / 2,
                     "human_time_pct_ai_start": summary["ai_start"]["human_time_pct"]["mean"]})
        print(f"{i + 1}/{len(settings)} {setting} {rows[-1]['mean_of_starts']:.3f} "
              f"({time.perf_counter() - began:.0f} s)", flush=True)
    rows.sort(key=lambda r: -r["mean_of_starts"])
    write_csv(HERE / "dev.csv", rows)
    best = {k: rows[0][k] for k in GRID}
    (HERE / "best.json").write_text(json.dumps(
        {"best": best, "dev_paths": PATHS, "dev_seed": SEED, "settings": len(rows),
         "wall_s": time.perf_counter() - began, "top5": rows[:5]}, indent=2) + "\n")
    print("best", best, rows[0]["mean_of_starts"])


if __name__ == "__main__":
    main()
