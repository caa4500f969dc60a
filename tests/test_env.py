"""The TorchRL environment: specs, common random numbers, determinism, bounds, bad input."""

from __future__ import annotations

import pytest
import torch
from helpers import constant_action, run_constant
from torchrl.envs.utils import check_env_specs

from oversight_rl.envs import TurbulentOversightEnv
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.regimes import AI, HUMAN
from oversight_rl.physics.simulator import Simulator


def test_check_env_specs(make_env):
    check_env_specs(make_env(batch_size=6, initial_regime="split", dtype=torch.float32))
    check_env_specs(make_env(batch_size=3, initial_regime=HUMAN, dtype=torch.float64))


def test_rollout_shapes_and_terminal_step(make_env):
    env = make_env(ModelParams(horizon=0.5), batch_size=4, initial_regime=AI)
    td = env.rollout(100, lambda td: td.set("action", constant_action(4, 0.5, 0.5, 0.0)))
    assert td.batch_size == torch.Size([4, 10])  # stops at the horizon: 0.5 / 0.05 decisions
    assert td["next", "done"][:, -1].all() and not td["next", "done"][:, :-1].any()
    torch.testing.assert_close(
        td["next", "reward"].squeeze(-1), td["next", "info", "reward_components"].sum(-1)
    )


def _record_candidates(monkeypatch):
    """Capture every interval's incident candidates (path, channel, acceptance, age, mark)."""
    seen = []
    original = Simulator._candidates

    def spy(self, state, noise):
        cand = original(self, state, noise)
        seen.append((cand.path, cand.channel, cand.threshold, cand.age, cand.jump))
        return cand

    monkeypatch.setattr(Simulator, "_candidates", spy)
    return seen


def test_common_random_numbers_across_policies(make_env, monkeypatch):
    """Two different policies on the same seed see identical candidate streams."""
    seen = _record_candidates(monkeypatch)
    env = make_env(batch_size=64, initial_regime="split", seed=7)
    state_a, _ = run_constant(env, 0.2, 0.1, 0.0, steps=40)
    first = list(seen)
    seen.clear()
    env.set_seed(7)
    state_b, _ = run_constant(env, 0.9, 0.9, 3.0, steps=40)
    assert len(first) == len(seen) == 40
    for one, two in zip(first, seen):
        for x, y in zip(one, two):
            assert torch.equal(x, y)
    # ... while the paths themselves differ (the policies do matter)
    assert not torch.equal(state_a.x, state_b.x)


def test_noise_depends_on_path_id_not_on_batch(make_env):
    """Path ids 5 and 9 follow the same trajectory alone or inside a larger batch.

    The draws are bit-identical (counter-based hashing of the path id); the float arithmetic
    of a trajectory may differ in the last bit with the batch size (vectorised kernels treat the
    tail of a row differently on different CPUs), so the path is compared to rounding and the
    discrete events (incident counts, regimes, the invalid flag) exactly.
    """
    big = make_env(batch_size=16, initial_regime=AI, seed=3)
    small = make_env(batch_size=2, initial_regime=AI, seed=3, path_ids=torch.tensor([5, 9]))
    state_big, out_big = run_constant(big, 0.5, 0.5, 0.5)
    state_small, out_small = run_constant(small, 0.5, 0.5, 0.5)
    assert torch.equal(state_small.key, state_big.key[[5, 9]])  # the noise streams themselves
    torch.testing.assert_close(state_small.x, state_big.x[[5, 9]], rtol=1e-9, atol=1e-12)
    torch.testing.assert_close(state_small.qv, state_big.qv[[5, 9]], rtol=1e-9, atol=1e-12)
    assert torch.equal(state_small.counts, state_big.counts[[5, 9]])
    assert state_small.counts.sum() > 0  # incidents happened: the comparison has teeth
    for one, two in zip(out_small, out_big):  # same switch times, same incident report
        assert torch.equal(one.switches, two.switches[[5, 9]])
        assert torch.equal(one.incident_mask, two.incident_mask[[5, 9]])
    assert torch.equal(state_small.regime, state_big.regime[[5, 9]])
    assert torch.equal(state_small.invalid, state_big.invalid[[5, 9]])


