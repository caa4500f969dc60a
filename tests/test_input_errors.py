"""Wrong or hostile inputs (issue 22): one clear ``error:`` line naming the setting and its
allowed range, never a silent result, a traceback or a NaN later; the library applies the same
checks as the command line."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import gymnasium
import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module
from tensordict import TensorDict

import oversight_rl.envs  # noqa: F401 - registers the Gymnasium ids
from oversight_rl import study
from oversight_rl.analysis.study import _swept_configurations
from oversight_rl.app.store import register_configs
from oversight_rl.bench import train as bench_train
from oversight_rl.common.checks import SEED_MAX, check_range, structured
from oversight_rl.compare import collect
from oversight_rl.envs import TurbulentOversightEnv
from oversight_rl.envs.factory import EnvConfig, EnvSpec, make_env
from oversight_rl.envs.resources import check_memory
from oversight_rl.evaluate import evaluate
from oversight_rl.evaluation.baselines import ConstantPolicy
from oversight_rl.evaluation.evaluator import EvalConfig, Evaluator
from oversight_rl.evaluation.summary import InvalidRunError, run_status, write_summary
from oversight_rl.physics.noise import CommonNoise
from oversight_rl.physics.params import ModelParams
from oversight_rl.training.config import check_train_config

register_configs()
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}
ENV.pop("HYDRA_FULL_ERROR", None)
FEW = ["policy=pure_ai", "eval.paths=16", "eval.starts=[ai_start]", "eval.progress=false"]


def _compose(name, overrides):
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        return compose(config_name=name, overrides=overrides)


# ------------------------------------------------------------------ the command lines
# (command, arguments, text the one error line must hold); all must exit 2 with one line
ONE_LINE_ERRORS = [
    ("evaluate", [*FEW, "+env.params.excitaton_scale=1.5"],
     "env.params.excitaton_scale is not a setting of env.params; allowed: horizon"),
    ("evaluate", [*FEW, "+foo=1"], "foo is not a setting of evaluate; allowed: env, eval"),
    ("evaluate", [*FEW, "env.params.excitaton_scale=1.5"],
     "env.params.excitaton_scale is not a setting of env.params"),
    ("evaluate", [*FEW, "policy=nope"],
     ("policy=nope is not an option of policy; allowed: constant, dgm, index, pure_ai, rule, "
      "static")),
    ("evaluate", [*FEW, "eval.seed=abc"], "eval.seed=abc"),
    ("evaluate", [*FEW, "eval.seed=4294969320"],
     "eval.seed=4294969320 is out of range; allowed: integers in [0, 4294967295]"),
    ("evaluate", [*FEW, "policy=dgm"], "policy.run_dir is not set"),
    ("evaluate", [*FEW, "policy=constant", "policy.switch_rate=9", "env.params.switch_rate_max=2"],
     "policy.switch_rate=9.0 is out of range; allowed: [0.0, 2.0] (env.params.switch_rate_max)"),
    ("evaluate", [*FEW, "eval.paths=200000000"], "eval.paths=200000000 needs about"),
    ("evaluate", [*FEW, "env.params.horizon=1e6"], "ModelParams.horizon=1000000.0 needs"),
    ("evaluate", [*FEW, "env.params.human_cost_scale=1e300"],
     r"ModelParams.human_cost_scale=1e+300 is out of range; allowed: [0, 1000]"),
    ("evaluate", [*FEW, "hydra.run.dir=/proc/oversight_rl_test"], "cannot write"),
    ("train", ["experiment=smoke", "collector.envs=100000000"], "collector.envs=100000000"),
    ("train", ["experiment=smoke", "algo.actor_lr=inf"], "algo.actor_lr=inf is out of range"),
    ("train", ["experiment=smoke", "algo=ppo_schema"], "algo=ppo_schema is not an option"),
    ("train", ["experiment=smoke", "+model.hiden=[8]"], "model.hiden is not a setting"),
    ("solve", ["solve=smoke", "+solve.foo=1"], "solve.foo is not a setting of solve"),
    ("calibrate", ["data="], "data is not set: data=<incident log.csv>"),
    ("bench", ["train", "--rounds", "0", "experiment=smoke"], "--rounds=0 is out of range"),
    ("bench", ["train", "--rounds", "1", "experiment=smoke", "algo=nope"],
     "algo=nope is not an option of algo"),
    ("bench", ["sim", "--batch", "8", "--json", "/nonexistent_dir/x.json"],
     "--json /nonexistent_dir/x.json: the folder /nonexistent_dir does not exist"),
]
if not torch.cuda.is_available():
    ONE_LINE_ERRORS.append(("evaluate", [*FEW, "env.device=cuda"],
                            "env.device='cuda' is not available"))


def _run(command: str, args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", f"oversight_rl.{command}", *args], cwd=cwd,
                          env=ENV, capture_output=True, text=True, timeout=300, check=False)


def test_bad_inputs_of_every_command_line_are_one_error_line(tmp_path):
    def one(case):
        k, (command, args, _) = case
        cwd = tmp_path / str(k)
        cwd.mkdir()
        return case, cwd, _run(command, args, cwd)

    with ThreadPoolExecutor(2) as pool:
        for (_, (command, args, text)), cwd, done in pool.map(one, enumerate(ONE_LINE_ERRORS)):
            what = f"{command} {' '.join(args)}"
            assert "Traceback" not in done.stderr + done.stdout, what
            assert done.returncode == 2, (what, done.returncode, done.stderr[-2000:])
            lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
            errors = [ln for ln in lines if ln.startswith("error: ")]
            assert len(errors) == 1 and text in errors[0], (what, lines[-5:])
            assert not (cwd / "outputs").exists(), what  # a refused start leaves no folder


def test_train_help_lists_only_the_groups_and_options_of_train(tmp_path):
    done = _run("train", ["--help"], tmp_path)
    assert done.returncode == 0, done.stderr
    groups = done.stdout.split("== Config ==")[0]
    assert ("algo: ct_ddpg, ct_ddpg_anchored, ddpg, hawkes_ct_ddpg, hawkes_ct_ddpg_anchored, "
            "hawkes_ddpg, hawkes_ippo, hawkes_mappo, hawkes_ppo, hawkes_sac, ippo, mappo, "
            "network_hawkes_ppo, ppo, sac") in groups
    for absent in ("_schema", "schema/", "benchmark:", "policy:", "solve:"):
        assert absent not in groups, absent


def test_compare_names_a_truncated_summary_and_keeps_two_runs_of_one_method(tmp_path):
    summary = {"ai_start": {"n_paths": 16, "invalid_paths": 0,
                            "objective": {"mean": -1.0, "ci_low": -2.0, "ci_high": 0.0}}}
    for name, value in (("a", -1.0), ("b", -3.0)):
        run = tmp_path / name / "run"
        run.mkdir(parents=True)
        write_summary(run, {"ai_start": {**summary["ai_start"],
                                         "objective": {"mean": value, "ci_low": value,
                                                       "ci_high": value}}}, 0.0)
        (run / "run_info.json").write_text(json.dumps({"method": "Hawkes-PPO"}))
    results, paths, _ = collect([tmp_path / "a" / "run", tmp_path / "b" / "run"])
    assert sorted(results) == [f"Hawkes-PPO ({tmp_path / 'a' / 'run'})",
                               f"Hawkes-PPO ({tmp_path / 'b' / 'run'})"]
    assert paths == {16}
    cut = tmp_path / "a" / "run" / "summary.json"
    cut.write_text(cut.read_text()[:40])
    with pytest.raises(ValueError, match=f"{cut} is not valid JSON"):
        collect([tmp_path / "a" / "run"])
    edited = tmp_path / "b" / "run" / "summary.json"
    edited.write_text(edited.read_text().replace('"mean": -3.0', '"mean": NaN'))
    with pytest.raises(ValueError, match=r"ai_start.objective.mean is not a finite number"):
        collect([tmp_path / "b" / "run"])


def test_compare_refuses_what_is_not_an_evaluated_run_naming_the_file(tmp_path):
    stats = {"n_paths": 16, "invalid_paths": 0, "objective": {"mean": -1.0}}
    run = tmp_path / "run"
    run.mkdir()
    write_summary(run, {"ai_start": stats}, 0.0)
    (run / "run_info.json").write_text(json.dumps({"method": "Hawkes-PPO"}))
    with pytest.raises(ValueError, match=f"{run} is given twice"):
        collect([run, tmp_path / "." / "run"])
    info, summary = run / "run_info.json", run / "summary.json"
    good = summary.read_text()
    for text, refusal in (
            ('{"status": {"valid": true}, "method": "calibration", "estimates": {}}',
             f"{run} is a calibration run"),
            ("[]", f"{summary} holds a list"),
            ('{"status": {}, "ai_start": {}}', f"{summary}: its status {{}} is not a run's"),
            ('{"status": 5, "ai_start": 5}', f"{summary}: its status 5 is not a run's"),
            ('{"status": {"valid": true}, "ai_start": {"objective": 1}}',
             f"{summary}: 'ai_start' is not a start's statistics")):
        summary.write_text(text)
        with pytest.raises(ValueError, match=re.escape(refusal)):
            collect([run])
    summary.write_bytes(bytes(range(256)))
    with pytest.raises(ValueError, match=f"{summary} is not valid JSON"):
        collect([run])
    summary.write_text(good)
    (run / "benchmarks.json").write_text("[]")
    with pytest.raises(ValueError, match=re.escape(f"{run / 'benchmarks.json'} holds a list")):
        collect([run])
    (run / "benchmarks.json").write_text('{"pure_ai": 3}')
    with pytest.raises(ValueError, match="'pure_ai' is not a start's statistics"):
        collect([run])
    (run / "benchmarks.json").unlink()
    info.write_text(json.dumps({"method": "Hawkes-PPO", "dev_history": "not a list"}))
    with pytest.raises(ValueError, match=re.escape(f"{info} lacks transitions")):
        collect([run])
    info.write_text(json.dumps({"method": "Hawkes-PPO", "dev_history": "x", "transitions": 1,
                                "best_transitions": 1, "best_dev_value": 0.0}))
    with pytest.raises(ValueError, match=re.escape(f"{info} has a str for dev_history")):
        collect([run])


# ------------------------------------------------------------------ silent wrong results
def test_seeds_beyond_the_hashed_32_bits_are_refused_everywhere():
    ids, episodes = torch.arange(4), torch.zeros(4, dtype=torch.long)
    assert not torch.equal(CommonNoise.path_keys(SEED_MAX, ids, episodes),
                           CommonNoise.path_keys(0, ids, episodes))
    for seed in (2**32, 2024 << 32, 2**64, -1):
        with pytest.raises(ValueError, match=r"allowed: integers in \[0, 4294967295\]"):
            CommonNoise.path_keys(seed, ids, episodes)
        with pytest.raises(ValueError, match="seed"):
            TurbulentOversightEnv(batch_size=2, seed=seed)
    with pytest.raises(ValueError, match=r"eval.seed=1099511627776 is out of range"):
        structured(EvalConfig, {"seed": 2**40}, "eval")
    with pytest.raises(ValueError, match=r"seed=8589934592 is out of range"):
        Evaluator(EnvSpec(), paths=4, seed=2**33)
    env = gymnasium.make("oversight_rl/TurbulentOversight-v0")
    with pytest.raises(ValueError, match=r"seed=1180591620717411303424 is out of range"):
        env.reset(seed=2**70)
    # the training seed that folded onto the evaluation seed (2024 + 2**32) is refused, so the
    # check that training and evaluation paths differ compares the seeds actually used
    cfg = _compose("train", ["experiment=smoke", f"seed={2024 + 2**32}"])
    with pytest.raises(ValueError, match="seed=4294969320 is out of range"):
        check_train_config(cfg)


def test_a_non_finite_statistic_makes_the_run_invalid(tmp_path, monkeypatch):
    stats = {"n_paths": 4, "invalid_paths": 0,
             "objective": {"mean": float("-inf"), "ci_low": float("nan"), "ci_high": 1.0},
             "conditional_effort": {"mean": float("nan")}}  # undefined, not wrong
    status = run_status({"ai_start": stats}, 0.0)
    assert not status["valid"] and status["non_finite"] == ["ai_start.objective.mean",
                                                            "ai_start.objective.ci_low"]
    evaluated = Evaluator.run

    def overflowing(self, policy, starts=None):  # one path's objective overflows
        records = evaluated(self, policy, starts)
        records["human_start"]["objective"][0] = float("inf")
        return records

    monkeypatch.setattr(Evaluator, "run", overflowing)
    cfg = _compose("evaluate", [*FEW, "policy=constant", "eval.starts=[human_start]"])
    with pytest.raises(InvalidRunError, match="not finite numbers"):
        evaluate(cfg, tmp_path / "run")
    data = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert data["status"]["valid"] is False
    assert "human_start.objective.mean" in data["status"]["non_finite"]


def test_model_params_are_frozen_and_checked_like_the_command_line():
    p = ModelParams()
    with pytest.raises(dataclasses.FrozenInstanceError, match="dataclasses.replace"):
        p.excitation_scale = 50.0
    assert p.excitation_scale == 1.0
    # the branching check of the command line is the library's own
    for bad in ({"excitation_scale": 2.0}, {"kernel_beta": 1.0}):
        with pytest.raises(ValueError, match="branching ratio is .* >= 1"):
            ModelParams(**bad)
    with pytest.raises(ValueError, match="branching ratio is 1 >= 1"):
        dataclasses.replace(p, excitation_scale=2.0)
    with pytest.raises(ValueError, match="branching ratio"):
        EnvConfig(params=ModelParams(excitation_scale=2.0))
    assert ModelParams(excitation_scale=2.0, allow_explosive=True).branching_ratio == 1.0
    for name in ("human_cost_scale", "switch_fee", "qv_penalty"):  # costs: at most 1e3
        with pytest.raises(ValueError, match=rf"ModelParams.{name}=1000.5 is out of range; "
                                             r"allowed: \[0, 1000\]"):
            ModelParams(**{name: 1000.5})
        assert getattr(ModelParams(**{name: 1000.0}), name) == 1000.0
    q = ModelParams(excitation_scale=np.float32(1.5), n_filters=np.int64(20))
    assert type(q.excitation_scale) is float and q.excitation_scale == 1.5
    assert type(q.n_filters) is int
    with pytest.raises(TypeError, match=r"ModelParams.horizon='8' is not a number"):
        ModelParams(horizon="8")
    with pytest.raises(ValueError, match=r"algo.actor_lr=inf is out of range"):
        check_range("algo.actor_lr", float("inf"), 0.0, low_open=True)


def test_bench_train_refuses_rounds_below_one():
    for rounds in ("0", "-1"):
        with pytest.raises(ValueError, match=f"--rounds={rounds} is out of range"):
            bench_train.main(["--rounds", rounds, "experiment=smoke"])


def test_study_refuses_one_runs_folder(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    write_summary(run, {"ai_start": {"n_paths": 4, "invalid_paths": 0}}, 0.0)
    with pytest.raises(SystemExit) as exit_info:
        study.main([str(run), "--no-figures"])
    assert exit_info.value.code == 2
    refusal = (f"error: study: {run} is one run's folder, not a multirun folder; allowed: the "
               "folder of a multirun (hydra.sweep.dir, e.g. outputs/multirun/train/<date>) or one "
               "above its job folders")
    assert capsys.readouterr().err.strip().splitlines() == [refusal]
    assert sorted(p.name for p in run.iterdir()) == ["summary.json"]  # no study/ written


def test_study_expects_the_configurations_its_command_line_swept(tmp_path):
    (tmp_path / "multirun.yaml").write_text(
        "hydra:\n  overrides:\n    task:\n    - experiment=sensitivity\n"
        "    - sensitivity=baseline,excitation_1.5\n")
    assert _swept_configurations(tmp_path) == ["baseline", "excitation_1.5"]
    (tmp_path / "multirun.yaml").write_text(
        "hydra:\n  overrides:\n    task:\n    - experiment=sensitivity\n")
    assert _swept_configurations(tmp_path) is None


# ------------------------------------------------------------------ library messages
def test_library_inputs_get_messages_that_say_what_was_wrong():
    with pytest.raises(ValueError, match=r"seed='abc' is out of range"):
        TurbulentOversightEnv(batch_size=4, seed="abc")
    env = TurbulentOversightEnv(batch_size=4, seed=0)
    td = env.reset()
    td["action"] = torch.zeros(4, 2)
    with pytest.raises(ValueError, match=r"action has shape \(4, 2\); allowed: \(4, 3\)"):
        env.step(td)
    filtered = make_env(EnvSpec(), 4, "ai")
    filtered.reset()
    with pytest.raises(ValueError, match=r"has no 't'; allowed: the one the env returned"):
        filtered.step(TensorDict({"action": torch.zeros(4, 3)}, [4]))
    outside = r"policy.switch_rate=5.0 is out of range; allowed: \[0.0, 4.0\] \(env.params.s"
    for policy, text in ((ConstantPolicy(switch_rate=5.0), outside),
                         (ConstantPolicy(action=1.5), r"policy.action=1.5 is out of range")):
        with pytest.raises(ValueError, match=text):
            Evaluator(EnvSpec(), paths=2, progress=False).run(policy)
    with pytest.raises(ValueError, match=r"set_state: the state must be a dict from get_state"):
        env.set_state({"foo": 1})
    gym_env = gymnasium.make("oversight_rl/TurbulentOversight-v0",
                             params={"excitation_scale": 1.5})
    assert gym_env.unwrapped.params.excitation_scale == 1.5
    with pytest.raises(ValueError, match="params.excitaton_scale is not a field of ModelParams"):
        gymnasium.make("oversight_rl/TurbulentOversight-v0", params={"excitaton_scale": 1.5})
    with pytest.raises(TypeError, match=re.escape("make_env: spec= is a ModelParams (wrap it")):
        make_env(ModelParams(), 4, "split")
    with pytest.raises(ValueError, match=r"paths=200000000 needs about .* allowed: at most"):
        check_memory(ModelParams(), 200_000_000, "paths", available=2**34)
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="device='cuda' is not available"):
            EnvSpec(device="cuda")
