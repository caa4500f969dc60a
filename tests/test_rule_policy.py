"""The simple rule (oversight_rl.evaluation.rule), pinned by its definition on hand-built
observations: incidents counted in the window ending at the epoch, remembered across epochs
and forgotten at a new episode; the hand-back after a quiet spell; its settings refused by
name; and the command that evaluates it."""

from __future__ import annotations

import pytest
import torch
from hydra import compose, initialize_config_module
from tensordict import TensorDict

from oversight_rl.app.store import register_configs
from oversight_rl.evaluate import evaluate
from oversight_rl.evaluation.rule import RulePolicy
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.regimes import AI, HUMAN

register_configs()


def _obs(t, regime, ages=()):
    """One path's observation at epoch ``t``: the last interval's incidents ``(channel, age)``."""
    a = torch.zeros(1, 2, 8)
    mask = torch.zeros(1, 2, 8, dtype=torch.bool)
    for slot, (channel, age) in enumerate(ages):
        a[0, channel, slot], mask[0, channel, slot] = age, True
    return TensorDict({"t": torch.tensor([[t]]), "regime": torch.tensor([[regime]]),
                       "quality": torch.zeros(1, 1), "incident_ages": a, "incident_mask": mask},
                      batch_size=[1])


def _nu(policy, td):
    return policy(td)["action"][0, 2].item()


def test_take_back_counts_incidents_of_both_types_in_the_window():
    """Incidents at 1.2 (state) and 0.9 (action) seen at t = 2: the window (1, 2] holds one."""
    obs = _obs(2.0, AI, [(0, 0.8), (1, 1.1)])
    assert _nu(RulePolicy(take_back_at=1, window=1.0), obs) == 4.0
    assert _nu(RulePolicy(take_back_at=2, window=1.0), obs) == 0.0
    assert _nu(RulePolicy(take_back_at=2, window=1.2, switch_rate=2.5), obs) == 2.5


def test_incidents_are_remembered_across_epochs_and_forgotten_at_a_new_episode():
    rule = RulePolicy(take_back_at=1, window=1.0)
    assert _nu(rule, _obs(1.0, AI, [(0, 0.1)])) == 4.0   # an incident at 0.9
    assert _nu(rule, _obs(1.5, AI)) == 4.0                # still in (0.5, 1.5]
    assert _nu(rule, _obs(1.95, AI)) == 0.0               # out of (0.95, 1.95]
    assert _nu(rule, _obs(1.0, AI, [(1, 0.05)])) == 4.0
    assert _nu(rule, _obs(0.0, AI)) == 0.0                # t = 0: a new episode forgets


def test_hand_back_after_a_quiet_spell_with_the_fixed_controls():
    rule = RulePolicy(hand_back_after=1.0, action=0.6, effort=0.9)
    out = rule(_obs(1.0, HUMAN, [(0, 0.1)]))["action"][0]  # the last incident at 0.9
    assert out.tolist() == pytest.approx([0.6, 0.9, 0.0])
    assert _nu(rule, _obs(1.85, HUMAN)) == 0.0             # quiet for 0.95
    assert _nu(rule, _obs(1.95, HUMAN)) == 4.0             # quiet for 1.05
    fresh = RulePolicy(hand_back_after=1.0)                # never an incident: quiet since 0
    assert _nu(fresh, _obs(0.0, HUMAN)) == 0.0 and _nu(fresh, _obs(1.0, HUMAN)) == 4.0


@pytest.mark.parametrize(("settings", "message"), [
    ({"take_back_at": 0}, r"^policy\.take_back_at=0 is out of range; allowed: integers in \[1,"),
    ({"window": 0.0}, r"^policy\.window=0.0 is out of range; allowed: \(0.0, inf\)"),
    ({"hand_back_after": -1.0}, r"^policy\.hand_back_after=-1.0 is out of range"),
    ({"effort": -0.1}, r"^policy\.effort=-0.1 is out of range"),
])
def test_bad_settings_are_refused_by_name(settings, message):
    with pytest.raises(ValueError, match=message):
        RulePolicy(**settings)


def test_controls_outside_the_models_box_are_refused():
    with pytest.raises(ValueError, match=r"^policy\.switch_rate=5.0 is out of range; allowed: "
                                         r"\[0.0, 4.0\] \(env\.params\.switch_rate_max\)"):
        RulePolicy(switch_rate=5.0).check_params(ModelParams())


def test_evaluate_runs_the_rule(tmp_path):
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        cfg = compose(config_name="evaluate", overrides=[
            "policy=rule", "policy.take_back_at=1", "eval.paths=16", "eval.progress=false"])
    summary = evaluate(cfg, tmp_path / "run")
    assert summary["ai_start"]["human_time_pct"]["mean"] > 0.0