def test_state_round_trip_continues_bit_for_bit(make_env):
    """get_state mid-episode, set_state into a fresh env (other seed), continue: the same bits
    as the uninterrupted env (the same calls on the same machine)."""
    whole = make_env(batch_size=8, initial_regime="split", seed=4)
    td = whole.reset()
    action = constant_action(8, 0.4, 0.6, 1.5)
    for _ in range(7):
        td = whole.step(td.set("action", action))["next"]
    saved = whole.get_state()
    fresh = make_env(batch_size=8, initial_regime=AI, seed=99)
    fresh.set_state(saved)
    assert fresh.seed == 4 and torch.equal(fresh.initial_regime, whole.initial_regime)
    resumed = td.clone()
    for _ in range(10):
        td = whole.step(td.set("action", action))["next"]
        resumed = fresh.step(resumed.set("action", action))["next"]
    for name in ("x", "r", "z", "qv", "counts", "regime", "key", "microstep"):
        assert torch.equal(getattr(whole.state, name), getattr(fresh.state, name)), name
    assert torch.equal(td["quality"], resumed["quality"])
    # a reset after the restore starts the same next episode as the original would
    assert torch.equal(whole.reset().get("quality"), fresh.reset().get("quality"))
    assert torch.equal(whole.state.key, fresh.state.key)
    with pytest.raises(ValueError, match="batch_size must match"):
        make_env(batch_size=4).set_state(saved)


def test_same_seed_same_bits_and_new_episode_new_noise(make_env):
    env = make_env(batch_size=32, initial_regime="split", seed=1)
    first, _ = run_constant(env, 0.5, 0.5, 1.0)
    env.set_seed(1)
    second, _ = run_constant(env, 0.5, 0.5, 1.0)
    for name in ("x", "r", "qv", "counts", "regime"):
        assert torch.equal(getattr(first, name), getattr(second, name)), name
    third, _ = run_constant(env, 0.5, 0.5, 1.0)  # next episode: fresh streams
    assert not torch.equal(first.x, third.x)
    env.set_seed(2)
    fourth, _ = run_constant(env, 0.5, 0.5, 1.0)
    assert not torch.equal(first.x, fourth.x)


def test_partial_reset_restores_assigned_start(make_env):
    env = make_env(ModelParams(horizon=0.5), batch_size=4, initial_regime="split", seed=0)
    td = env.reset()
    td["action"] = constant_action(4, 0.5, 0.5, 4.0)
    for _ in range(5):
        td = env.step(td)["next"].set("action", td["action"])
    before = env.state
    reset = torch.tensor([True, False, True, False])[:, None]
    td.set("_reset", reset)
    out = env.reset(td)
    after = env.state
    assert torch.equal(after.regime[[0, 2]], torch.tensor([HUMAN, AI]))
    assert (after.microstep[[0, 2]] == 0).all() and (after.x[[0, 2]] == 0).all()
    assert torch.equal(after.x[[1, 3]], before.x[[1, 3]])
    assert torch.equal(after.microstep[[1, 3]], before.microstep[[1, 3]])
    assert (out["t"][[0, 2]] == 0).all()
    # the reset paths start their next episode: fresh noise keys
    assert not torch.equal(after.key[[0, 2]], before.key[[0, 2]])


def test_reset_input_reassigns_initial_regime(make_env):
    env = make_env(batch_size=4, initial_regime=AI)
    env.reset()
    td = env.reset(env.reset().set("initial_regime", torch.tensor([0, 1, 0, 1])[:, None]))
    assert td["regime"].squeeze(-1).tolist() == [0, 1, 0, 1]
    assert env.reset()["regime"].squeeze(-1).tolist() == [0, 1, 0, 1]  # kept as the assignment


def test_thinning_bound_violation_is_flagged_and_counted(make_env):
    """Excitation far beyond stability drives lambda above 32: flagged, never clipped."""
    env = make_env(
        ModelParams(excitation_scale=12.0, allow_explosive=True),
        batch_size=64, initial_regime=AI, seed=0,
    )
    state, _ = run_constant(env, 0.5, 0.0, 0.0)
    assert state.invalid.any()
    assert state.invalid.sum() < 64 or state.counts.max() > 32


def test_candidate_capacity_violation_is_flagged(make_env):
    """With room for one candidate per channel and microstep, paths that draw two are flagged."""
    env = make_env(ModelParams(candidate_capacity=1), batch_size=256, initial_regime=AI, seed=0)
    state, _ = run_constant(env, 0.5, 0.0, 0.0, steps=10)
    # P(at least one of 2 x 50 Poisson(0.32) counts exceeds 1) ~ 0.98 per path
    assert state.invalid.float().mean() > 0.9


