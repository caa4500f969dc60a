"""Every path's objective (``paths.csv``, eval.save_paths) and the paired contrast of two runs
(oversight_rl.evaluation.paths): the file holds the evaluator's records exactly, the contrast is
``x - y`` path by path, and runs that do not share their paths are refused."""

from __future__ import annotations

import math

import pytest
import torch
from hydra import compose, initialize_config_module

from oversight_rl.app.store import register_configs
from oversight_rl.envs.factory import EnvSpec
from oversight_rl.evaluate import evaluate
from oversight_rl.evaluation.baselines import PureAIPolicy, StaticAssignmentPolicy
from oversight_rl.evaluation.evaluator import Evaluator, NetworkEvaluator
from oversight_rl.evaluation.paths import paired_runs, read_paths, write_paths
from oversight_rl.evaluation.stats import Z90
from oversight_rl.physics.network import Network

register_configs()


@pytest.fixture(scope="module")
def network_runs(tmp_path_factory):
    """Records and paths.csv of pure AI and the static assignment, 24 paths of 2 agents."""
    evaluator = NetworkEvaluator(EnvSpec(network=Network(agents=2)), paths=24, progress=False)
    runs = {}
    for name, policy in (("ai", PureAIPolicy()), ("static", StaticAssignmentPolicy())):
        folder = tmp_path_factory.mktemp(name)
        records = evaluator.run(policy)
        write_paths(folder, records, evaluator.seed)
        runs[name] = (folder, records)
    return runs


def test_paths_csv_holds_the_records_exactly(network_runs):
    folder, records = network_runs["static"]
    read = read_paths(folder)
    assert read["seed"] == 2024 and set(read) == {"seed", "ai_start", "human_start"}
    for start, rec in records.items():
        assert torch.equal(read[start]["agents"], rec["objective"].double())
        assert torch.equal(read[start]["objective"], rec["objective"].double().sum(-1))
        assert not read[start]["invalid"].any()


def test_paired_runs_is_x_minus_y_path_by_path(network_runs):
    """The mean and interval of the per-path differences, the first run minus the second (the
    sign pinned: swapping the runs negates it), per agent and for the network."""
    (static, s), (ai, a) = network_runs["static"], network_runs["ai"]
    diff = s["ai_start"]["objective"].double().sum(-1) - a["ai_start"]["objective"].double().sum(-1)
    got = paired_runs(static, ai, "ai_start")
    se = diff.std(unbiased=True).item() / math.sqrt(len(diff))
    assert got["mean"] == pytest.approx(diff.mean().item(), abs=1e-9)
    assert got["ci_high"] - got["mean"] == pytest.approx(Z90 * se, rel=1e-9)
    assert paired_runs(ai, static, "ai_start")["mean"] == pytest.approx(-got["mean"])
    # agent 1 is never supervised under the static assignment (the supervisor stays on agent
    # 0): its objective is pure AI's on every path, to float32 rounding
    unsupervised = paired_runs(static, ai, "ai_start", agent=1)
    assert abs(unsupervised["mean"]) < 1e-5 and unsupervised["se"] < 1e-5
    assert abs(paired_runs(static, ai, "ai_start", agent=0)["mean"]) > 0.1


def test_paired_runs_refuses_runs_on_other_paths(network_runs, tmp_path):
    static, _ = network_runs["static"]
    other = Evaluator(EnvSpec(), paths=24, seed=7, progress=False)
    (tmp_path / "seed7").mkdir()
    write_paths(tmp_path / "seed7", other.run(PureAIPolicy()), other.seed)
    with pytest.raises(ValueError, match=r"eval\.seed=2024, .* on 7; allowed: two runs on the "
                                         r"same common-noise paths"):
        paired_runs(static, tmp_path / "seed7", "ai_start")
    fewer = Evaluator(EnvSpec(), paths=12, progress=False)
    (tmp_path / "fewer").mkdir()
    write_paths(tmp_path / "fewer", fewer.run(PureAIPolicy()), fewer.seed)
    with pytest.raises(ValueError, match=r"has 24 paths of ai_start, .* 12; allowed: the same"):
        paired_runs(static, tmp_path / "fewer", "ai_start")
    with pytest.raises(ValueError, match=r"agent=0: .* is a single-agent run; allowed: agent=None"):
        paired_runs(tmp_path / "fewer", tmp_path / "fewer", "ai_start", agent=0)
    with pytest.raises(ValueError, match=r"agent=2 is not an agent of .*; allowed: 0 to 1"):
        paired_runs(static, static, "ai_start", agent=2)
    with pytest.raises(ValueError, match=r"has no human_start; allowed: a start both runs"):
        paired_runs(static, tmp_path / "fewer", "human_start")
    with pytest.raises(ValueError, match=r"paths\.csv does not exist; allowed: a run folder "
                                         r"evaluated with eval\.save_paths=true"):
        read_paths(tmp_path)


def test_evaluate_writes_paths_csv_only_when_asked(tmp_path):
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        for name, save in (("off", "false"), ("on", "true")):
            cfg = compose(config_name="evaluate", overrides=[
                "policy=pure_ai", "eval.paths=8", "eval.progress=false",
                f"eval.save_paths={save}"])
            summary = evaluate(cfg, tmp_path / name)
    assert not (tmp_path / "off/paths.csv").exists()
    read = read_paths(tmp_path / "on")
    assert read["ai_start"]["agents"] is None
    assert read["ai_start"]["objective"].mean().item() == pytest.approx(
        summary["ai_start"]["objective"]["mean"], rel=1e-12)
