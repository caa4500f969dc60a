"""The examples/ scripts run end to end in their smoke modes."""

from __future__ import annotations

import math
import runpy
from pathlib import Path

import pytest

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


def _cleanrl():
    return runpy.run_path(str(EXAMPLES / "cleanrl_ppo.py"))


def test_cleanrl_smoke_keeps_the_flags_given_and_fills_the_others():
    args = _cleanrl()["parse_args"](["--smoke", "--eval-paths", "16", "--num-envs", "32"])
    assert (args.eval_paths, args.num_envs, args.horizon) == (16, 32, 0.5)
    assert _cleanrl()["parse_args"]([]).num_envs == 1024


@pytest.mark.parametrize("flags, named", [
    (["--smoke", "--num-envs", "0"], "--num-envs=0"),
    (["--minibatch-size", "0"], "--minibatch-size=0"),
    (["--smoke", "--minibatch-size", "4097"], "--minibatch-size=4097"),
    (["--learning-rate", "nan"], "--learning-rate=nan"),
    (["--smoke", "--total-timesteps", "100"], "--total-timesteps=100"),
    (["--gamma", "1.5"], "--gamma=1.5"),
    (["--ent-coef", "nan"], "--ent-coef=nan"),
    (["--seed", "-1"], "--seed=-1"),
    (["--eval-paths", "1"], "--eval-paths=1"),
    (["--horizon", "0.51"], "--horizon=0.51"),
])
def test_cleanrl_refuses_a_bad_flag_before_training(capsys, flags, named):
    with pytest.raises(SystemExit) as stop:
        _cleanrl()["parse_args"](flags)
    assert stop.value.code == 2
    errors = [ln for ln in capsys.readouterr().err.splitlines() if "error:" in ln]
    assert len(errors) == 1 and named in errors[0], errors
