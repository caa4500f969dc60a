"""End-to-end training of the off-policy learners through the shared loop (SAC, DDPG, CT-DDPG).

Pins: every off-policy algo trains through warm-up, updates, development selection, final
evaluation and report; ``best.pt`` is policy-only and re-evaluates to the run's summary; a run
stopped and resumed equals an uninterrupted one bit for bit on the same machine (replay
contents, sampler state, targets, temperature, optimisers, RNG, metrics).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_module

from oversight_rl import conf
from oversight_rl.algorithms import CTDDPG, LEARNERS
from oversight_rl.app.store import register_configs
from oversight_rl.envs.factory import EnvSpec
from oversight_rl.evaluation.evaluator import Evaluator
from oversight_rl.physics.params import ModelParams
from oversight_rl.train import train
from oversight_rl.training.checkpoint import load_checkpoint, load_policy

register_configs()

# 48 vector steps of 16 paths (8 uniform warm-up steps, then 2 updates of 32 per step), three
# episodes of 16 decisions (horizon 0.8), dev evaluations at 0, 384 and 768 transitions on 8
# paths per start, final evaluation on 16 per start; a 512-transition replay keeps last.pt small
# (and is overwritten from step 32 on)
TINY = [
    "experiment=smoke",
    "collector.envs=16",
    "collector.total_transitions=768",
    "algo.warmup_steps=8",
    "algo.buffer_size=512",
    "algo.minibatch_size=32",
    "eval.dev_interval=384",
    "eval.dev_paths=8",
    "eval.paths=16",
    "eval.progress=false",
    "checkpoint_interval=256",
    "env.params.horizon=0.8",
    "log_episodes=1",
    "progress=false",
    "report.figures=false",
    "report.benchmarks=[]",
    "threads=1",
]


def _compose(overrides):
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        return compose(config_name="train", overrides=overrides)


def _off_policy_algos() -> dict[str, tuple[str, bool]]:
    """Every algo choice (conf/algo/*.yaml) whose learner keeps a replay: name -> (label,
    filters), read from the configs, so that a new algo or learner is covered unlisted."""
    out = {}
    for path in sorted((Path(conf.__file__).parent / "algo").glob("*.yaml")):
        algo = _compose([f"algo={path.stem}"]).algo
        if not LEARNERS[algo.learner][1].on_policy:
            out[path.stem] = (algo.label, bool(algo.filters))
    return out


ALGOS = _off_policy_algos()
# one algo choice per off-policy learner
ONE_PER_LEARNER = list({
    _compose([f"algo={a}"]).algo.learner: a for a in sorted(ALGOS, key=lambda a: ALGOS[a][1])
}.values())


def _algo(algo):
    """The algo choice, with segment replays (CT-DDPG) shortened to fit the 8-step warm-up."""
    learner = LEARNERS[_compose([f"algo={algo}"]).algo.learner][1]
    segments = ["algo.segment_min=2", "algo.segment_max=6"] if learner is CTDDPG else []
    return [f"algo={algo}", *segments]


@pytest.fixture(autouse=True)
def _restore_threads():
    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)


@pytest.mark.parametrize("algo", list(ALGOS))
def test_smoke_training_selects_evaluates_and_reports(tmp_path, algo):
    """Each algo: warm-up, updates, two dev evaluations, the final report; best.pt is the
    policy alone and re-evaluates to the summary; the filters follow the algo."""
    run = tmp_path / "run"
    summary = train(_compose([*TINY, *_algo(algo)]), run)
    info = json.loads((run / "run_info.json").read_text())
    assert info["status"] == "finished" and info["transitions"] == 768 and info["rounds"] == 48
    assert [h["transitions"] for h in info["dev_history"]] == [0, 384, 768]
    assert info["learner_state"]["updates"] == 2 * (48 - 8)
    assert info["learner_state"]["replay_size"] == 512  # full (CT-DDPG: 32 steps of 16 paths)
    table = (run / "table.md").read_text()
    label, filters = ALGOS[algo]
    assert f"| {label} |" in table and "Learner at the end of training" in table
    if "alpha" in info["learner_state"]:  # SAC's learned temperature
        alpha = info["learner_state"]["alpha"]
        assert 1e-5 <= alpha <= 0.2 and alpha != pytest.approx(0.01, abs=1e-9)  # learned
    best = load_checkpoint(run / "checkpoints" / "best.pt")
    assert set(best["learner"]) == {"actor"}  # policy-only
    assert best["selected"]["transitions"] == info["best_transitions"]
    assert (run / "checkpoints" / "best.pt").stat().st_size < 2_000_000
    policy = load_policy(run)
    assert policy.filters is filters and repr(policy) == label
    cfg = best["config"]
    records = Evaluator(
        EnvSpec(ModelParams(horizon=0.8)), paths=16, seed=cfg["eval"]["seed"],
        filters=policy.filters,
        progress=False,
    ).run(policy)
    for start, stats in summary.items():
        assert records[start]["objective"].mean().item() == stats["objective"]["mean"]
    train_csv = (run / "metrics" / "train.csv").read_text().splitlines()
    assert len(train_csv) == 1 + 3  # one row per episode of every path
    assert "loss_actor" in train_csv[0] and "replay_size" in train_csv[0]


def _tensors_equal(a, b, where=""):
    """Recursive bit-for-bit equality of nested containers of tensors and plain values."""
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.shape == b.shape and torch.equal(a, b), where
    elif isinstance(a, dict):
        assert set(a) == set(b), where
        for key in a:
            _tensors_equal(a[key], b[key], f"{where}/{key}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _tensors_equal(x, y, f"{where}[{i}]")
    else:
        assert a == b, where


@pytest.mark.parametrize("algo", ONE_PER_LEARNER)
def test_a_stopped_and_resumed_run_equals_an_uninterrupted_one(tmp_path, algo):
    """Stop after 20 vector steps (past the warm-up, past a replay wrap-around of the writer
    only later), resume: the final learner state (networks, targets, temperature, optimisers,
    replay contents and sampler generator), RNG, loop and metrics equal the uninterrupted run."""
    whole, parts = tmp_path / "whole", tmp_path / "parts"
    full = train(_compose([*TINY, *_algo(algo)]), whole)
    assert train(_compose([*TINY, *_algo(algo), "stop_after_transitions=320"]), parts) is None
    assert load_checkpoint(parts / "checkpoints" / "last.pt")["loop"]["rounds"] == 20
    resumed = train(_compose([*TINY, *_algo(algo), f"resume={parts}"]), tmp_path / "x")
    assert resumed == full
    a, b = (load_checkpoint(r / "checkpoints" / "last.pt") for r in (whole, parts))
    _tensors_equal(a["learner"], b["learner"], "learner")
    _tensors_equal(a["rng"], b["rng"], "rng")
    _tensors_equal(a["collector"], b["collector"], "collector")
    skip = ("seconds", "collector_seconds")
    assert {k: v for k, v in a["loop"].items() if k not in skip} == {
        k: v for k, v in b["loop"].items() if k not in skip
    }
    for namespace in ("train", "eval"):
        rows = [
            [
                line.split(",")
                for line in (r / "metrics" / f"{namespace}.csv").read_text().splitlines()
            ]
            for r in (whole, parts)
        ]
        keep = [j for j, h in enumerate(rows[0][0]) if h != "time" and not h.startswith("round_")]
        assert [[r[j] for j in keep] for r in rows[0]] == [[r[j] for j in keep] for r in rows[1]]
