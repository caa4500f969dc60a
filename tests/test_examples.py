"""The examples/ scripts run end to end in their smoke modes."""

from __future__ import annotations

import math
import runpy
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_cleanrl_ppo_trains_and_reports_through_the_evaluator(capsys):
    script = runpy.run_path(str(EXAMPLES / "cleanrl_ppo.py"))
    report = script["main"](["--smoke"])
    assert report["transitions"] == 2 * 64 * 32
    assert set(report["cleanrl_ppo"]) == {"ai_start", "human_start"}
    assert set(report["pure_ai"]) == {"ai_start"}
    for start in report["cleanrl_ppo"].values():
        assert math.isfinite(start["mean"]) and start["ci_low"] < start["mean"] < start["ci_high"]
    assert "objective on 64 common-noise paths per start" in capsys.readouterr().out
