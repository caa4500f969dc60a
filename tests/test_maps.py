"""Delegation maps (oversight_rl.analysis.maps, python -m oversight_rl.maps).

Pins: the canonical histories give the filter bank, the intensities and the mean error computed
by hand; a constant policy's map is constant; the take-back and hand-back thresholds of
policies built to switch at known loads are those loads; the command writes its figures and
tables for a smoke checkpoint beside the committed oracle; bad settings are one clear message.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module

from oversight_rl.analysis.map_figures import plot_thresholds
from oversight_rl.analysis.maps import (
    NONE,
    MapConfig,
    canonical_history,
    delegation_map,
    load_states,
    map_states,
)
from oversight_rl.analysis.shortfall import LoadRecorder
from oversight_rl.app.store import register_configs
from oversight_rl.dgm.checkpoint import load_oracle
from oversight_rl.envs.factory import EnvSpec
from oversight_rl.evaluation.baselines import ConstantPolicy
from oversight_rl.evaluation.evaluator import Evaluator
from oversight_rl.maps import maps
from oversight_rl.physics.kernel import fit_kernel
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.regimes import AI
from oversight_rl.physics.simulator import Simulator
from oversight_rl.training.run import train

register_configs()
ROOT = Path(__file__).resolve().parents[1]
ORACLE = ROOT / "outputs" / "reports" / "oracle"


@pytest.fixture(scope="module")
def spec(recommender):
    return EnvSpec(ModelParams(), dtype=torch.float64, recommender=recommender)


def test_a_canonical_history_gives_the_filters_intensities_and_error_by_hand(spec):
    p = spec.params
    config = MapConfig(qualities=[0.5], loads=3, times=[4.0])
    states = load_states(spec, config)
    ages = np.array([0.25, 0.75])  # k = 2: two incidents of each type in the last time unit
    rates = np.arange(1, 21) * 0.25
    by_hand = np.exp(-np.outer(rates, ages)).sum(1)
    for channel in (0, 1):
        np.testing.assert_allclose(states.filters[2, channel].numpy(), by_hand, rtol=1e-12)
    kernel = fit_kernel(p)
    h = float((kernel.weights * by_hand).sum())  # H^S = H^A
    a = np.array(p.excitation_matrix)
    keep = 1.0 - p.ai_effort
    lam = [p.baseline_state + keep * (a[0, 0] + a[0, 1]) * h,
           p.baseline_action + keep * (a[1, 0] + a[1, 1]) * h]
    np.testing.assert_allclose(states.intensity_ai[2].numpy(), lam, rtol=1e-12)
    np.testing.assert_allclose(states.intensity_ai[0].numpy(), p.baseline, rtol=1e-12)
    mark = 0.5 * (p.action_mark_low + p.action_mark_high)
    error = -mark * np.exp(-p.error_reversion * ages).sum()
    assert states.error_jumps[2].item() == pytest.approx(error, rel=1e-12)
    assert states.loads.tolist() == [0, 1, 2, 3]
    # the observation a learned policy reads at (t, k = 2, X = 0.5) under the AI
    td = map_states(spec, config, states, 4.0, AI)
    obs = td["observation"][2]
    a_star = spec.recommender.action(torch.tensor([4.0], dtype=torch.float64),
                                     torch.tensor([0.5], dtype=torch.float64)).item()
    assert obs[:3].tolist() == [4.0, 0.5, 1.0]
    np.testing.assert_allclose(obs[3:43].numpy(), np.concatenate([by_hand, by_hand]), rtol=1e-12)
    assert obs[43:45].tolist() == [2.0, 2.0]
    assert obs[45].item() == pytest.approx(a_star + error, rel=1e-9)
    assert td["info", "recommendation_error"][2].item() == pytest.approx(error, rel=1e-12)
    # the canonical ages spread k incidents evenly over the window
    ages, mask = canonical_history(4, 2.0)
    assert ages[4, 1].tolist() == [0.25, 0.75, 1.25, 1.75] and int(mask[3].sum()) == 6


def test_the_map_of_a_constant_policy_is_constant(spec, tmp_path):
    config = MapConfig(qualities=[-1.0, 0.0, 2.0], loads=4, times=[1.0, 7.5])
    dmap = delegation_map(ConstantPolicy(0.3, 0.4, 1.0), spec, config)
    assert dmap.controls.shape == (2, 2, 5, 3, 3)
    expected = torch.tensor([0.3, 0.4, 1.0], dtype=torch.float64)
    assert torch.equal(dmap.controls, expected.expand_as(dmap.controls))
    rule = dmap.rule()  # nu = 1 > ln 2: likely everywhere
    assert rule["take_back"].eq(0).all() and rule["hand_back"].eq(4).all()
    rule = delegation_map(ConstantPolicy(0.3, 0.4, 0.5), spec, config).rule()  # 0.5 < ln 2
    assert rule["take_back"].eq(NONE).all() and rule["hand_back"].eq(NONE).all()
    for kind in ("take_back", "hand_back"):
        path = plot_thresholds({"constant": [("nu = 1", dmap, {})]}, kind, tmp_path / "t.png")
        assert path.stat().st_size > 0


class KnownLoadPolicy:
    """Takes back control once the rate-0.25 state filter passes 2.5 (k >= 3 of the canonical
    histories: 1.77 at k = 2, 2.65 at k = 3) and hands back while ``N^S`` is at most 5 where
    ``X < 1`` and at most 1 elsewhere."""

    filters = True

    def __call__(self, td):
        regime = td["regime"].squeeze(-1)
        take = td["filters"][:, 0, 0] > 2.5
        x, count = td["quality"].squeeze(-1), td["incident_counts"][:, 0]
        hand = count <= torch.where(x < 1.0, 5.0, 1.0)
        nu = torch.where(regime == AI, take, hand).to(x.dtype) * 4.0
        return td.set("action", torch.stack([0.5 + 0 * x, 0.5 + 0 * x, nu], -1))


def test_the_thresholds_of_a_policy_built_to_switch_at_known_loads_are_those_loads(spec):
    config = MapConfig(qualities=[0.0, 0.5, 1.0, 2.0], loads=8, times=[1.0, 4.0])
    rule = delegation_map(KnownLoadPolicy(), spec, config).rule()
    assert rule["take_back"].tolist() == [[3, 3, 3, 3]] * 2
    assert rule["hand_back"].tolist() == [[5, 5, 1, 1]] * 2


def test_bad_settings_are_one_clear_message():
    params = ModelParams()
    with pytest.raises(ValueError, match=r"maps.times contains 0.5; allowed: decision times"):
        MapConfig(times=[0.5]).check(params)
    with pytest.raises(ValueError, match=r"maps.switch_horizon=0.05 .* beyond nu_max = 4"):
        MapConfig(switch_horizon=0.05).check(params)
    with pytest.raises(ValueError, match=r"maps.qualities=\[1.0, 0.0\] is invalid"):
        MapConfig(qualities=[1.0, 0.0])
    with pytest.raises(ValueError, match=r"env.params.excitation_scale=1.5 \(oracle: 1.0\)"):
        load_oracle(str(ORACLE), ModelParams(excitation_scale=1.5))


def test_the_shortfall_table_says_no_paths_for_an_empty_load_bin():
    from oversight_rl.analysis.shortfall import NEVER, Shortfall
    from oversight_rl.maps import shortfall_table

    s = Shortfall("ai_start", torch.tensor([1.0, -2.0, -4.0]), torch.tensor([NEVER, 0, 0]),
                  torch.tensor([math.nan, 1.0, 2.0]), torch.ones(2, 2, dtype=torch.long),
                  torch.zeros(2, 2, dtype=torch.long), 0)
    rows = shortfall_table({"ai_start": s}).splitlines()[2:]  # all, never, k = 0, k = 1
    assert [r.split(" | ")[1:3] for r in rows] == [["all", "3"], ["never", "1"], ["0", "2"],
                                                   ["1", "0"]]
    assert "| +1.000 (one path: no interval) | +0.333 |" in rows[1]
    assert "| -3.000 [" in rows[2] and rows[3].endswith("| no paths | +0.000 |")
    assert "nan" not in "".join(rows)


def test_a_policy_setting_beyond_the_models_box_is_refused_before_any_map(tmp_path):
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        cfg = compose(config_name="maps", overrides=["policy=constant", "policy.switch_rate=9"])
    with pytest.raises(ValueError, match=r"policy.switch_rate=9.0 is out of range"):
        maps(cfg, tmp_path / "run")
    assert not (tmp_path / "run").exists()


SMOKE = ["experiment=smoke", "collector.envs=16", "algo.rollout_decisions=4",
         "collector.total_transitions=128", "eval.dev_interval=128", "eval.dev_paths=2",
         "eval.paths=2", "eval.progress=false", "algo.minibatch_size=32", "progress=false",
         "report.figures=false", "report.benchmarks=[]", "threads=1"]


def test_the_command_writes_maps_rule_and_shortfall_for_a_smoke_checkpoint(tmp_path):
    small = [f"checkpoint={tmp_path / 'train'}", "eval.paths=2", "eval.progress=false",
             "maps.qualities=[0,1.5]", "maps.loads=2", "maps.times=[1,7.5]"]
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        train(compose(config_name="train", overrides=SMOKE), tmp_path / "train")
        cfg = compose(config_name="maps", overrides=[*small, f"oracle={ORACLE}"])
        alone = compose(config_name="maps", overrides=small)
    maps(alone, tmp_path / "alone")  # no oracle: the maps and where the paths are
    with (tmp_path / "alone" / "loads.csv").open() as f:
        visits = list(csv.DictReader(f))
    for start in ("ai_start", "human_start"):  # every decision of the 2 paths, once
        assert sum(int(v["decisions"]) for v in visits if v["start"] == start) == 2 * 160
    assert len(list((tmp_path / "alone" / "figures").iterdir())) == 4
    run = tmp_path / "maps"
    summary = maps(cfg, run)
    assert sorted(summary) == ["ai_start", "human_start"]
    figures = {p.name for p in (run / "figures").iterdir()}
    assert figures == {"ai_switch_rate.png", "human_switch_rate.png", "human_action.png",
                       "human_effort.png", "shortfall.png"}
    with (run / "maps.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 2 * 2 * 3 * 2  # methods x times x regimes x k x X
    assert {r["method"] for r in rows} == {"Hawkes-PPO", "Oracle"}
    with (run / "rule.csv").open() as f:
        rule = list(csv.DictReader(f))
    assert len(rule) == 4 and "take_back agree" in rule[0]
    with (run / "shortfall.csv").open() as f:
        bins = list(csv.DictReader(f))
    for start in ("ai_start", "human_start"):  # every path in one bin, contributions add up
        every, *mine = [b for b in bins if b["start"] == start]
        assert every["disagreement_k"] == "all" and int(every["paths"]) == 2
        assert sum(int(b["paths"]) for b in mine) == 2
        total = sum(float(b["contribution"]) for b in mine)
        assert math.isclose(total, float(every["mean_difference"]), abs_tol=1e-9)
    assert (run / "table.md").read_text().startswith("Delegation maps: Hawkes-PPO beside Oracle")


class CountsPolicy:
    """An unfiltered policy (like PPO): refuses non-zero filters, acts on the observation."""

    filters = False
    starts = ("ai_start", "human_start")

    def __call__(self, td):
        obs = td["observation"]
        assert not bool(obs[:, 3:43].any()) and not bool(td["filters"].any())
        nu = 4.0 * torch.sigmoid(obs[:, 43] + obs[:, 44] - 2.0)  # switch as incidents pile up
        half = torch.full_like(nu, 0.5)
        return td.set("action", torch.stack([half, half, nu], -1))


def test_the_recorder_shows_an_unfiltered_policy_zero_filters_and_keeps_its_paths(spec):
    evaluator = Evaluator(spec, paths=4, seed=3, progress=False)
    own = Evaluator(spec, paths=4, seed=3, filters=False, progress=False).run(
        CountsPolicy(), starts=["ai_start"])
    loads = load_states(spec, MapConfig())
    recorder = LoadRecorder(CountsPolicy(), ConstantPolicy(0.5, 0.5, 4.0), loads,
                            Simulator(spec.params, spec.recommender, spec.dtype),
                            MapConfig().threshold)
    seen = evaluator.run(recorder, starts=["ai_start"])["ai_start"]
    assert torch.equal(seen["objective"], own["ai_start"]["objective"])
    assert int(recorder.decisions.sum()) == 4 * 160  # every decision binned once
    # the reference always makes a switch likely: a disagreement wherever the policy does not
    assert int(recorder.disagreements.sum()) > 0