def test_out_of_box_action_raises(make_env):
    env = make_env(batch_size=3)
    td = env.reset()
    for bad, name in (([0.5, 0.5, 4.5], "switching intensity"), ([-0.1, 0.5, 0.0], "action a"),
                      ([0.5, float("nan"), 0.0], "effort"),
                      ([0.5, 0.5, float("inf")], "switching intensity"),
                      ([float("-inf"), 0.5, 0.0], "action a")):
        td["action"] = torch.tensor([bad, [0.5, 0.5, 0.0], [0.5, 0.5, 0.0]], dtype=env.dtype)
        with pytest.raises(ValueError, match=name):
            env.step(td)


def test_one_bad_action_in_a_large_batch_is_found(make_env):
    """The box check reads each column's extremes in one vectorised pass: a single NaN or
    out-of-box value deep inside a batch still raises."""
    env = make_env(batch_size=1000)
    td = env.reset()
    for column, value in ((1, float("nan")), (2, 4.0001), (0, -1e-7), (0, float("nan"))):
        action = torch.full((1000, 3), 0.5, dtype=env.dtype)
        action[517, column] = value
        td["action"] = action
        with pytest.raises(ValueError, match=rf"component {column} .* on 1 path"):
            env.step(td)


def test_bool_and_integer_actions_are_refused_naming_the_dtype(make_env):
    env = make_env(batch_size=2)
    td = env.reset()
    for dtype in (torch.bool, torch.int64, torch.int32):
        td["action"] = torch.zeros(2, 3, dtype=dtype)
        with pytest.raises(TypeError, match=rf"dtype {dtype}.*floating-point"):
            env.step(td)
    td["action"] = torch.zeros(2, 3, dtype=torch.float32)  # another floating dtype is cast
    assert env.step(td)["next", "reward"].dtype == env.dtype


def test_an_action_that_requires_grad_is_detached(make_env):
    env = make_env(batch_size=2)
    td = env.reset()
    action = constant_action(2, 0.5, 0.5, 0.1).requires_grad_()
    td["action"] = action
    out = env.step(td)
    assert not out["next", "reward"].requires_grad
    reference = make_env(batch_size=2)
    ref = reference.reset().set("action", constant_action(2, 0.5, 0.5, 0.1))
    torch.testing.assert_close(out["next", "reward"], reference.step(ref)["next", "reward"])


def test_out_of_box_message_shows_the_excess(make_env):
    env = make_env(batch_size=1, dtype=torch.float32)
    td = env.reset()
    td["action"] = torch.tensor([[0.5, 1.0000001, 0.0]], dtype=torch.float32)
    with pytest.raises(ValueError, match=r"e\.g\. 1\.0000001"):
        env.step(td)


def test_step_after_horizon_raises(make_env):
    env = make_env(ModelParams(horizon=0.1), batch_size=2)
    td = env.reset().set("action", constant_action(2, 0.5, 0.5, 0.0))
    td = env.step(td)["next"].set("action", td["action"])
    td = env.step(td)["next"].set("action", td["action"])
    assert td["done"].all()
    with pytest.raises(RuntimeError, match="horizon"):
        env.step(td)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("delta", -0.1, "delta"),
        ("microstep", 0.03, "microstep"),
        ("horizon", 8.01, "horizon"),
        ("state_mark_high", 0.05, "state_mark_high"),
        ("switch_rate_max", 5.0, "switch_rate_max"),
        ("ai_effort", 1.5, "ai_effort"),
        ("candidate_capacity", 0, "candidate_capacity"),
        ("excitation_scale", float("nan"), "excitation_scale"),
    ],
)
def test_bad_parameters_raise_naming_the_field(field, value, message):
    with pytest.raises(ValueError, match=message):
        ModelParams(**{field: value})


def test_bad_env_arguments(make_env):
    with pytest.raises(ValueError, match="initial_regime"):
        make_env(batch_size=2, initial_regime=3)
    with pytest.raises(ValueError, match="batch_size"):
        make_env(batch_size=0)
    with pytest.raises(ValueError, match="dtype"):
        make_env(batch_size=2, dtype=torch.float16)


def test_recommender_of_other_parameters_is_refused(recommender):
    with pytest.raises(ValueError, match="recommender was solved for other parameters"):
        TurbulentOversightEnv(ModelParams(horizon=0.5), recommender=recommender)
