"""The ``python -m oversight_rl.solve`` entry point at the smoke budget, its run folder and the
``evaluate policy=dgm`` round trip."""

from __future__ import annotations

import csv
import json

import pytest
import torch
from hydra import compose, initialize_config_module

from oversight_rl.dgm.checkpoint import load_policy, load_solved
from oversight_rl.envs.factory import EnvSpec, make_env
from oversight_rl.evaluate import evaluate
from oversight_rl.evaluation.summary import read_summary
from oversight_rl.solve import solve

SCHEMA = {"objective", "terminal_quality", "volatility", "human_time_pct", "conditional_effort",
          "switches", "incidents", "burst_pct", "reward_components", "invalid_paths", "n_paths"}


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    previous = torch.get_num_threads()
    yield
    torch.set_num_threads(previous)  # solve() sets solve.threads


def _compose(config: str, overrides: list[str]):
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        return compose(config_name=config, overrides=overrides)


def test_spec_defaults_compose():
    for benchmark, offset, drift in (("pure_human", -12.0, 2.5), ("oracle", -8.0, 0.6)):
        cfg = _compose("solve", [f"benchmark={benchmark}"])
        assert cfg.benchmark.name == benchmark and cfg.benchmark.offset == offset
        assert cfg.benchmark.collocation.project_drift == drift
        assert (cfg.benchmark.width, cfg.benchmark.depth) == (64, 1)
        s = cfg.solve
        assert (s.updates, s.batch_size, s.learning_rate, s.grad_clip) == (6000, 512, 1e-3, 10.0)
        assert (s.quadrature, s.audit_quadrature, s.dev_interval, s.dev_paths) == (3, 5, 1000, 512)
        assert (cfg.eval.paths, cfg.eval.seed) == (4096, 2024)
    smoke = _compose("solve", ["solve=smoke"])
    assert smoke.solve.updates == 50 and smoke.eval.paths < 4096 and smoke.solve.batch_size == 128


@pytest.mark.parametrize("benchmark", ["pure_human", "oracle"])
def test_smoke_solve_writes_the_run_folder(tmp_path, benchmark):
    cfg = _compose("solve", [f"benchmark={benchmark}", "solve=smoke"])
    report = solve(cfg, tmp_path)
    files = {p.name for p in tmp_path.iterdir()}
    assert {"network.pt", "training_curve.csv", "dev.csv", "residual_audit.json", "summary.json",
            "benchmark.json", "table.md", "run_info.json"} <= files
    starts = {"pure_human": ["human_start"], "oracle": ["ai_start", "human_start"]}[benchmark]
    summary = read_summary(tmp_path)
    assert sorted(summary) == starts
    for s in starts:
        assert set(summary[s]) == SCHEMA
        assert summary[s]["n_paths"] + summary[s]["invalid_paths"] == 32
    with (tmp_path / "training_curve.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 50 and float(rows[0]["lr"]) == pytest.approx(1e-3)
    with (tmp_path / "dev.csv").open() as f:
        dev = list(csv.DictReader(f))
    assert [int(r["update"]) for r in dev] == [25, 50]
    best = max(dev, key=lambda r: float(r["score"]))
    assert report["selected_update"] == int(best["update"])
    stored = json.loads((tmp_path / "benchmark.json").read_text())
    assert set(stored["value"]) == set(starts) == set(stored["network_value"])
    expected_regimes = {"pure_human": {"human"}, "oracle": {"human", "ai"}}[benchmark]
    assert set(stored["residual_rmse"]) == expected_regimes
    assert stored["value"][starts[0]] == summary[starts[0]]["objective"]
    assert stored["seconds_per_update"] > 0 and isinstance(stored["command"], str)
    info = json.loads((tmp_path / "run_info.json").read_text())
    assert info["method"] == {"pure_human": "Pure Human", "oracle": "Oracle"}[benchmark]
    audit = json.loads((tmp_path / "residual_audit.json").read_text())
    assert all(a["points"] == 256 and a["quadrature"] == 5 for a in audit.values())

    # the saved checkpoint is the selected one and gives the same actions when reloaded
    hjb, _values, spec, data = load_solved(tmp_path)
    assert spec.benchmark == benchmark and data["selected_update"] == report["selected_update"]
    policy = load_policy(tmp_path)
    env = make_env(EnvSpec(hjb.params), 8, "split")
    td = env.reset()
    with torch.no_grad():
        a1 = policy(td.clone())["action"]
        a2 = load_policy(tmp_path)(td.clone())["action"]
    assert torch.equal(a1, a2)


def test_evaluate_entry_point_picks_up_a_solved_benchmark(tmp_path):
    solve(_compose("solve", ["benchmark=pure_human", "solve=smoke", "solve.updates=5",
                             "solve.dev_interval=5"]), tmp_path / "solve")
    cfg = _compose("evaluate", ["policy=dgm", f"policy.run_dir={tmp_path / 'solve'}",
                                "eval.paths=8", "eval.progress=false"])
    summary = evaluate(cfg, tmp_path / "eval")
    assert list(summary) == ["human_start"]
    assert summary["human_start"]["human_time_pct"]["mean"] == pytest.approx(100, rel=1e-6)


@pytest.mark.parametrize(
    ("override", "message"),
    [("solve.dev_seed=2024", "dev_seed"), ("solve.audit_seed=0", "audit_seed"),
     ("benchmark.name=nobody", "benchmark.name"), ("eval.starts=[ai_start]", "none of the starts"),
     ("solve.updates=0", "updates"), ("solve.threads=0", "threads"),
     ("solve.kernel_threads=0", r"solve.kernel_threads=0 is out of range"),
     ("benchmark.collocation.left_end_fraction=2", "left_end_fraction")],
)
def test_bad_config_fails_with_clear_message(tmp_path, override, message):
    cfg = _compose("solve", ["solve=smoke", override])
    with pytest.raises(ValueError, match=message):
        solve(cfg, tmp_path)
