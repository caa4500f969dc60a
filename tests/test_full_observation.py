"""The full observation (env.observation=full): the public observation and what only the oracle
sees, the AI's error R and the raw recommendation in both regimes, column by column; a learner
trains on it, its checkpoint says so, and a policy is refused on an env of the other
observation (the evaluator, the maps, the command)."""

from __future__ import annotations

import pytest
import torch
from hydra import compose, initialize_config_module

from oversight_rl.analysis.maps import MapConfig, delegation_map
from oversight_rl.app.store import register_configs
from oversight_rl.envs.factory import EnvConfig, EnvSpec, make_env
from oversight_rl.evaluate import evaluate
from oversight_rl.evaluation.evaluator import Evaluator
from oversight_rl.physics.regimes import AI, HUMAN
from oversight_rl.runs.cli import one_line
from oversight_rl.train import train
from oversight_rl.training.checkpoint import load_policy

register_configs()

TINY = ["experiment=smoke", "collector.envs=16", "algo.rollout_decisions=4",
        "collector.total_transitions=128", "eval.dev_interval=128", "eval.dev_paths=8",
        "eval.paths=8", "eval.progress=false", "algo.minibatch_size=32", "progress=false",
        "report.figures=false", "report.benchmarks=[]", "threads=1"]


def test_full_observation_appends_the_error_and_the_raw_recommendation(recommender):
    """After a few random intervals from both regimes: the first 46 columns are the public
    observation, then R and a* + R, unmasked under the Human too."""
    envs = {o: make_env(EnvSpec(recommender=recommender, observation=o), 8, "split", seed=3)
            for o in ("public", "full")}
    tds = {o: env.reset() for o, env in envs.items()}
    g = torch.Generator().manual_seed(0)
    for _ in range(5):
        action = torch.rand(8, 3, generator=g) * torch.tensor([1.0, 1.0, 2.0])
        for o, env in envs.items():
            tds[o] = env.step_mdp(env.step(tds[o].set("action", action)))
    public, full = tds["public"]["observation"], tds["full"]["observation"]
    assert public.shape == (8, 46) and full.shape == (8, 48)
    assert torch.equal(full[:, :46], public)
    td = tds["full"]
    assert torch.equal(full[:, 46], td["info", "recommendation_error"][:, 0])
    assert torch.equal(full[:, 47], td["info", "raw_recommendation"][:, 0])
    regime = td["regime"][:, 0]
    assert bool((regime == HUMAN).any()) and bool((regime == AI).any())
    human = regime == HUMAN
    assert bool((full[human, 45] == 0).all()) and bool((full[human, 47] != 0).all())
    ai = regime == AI
    assert torch.equal(full[ai, 45], full[ai, 47])  # the masked one is the raw one under the AI


def test_a_policy_of_the_full_observation_is_refused_on_the_public_env(tmp_path, recommender):
    run = tmp_path / "run"
    train(_train(["env.observation=full"]), run)
    policy = load_policy(run)
    assert policy.observation == "full"
    with pytest.raises(ValueError, match=r"reads the full observation, the env gives the public "
                                         r"one; allowed: env\.observation=full"):
        Evaluator(EnvSpec(recommender=recommender), paths=8, progress=False).run(policy)
    with pytest.raises(ValueError, match=r"allowed: env\.observation=full"):
        delegation_map(policy, EnvSpec(recommender=recommender),
                       MapConfig(qualities=[0.0], loads=1, times=[4.0]))
    full = delegation_map(policy, EnvSpec(recommender=recommender, observation="full"),
                          MapConfig(qualities=[0.0], loads=1, times=[4.0]))
    assert bool(torch.isfinite(full.controls).all())
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        refused = compose(config_name="evaluate", overrides=[
            f"checkpoint={run}", "eval.paths=8", "eval.progress=false"])
        fits = compose(config_name="evaluate", overrides=[
            f"checkpoint={run}", "eval.paths=8", "eval.progress=false", "env.observation=full"])
    with pytest.raises(ValueError) as info:
        evaluate(refused, tmp_path / "refused")
    assert "allowed: env.observation=full" in one_line(info.value)
    assert evaluate(fits, tmp_path / "fits")["ai_start"]["objective"]["mean"] < 0


def test_bad_observation_settings_name_the_setting():
    with pytest.raises(ValueError, match=r"^env\.observation='all' is not supported; allowed: "
                                         r"\['full', 'public'\]"):
        EnvConfig(observation="all")
    with pytest.raises(ValueError, match=r"^env\.observation='full' is for one agent; allowed "
                                         r"with env\.agents=3: 'public'"):
        EnvConfig(agents=3, observation="full")


def _train(overrides):
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        return compose(config_name="train", overrides=[*TINY, *overrides])
