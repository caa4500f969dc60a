"""The evaluator, the fixed policies, the Hydra entry point and its configs."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import pytest
import torch
from hydra import compose, initialize_config_module

from oversight_rl.compare import main as compare
from oversight_rl.envs.factory import EnvSpec
from oversight_rl.evaluate import evaluate
from oversight_rl.evaluation.baselines import ConstantPolicy, PureAIPolicy
from oversight_rl.evaluation.evaluator import Evaluator, paired_contrast
from oversight_rl.physics.params import ModelParams

SCHEMA = {"objective", "terminal_quality", "volatility", "human_time_pct", "conditional_effort",
          "switches", "incidents", "burst_pct", "reward_components", "invalid_paths", "n_paths"}


@pytest.fixture
def evaluator(recommender):
    return Evaluator(EnvSpec(recommender=recommender), paths=128, seed=5, progress=False)


def test_records_objective_equals_rewards_and_components(evaluator):
    records = evaluator.run(ConstantPolicy(0.4, 0.5, 1.0))
    assert set(records) == {"ai_start", "human_start"}
    for r in records.values():
        torch.testing.assert_close(r["objective"], r["reward"], rtol=1e-6, atol=1e-4)
        torch.testing.assert_close(r["objective"], r["reward_components"].sum(-1))
        torch.testing.assert_close(r["volatility"] ** 2 * 8.0, r["qv"])
        assert (r["human_effort"] <= r["human_time"] + 1e-9).all()


def test_pure_ai_has_only_ai_start_and_no_human_time(evaluator):
    records = evaluator.run(PureAIPolicy())
    assert list(records) == ["ai_start"]
    summary = evaluator.summarise(records)["ai_start"]
    assert set(summary) == SCHEMA and summary["n_paths"] == 128
    assert summary["human_time_pct"]["mean"] == 0.0 and summary["switches"]["mean"] == 0.0
    objective = summary["objective"]
    assert objective["ci_low"] < objective["mean"] < objective["ci_high"]


def test_common_noise_makes_policies_paired(evaluator):
    """Same seed, same paths: a policy against itself differs by exactly zero; two policies
    give a paired contrast whose interval is narrower than the unpaired one."""
    first = evaluator.run(ConstantPolicy(0.5, 0.5, 0.0))
    again = evaluator.run(ConstantPolicy(0.5, 0.5, 0.0))
    for s in first:
        assert torch.equal(first[s]["objective"], again[s]["objective"])
    other = evaluator.run(ConstantPolicy(0.6, 0.5, 0.0))
    contrast = paired_contrast(other, first)["human_start"]
    unpaired_se = (other["human_start"]["objective"].var() / 128
                   + first["human_start"]["objective"].var() / 128).sqrt().item()
    assert contrast["se"] < 0.5 * unpaired_se


def test_invalid_paths_are_excluded_counted_and_warned(recommender):
    evaluator = Evaluator(EnvSpec(ModelParams(candidate_capacity=3), recommender=recommender),
                          paths=256, seed=1, progress=False)
    records = evaluator.run(PureAIPolicy())
    invalid = int(records["ai_start"]["invalid"].sum())
    assert 0 < invalid < 256
    with pytest.warns(RuntimeWarning, match="invalid"):
        summary = evaluator.summarise(records)["ai_start"]
    assert summary["invalid_paths"] == invalid and summary["n_paths"] == 256 - invalid


def _compose(overrides):
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        return compose(config_name="evaluate", overrides=overrides)


def test_every_policy_config_composes():
    for policy in ("pure_ai", "constant"):
        cfg = _compose([f"policy={policy}"])
        assert cfg.env.params.horizon == 8.0 and cfg.eval.paths == 4096


def test_cli_override_reaches_the_params(tmp_path):
    cfg = _compose(["eval.paths=16", "eval.progress=false", "env.params.excitation_scale=1.5"])
    assert cfg.env.params.excitation_scale == 1.5
    summary = evaluate(cfg, tmp_path)
    assert json.loads((tmp_path / "summary.json").read_text())["ai_start"]["n_paths"] == 16
    assert summary["ai_start"]["objective"]["mean"] < 0
    info = json.loads((tmp_path / "run_info.json").read_text())
    assert info["seed"] == cfg.eval.seed and "torchrl" in info["versions"]


@pytest.mark.parametrize(
    ("override", "message"),
    [("env.params.delta=-1", "delta"), ("eval.paths=1", "eval.paths"),
     ("eval.starts=[nowhere]", "eval.starts"), ("env.dtype=float16", "env.dtype")],
)
def test_bad_config_fails_with_clear_message(tmp_path, override, message):
    with pytest.raises(ValueError, match=message):
        evaluate(_compose([override, "eval.paths=16"] if "paths" not in override else [override]),
                 tmp_path)


def test_multirun_over_a_parameter(tmp_path):
    """``--multirun`` sweeps a model parameter; each job writes its own summary."""
    cmd = [sys.executable, "-m", "oversight_rl.evaluate", "--multirun", "policy=constant",
           "eval.paths=16", "eval.progress=false", "env.params.excitation_scale=0.5,1.5",
           f"hydra.sweep.dir={tmp_path}"]
    subprocess.run(cmd, check=True, capture_output=True, timeout=300)
    summaries = sorted(tmp_path.glob("*/summary.json"))
    assert len(summaries) == 2
    incidents = [json.loads(s.read_text())["ai_start"]["incidents"]["mean"] for s in summaries]
    assert incidents[0] != incidents[1]


def test_burst_needs_three_incidents_within_one_time_unit(evaluator):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        records = evaluator.run(PureAIPolicy())["ai_start"]
    assert not records["burst"][records["incidents"] < 3].any()


def test_compare_assembles_the_method_comparison(tmp_path, capsys):
    for policy in ("pure_ai", "constant"):
        evaluate(_compose([f"policy={policy}", "eval.paths=16", "eval.progress=false"]),
                 tmp_path / policy)
    compare([str(tmp_path / "pure_ai"), str(tmp_path / "constant"), "--out", str(tmp_path / "c")])
    table = (tmp_path / "c" / "table.md").read_text()
    # labelled by the method each run records (run_info.json), not by its folder
    assert "| PureAIPolicy() |" in table and "| ConstantPolicy(action=0.5, " in table
    assert (tmp_path / "c" / "method_comparison.png").stat().st_size > 0
    assert not (tmp_path / "c" / "development_curves.png").exists()  # no training run
    evaluate(_compose(["policy=constant", "eval.paths=8", "eval.progress=false"]), tmp_path / "few")
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        compare([str(tmp_path / "pure_ai"), str(tmp_path / "few"), "--out", str(tmp_path / "d")])
    err = capsys.readouterr().err
    assert stop.value.code == 2
    assert "error: compare: " in err and "different numbers of paths" in err


def test_compare_reports_the_development_curve_and_selection_of_training_runs(tmp_path):
    """A folder whose run_info.json has a development history adds a selection row (hand
    values: peak at 200, selected at 200, last at 300) and the development-curve figure."""
    run = tmp_path / "trained"
    evaluate(_compose(["policy=constant", "eval.paths=16", "eval.progress=false"]), run)
    info = json.loads((run / "run_info.json").read_text())
    history = [
        {"transitions": t, "value": v, "ai_start": v + 1, "human_start": v - 1}
        for t, v in ((100, -99.0), (200, -95.25), (300, -97.5))
    ]
    info.update(method="Learned", transitions=300, best_transitions=200,
                best_dev_value=-95.25, dev_history=history)
    (run / "run_info.json").write_text(json.dumps(info))
    compare([str(run), "--out", str(tmp_path / "c")])
    table = (tmp_path / "c" / "table.md").read_text()
    assert "| Learned | 300 | 200 | -95.250 | -99.000 | -95.250 (200) | -97.500 |" in table
    assert (tmp_path / "c" / "development_curves.png").stat().st_size > 0
