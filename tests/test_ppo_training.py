"""The training entry point: smoke runs of both algos, resume, re-evaluation, bad configs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_module
from hydra.errors import MissingConfigException

from oversight_rl.app.store import register_configs
from oversight_rl.envs.factory import EnvSpec
from oversight_rl.evaluate import evaluate
from oversight_rl.evaluation.evaluator import Evaluator
from oversight_rl.evaluation.summary import read_summary
from oversight_rl.physics.params import ModelParams
from oversight_rl.train import train
from oversight_rl.training.checkpoint import load_checkpoint, load_policy
from oversight_rl.training.config import check_train_config

register_configs()

# tinier than experiment=smoke: 4 rollouts of 16 paths x 4 decisions, dev evaluations after
# rollouts 2 and 4 (128 and 256 transitions) on 8 paths per start, a final evaluation on 16
# paths per start
TINY = [
    "experiment=smoke",
    "collector.envs=16",
    "algo.rollout_decisions=4",
    "collector.total_transitions=256",
    "eval.dev_interval=128",
    "eval.dev_paths=8",
    "eval.paths=16",
    "eval.progress=false",
    "algo.minibatch_size=32",
    "progress=false",
    "report.figures=false",
    "report.benchmarks=[]",
    "threads=1",
]


@pytest.fixture(autouse=True)
def _restore_threads():
    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)


def _compose(overrides):
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        return compose(config_name="train", overrides=overrides)


def test_default_config_is_the_paper_setting():
    cfg = _compose([])
    settings = check_train_config(cfg)
    assert cfg.algo.name == "hawkes_ppo" and cfg.algo.filters is True
    assert settings.collector.total_transitions == 480 * 32_768
    assert (settings.collector.envs, settings.algo.rollout_decisions) == (1024, 32)
    a = settings.algo
    assert (a.clip_epsilon, a.entropy_coeff, a.critic_coeff, a.gamma, a.lmbda) == (
        0.2,
        0.003,
        0.5,
        1.0,
        0.95,
    )
    assert (a.epochs, a.minibatch_size, a.reward_scale) == (4, 4096, 50.0)
    assert (a.actor_lr, a.critic_lr, a.actor_max_grad_norm, a.critic_max_grad_norm) == (
        3e-4,
        5e-4,
        1.0,
        5.0,
    )
    assert (a.lr_decay_start, a.lr_decay_end, a.lr_final_factor) == (3_932_160, 11_796_480, 0.1)
    e = settings.eval
    assert (e.dev_interval, e.dev_paths, e.paths) == (786_432, 1024, 4096)
    assert _compose(["algo=ppo"]).algo.filters is False


ORACLE_REPORT = Path(__file__).resolve().parents[1] / "outputs" / "reports" / "oracle"


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["algo.actor_lr=-0.001"], r"algo.actor_lr=-0.001 is out of range"),
        (["algo.critic_lr=0"], r"algo.critic_lr=0.0 is out of range"),
        (
            ["algo.minibatch_size=4096"],
            r"algo.minibatch_size=4096 is out of range; allowed: \[1, 2048\] \(the rollout",
        ),
        (["collector.envs=63"], r"collector.envs=63 is out of range; allowed: even integers"),
        (["eval.dev_seed=0"], r"eval.dev_seed=0 equals the training seed"),
        (["logger.backend=mlflow"], r"logger.backend='mlflow' is unknown"),
        (["kernel_threads=0"],
         r"kernel_threads=0 is out of range; allowed: integers in \[1, inf\)"),
        (["algo.learner=nope"], r"algo.learner='nope' is unknown"),
        # the off-policy learners' own checks
        (["algo=sac", "algo.buffer_size=100"], r"algo.buffer_size=100 is out of range"),
        (["algo=ddpg", "algo.tau=0"], r"algo.tau=0.0 is out of range; allowed: \(0.0, 1.0\]"),
        (["algo=hawkes_sac", "algo.tau=1.5"], r"algo.tau=1.5 is out of range"),
        (
            ["algo=hawkes_ddpg", "algo.minibatch_size=4096"],
            r"algo.minibatch_size=4096 is out of range; allowed: \[1, 2048\] \(the replay after",
        ),
        (["algo=sac", "algo.alpha_init=0.5"], r"algo.alpha_init=0.5 is out of range"),
        (["algo=ct_ddpg", "algo.segment_min=10", "algo.segment_max=5"],
         r"algo.segment_max=5 is out of range"),
        (["algo=hawkes_ct_ddpg", "algo.segment_max=40"],
         r"algo.segment_max=40 is out of range; allowed: \[4, 32\]"),
        (["algo=ct_ddpg", "model.action_init=0.3"],
         r"model.action_init=0.3 is not used by CT-DDPG"),
        (["algo=ct_ddpg", "algo.buffer_size=1024"], r"algo.buffer_size=1024 is out of range"),
        ([f"report.compare=[{ORACLE_REPORT}]"], r"report.compare: .* \[4096\] paths per start"),
        (["report.compare=[/nonexistent]"], r"report.compare: /nonexistent has no summary.json"),
    ],
)
def test_bad_configuration_fails_at_start_up_with_a_clear_message(tmp_path, overrides, message):
    with pytest.raises(ValueError, match=message):
        train(_compose(["experiment=smoke", *overrides]), tmp_path / "run")
    assert not (tmp_path / "run").exists()  # nothing was built or written


def test_unknown_algo_is_refused_by_hydra_with_the_choices():
    with pytest.raises(MissingConfigException, match="algo/foo") as err:
        _compose(["algo=foo"])
    assert "hawkes_ppo" in str(err.value) and "ppo" in str(err.value)


def test_smoke_training_of_hawkes_ppo_from_the_command_line(tmp_path):
    """``python -m oversight_rl.train experiment=smoke`` trains, selects, evaluates, reports."""
    run = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "oversight_rl.train",
        "experiment=smoke",
        "eval.progress=false",
        "progress=false",
        "threads=1",
        f"hydra.run.dir={run}",
    ]
    done = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = read_summary(run)  # a valid run (else read_summary raises)
    assert set(summary) == {"ai_start", "human_start"}
    assert summary["ai_start"]["n_paths"] + summary["ai_start"]["invalid_paths"] == 64
    info = json.loads((run / "run_info.json").read_text())
    assert info["status"] == "finished" and info["rounds"] == 4 and info["transitions"] == 8192
    # the sensitivity configuration is recorded in both files (baseline multipliers here)
    assert info["configuration"] == "baseline"
    assert json.loads((run / "summary.json").read_text())["configuration"] == "baseline"
    assert [h["transitions"] for h in info["dev_history"]] == [0, 4096, 8192]
    best = max(info["dev_history"], key=lambda h: h["value"])
    assert info["best_transitions"] == best["transitions"]
    assert (
        load_checkpoint(run / "checkpoints" / "best.pt")["selected"]["transitions"]
        == best["transitions"]
    )
    for name in (
        "config.yaml",
        "table.md",
        "benchmarks.json",
        "figures/method_comparison.png",
        "figures/development_curve.png",
        "figures/illustrative_path.png",
        "checkpoints/last.pt",
        ".hydra/config.yaml",
    ):
        assert (run / name).exists(), name
    table = (run / "table.md").read_text()
    assert "| Hawkes-PPO |" in table and "| Pure AI |" in table
    assert f"| Hawkes-PPO | 8,192 | {best['transitions']:,} | {best['value']:.3f} |" in table
    train_csv = (run / "metrics" / "train.csv").read_text().splitlines()
    # 128 decisions, less than one 160-decision episode: one log, after the last round
    assert len(train_csv) == 2 and "loss_objective" in train_csv[0]
    assert {"simulation", "policy", "update", "dev_eval"} <= set(info["training_seconds"])


def test_smoke_training_of_ppo_and_reevaluation_of_its_checkpoint(tmp_path, recommender):
    run = tmp_path / "run"
    overrides = [o for o in TINY if not o.startswith(("report.", "eval.paths"))]
    summary = train(
        _compose([*overrides, "algo=ppo", "eval.paths=24", "report.path_candidates=4"]), run
    )
    assert (run / "figures" / "illustrative_path.png").exists()
    # the filters stay off for PPO, in training and in evaluation
    policy = load_policy(run)
    assert policy.filters is False and repr(policy) == "PPO"
    cfg = load_checkpoint(run / "checkpoints" / "best.pt")["config"]
    assert cfg["algo"]["name"] == "ppo"
    records = Evaluator(
        EnvSpec(ModelParams(), recommender=recommender),
        paths=24,
        seed=cfg["eval"]["seed"],
        filters=policy.filters,
        progress=False,
    ).run(policy)
    for start, stats in summary.items():
        assert records[start]["objective"].mean().item() == stats["objective"]["mean"]
    # ... and the evaluate entry point re-evaluates the checkpoint (filters off) the same way
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        eval_cfg = compose(config_name="evaluate", overrides=[
            f"checkpoint={run}", "eval.paths=24", f"eval.seed={cfg['eval']['seed']}",
            "eval.progress=false"])
    again = evaluate(eval_cfg, tmp_path / "evaluate")
    for start, stats in summary.items():
        assert again[start]["objective"]["mean"] == stats["objective"]["mean"]


def _final_state(run):
    ck = load_checkpoint(run / "checkpoints" / "last.pt")
    return ck["learner"], ck["loop"], ck["rng"]["torch"], ck["collector"]


def test_a_stopped_and_resumed_run_equals_an_uninterrupted_run_bit_for_bit(tmp_path):
    whole, parts = tmp_path / "whole", tmp_path / "parts"
    full = train(_compose(TINY), whole)
    # stop after rollout 3: between the dev evaluations after rollouts 2 and 4
    assert train(_compose([*TINY, "stop_after_transitions=192"]), parts) is None
    assert load_checkpoint(parts / "checkpoints" / "last.pt")["loop"]["rounds"] == 3
    with pytest.warns(UserWarning, match="saved config"):
        resumed = train(_compose([*TINY, f"resume={parts}", "seed=7"]), tmp_path / "ignored")
    assert not (tmp_path / "ignored").exists()
    assert resumed == full

    a_learner, a_loop, a_rng, a_collector = _final_state(whole)
    b_learner, b_loop, b_rng, b_collector = _final_state(parts)
    for net in ("actor", "critic"):
        for key, value in a_learner[net].items():
            assert torch.equal(value, b_learner[net][key]), key
    a_adam, b_adam = a_learner["actor_optim"]["state"], b_learner["actor_optim"]["state"]
    assert all(torch.equal(a_adam[i]["exp_avg_sq"], b_adam[i]["exp_avg_sq"]) for i in a_adam)
    assert torch.equal(a_rng, b_rng)
    assert {k: v for k, v in a_loop.items() if k not in ("seconds", "collector_seconds")} == {
        k: v for k, v in b_loop.items() if k not in ("seconds", "collector_seconds")
    }
    assert torch.equal(a_collector["env"]["sim"]["x"], b_collector["env"]["sim"]["x"])
    for namespace in ("train", "eval"):
        a_rows = [
            r.split(",") for r in (whole / "metrics" / f"{namespace}.csv").read_text().splitlines()
        ]
        b_rows = [
            r.split(",") for r in (parts / "metrics" / f"{namespace}.csv").read_text().splitlines()
        ]
        assert len(a_rows) == len(b_rows)
        header = a_rows[0]
        keep = [j for j, h in enumerate(header) if h != "time"]
        assert [[r[j] for j in keep] for r in a_rows] == [[r[j] for j in keep] for r in b_rows]


def test_csv_metrics_add_columns_and_drop_rows_past_a_resume_step(tmp_path):
    from oversight_rl.training.loggers import CSVMetrics

    metrics = CSVMetrics(tmp_path)
    metrics.log({"train/loss": 1.0}, step=10)
    metrics.log({"train/loss": 2.0, "train/episode_return_ai_start": -5.0}, step=20)
    metrics.log({"train/loss": 3.0}, step=30)
    lines = (tmp_path / "train.csv").read_text().splitlines()
    assert lines == ["step,loss,episode_return_ai_start", "10,1.0,", "20,2.0,-5.0", "30,3.0,"]
    CSVMetrics(tmp_path, resume_step=20)
    assert (tmp_path / "train.csv").read_text().splitlines() == lines[:3]


def test_wandb_logger_runs_offline_in_the_run_folder(tmp_path):
    from oversight_rl.training.loggers import LoggerConfig, MetricLogger

    logger = MetricLogger(tmp_path, LoggerConfig(backend="wandb", mode="offline"), "test", {"a": 1})
    logger.log({"train/loss": 0.5, "eval/objective": -100.0}, step=1)
    logger.close()
    assert list((tmp_path / "wandb").glob("offline-run-*"))
    lines = (tmp_path / "metrics" / "eval.csv").read_text().splitlines()
    assert lines == ["step,objective", "1,-100.0"]
