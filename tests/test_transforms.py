"""The filter-bank and policy-observation transforms, with the checks TorchRL applies to its own."""

from __future__ import annotations

import pytest
import torch
from helpers import constant_action
from tensordict import TensorDict
from torchrl.envs import Compose, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs, step_mdp

from oversight_rl.common.masks import rows_with_any
from oversight_rl.envs.transforms import HawkesFilterBank, PolicyObservation, filter_update
from oversight_rl.physics.params import ModelParams

RATES = torch.tensor(ModelParams().filter_rates)


def _policy(td):
    n = td.batch_size.numel()
    return td.set("action", constant_action(n, 0.5, 0.0, 0.0).reshape(*td.batch_size, 3))


def _brute_force(times: list[tuple[int, int, float]], n: int, t: float) -> torch.Tensor:
    """Z^{k,j}(t) = sum over type-j incidents s < t of exp(-beta_k (t - s))."""
    z = torch.zeros(n, 2, len(RATES), dtype=torch.float64)
    for path, channel, s in times:
        z[path, channel] += torch.exp(-RATES * (t - s))
    return z


def test_filter_bank_equals_brute_force_sum(make_env):
    env = TransformedEnv(make_env(batch_size=16, initial_regime=1, seed=4), HawkesFilterBank())
    td = env.reset()
    times = []
    for _ in range(60):
        td = env.step(_policy(td))
        nxt = td["next"]
        t = nxt["t"][0, 0].item()
        for path, channel, slot in nxt["incident_mask"].nonzero().tolist():
            times.append((path, channel, t - nxt["incident_ages"][path, channel, slot].item()))
        td = step_mdp(td)
    assert len(times) > 30
    torch.testing.assert_close(td["filters"], _brute_force(times, 16, t), rtol=1e-10, atol=1e-12)
    # the public bank, restricted to the active rates, is the simulator's own Markov state
    base = env.base_env
    active = torch.as_tensor(base.sim.kernel.active)
    torch.testing.assert_close(td["filters"][..., active], base.state.z, rtol=1e-10, atol=1e-12)


def test_disabled_filter_bank_is_zero_with_same_shape(make_env):
    env = TransformedEnv(make_env(batch_size=4, seed=4), HawkesFilterBank(enabled=False))
    td = env.rollout(40, _policy)
    assert td["next", "filters"].shape == (4, 40, 2, 20)
    assert (td["next", "filters"] == 0).all() and td["next", "incident_mask"].any()


def test_specs_standalone_compose_and_batched(make_env):
    check_env_specs(TransformedEnv(make_env(batch_size=5), HawkesFilterBank()))
    env = TransformedEnv(make_env(batch_size=5), Compose(HawkesFilterBank(), PolicyObservation()))
    check_env_specs(env)
    assert env.observation_spec["observation"].shape == (5, 46)


def test_serial_env_of_transformed_envs(make_env):
    """Batched twice ([2, 3]): the transform works on any leading batch shape."""
    env = SerialEnv(
        2,
        lambda: TransformedEnv(
            make_env(batch_size=3), Compose(HawkesFilterBank(), PolicyObservation())
        ),
    )
    check_env_specs(env)
    td = env.rollout(20, _policy)
    assert td["next", "observation"].shape == (2, 3, 20, 46)
    env.close()


def test_transform_on_serial_env(make_env):
    env = TransformedEnv(SerialEnv(2, lambda: make_env(batch_size=3)), HawkesFilterBank())
    check_env_specs(env)
    env.close()


def test_partial_reset_zeroes_only_reset_paths(make_env):
    env = TransformedEnv(make_env(batch_size=6, seed=2), HawkesFilterBank())
    td = env.reset()
    for _ in range(80):
        td = step_mdp(env.step(_policy(td)))
    assert (td["filters"].flatten(1).abs().sum(-1) > 0).all()
    before = td["filters"].clone()
    reset = torch.tensor([True, False, True, False, False, False])[:, None]
    out = env.reset(td.set("_reset", reset))
    assert (out["filters"][reset.squeeze(-1)] == 0).all()
    torch.testing.assert_close(out["filters"][~reset.squeeze(-1)], before[~reset.squeeze(-1)])


def test_standalone_step_and_errors():
    """Used without an environment: one recursion step from two tensordicts."""
    bank = HawkesFilterBank(rates=[0.5, 2.0])
    previous = TensorDict({"t": torch.zeros(2, 1), "filters": torch.ones(2, 2, 2)}, [2])
    ages = torch.tensor([[[0.01, 0.0], [0.0, 0.0]], [[0.0, 0.0], [0.02, 0.03]]])
    mask = torch.tensor([[[True, False], [False, False]], [[False, False], [True, True]]])
    nxt = TensorDict(
        {"t": torch.full((2, 1), 0.05), "incident_ages": ages, "incident_mask": mask}, [2]
    )
    out = bank._step(previous, nxt)["filters"]
    rates = torch.tensor([0.5, 2.0])
    expected = torch.exp(-rates * 0.05).expand(2, 2, 2).clone()
    expected[0, 0] += torch.exp(-rates * 0.01)
    expected[1, 1] += torch.exp(-rates * 0.02) + torch.exp(-rates * 0.03)
    torch.testing.assert_close(out, expected)
    with pytest.raises(RuntimeError, match="TransformedEnv"):
        bank(nxt)
    with pytest.raises(ValueError, match="rates"):
        HawkesFilterBank(rates=[0.5, -1.0])


def test_policy_observation_order(make_env):
    env = TransformedEnv(make_env(batch_size=8, initial_regime="split", seed=1),
                         Compose(HawkesFilterBank(), PolicyObservation()))
    td = env.reset()
    for _ in range(30):
        td = step_mdp(env.step(_policy(td)))
    obs = td["observation"]
    assert obs.shape == (8, 46)
    torch.testing.assert_close(obs[:, 0], td["t"][:, 0])
    torch.testing.assert_close(obs[:, 1], td["quality"][:, 0])
    torch.testing.assert_close(obs[:, 2], td["regime"][:, 0].to(obs.dtype))
    torch.testing.assert_close(obs[:, 3:23], td["filters"][:, 0])  # state channel first
    torch.testing.assert_close(obs[:, 23:43], td["filters"][:, 1])
    torch.testing.assert_close(obs[:, 43:45], td["incident_counts"])
    torch.testing.assert_close(obs[:, 45], td["recommendation"][:, 0])
    human = td["regime"][:, 0] == 0
    assert (obs[human, 45] == 0).all() and (obs[~human, 45] != 0).all()


def test_initial_regime_reaches_the_base_env_through_transforms(make_env):
    env = TransformedEnv(make_env(batch_size=4, initial_regime=1),
                         Compose(HawkesFilterBank(), PolicyObservation()))
    td = env.reset()
    td["initial_regime"] = torch.tensor([0, 1, 0, 1])[:, None]
    out = env.reset(td)
    assert out["regime"].squeeze(-1).tolist() == [0, 1, 0, 1]


@pytest.mark.parametrize("n", [1024, 4096])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_the_shared_decay_row_of_paths_in_lockstep_is_the_per_path_exp_bit_for_bit(n, dtype):
    """Paths in lockstep share one decay row: exactly the numbers of one exp per path (at the
    committed runs' batch sizes), and a batch whose paths elapsed different times keeps one
    exp per path."""
    rates = RATES.to(dtype)
    filters = torch.rand(n, 2, len(rates), dtype=dtype, generator=torch.Generator().manual_seed(0))
    no_incident = torch.zeros(n, 2, 8, dtype=torch.bool)
    ages = torch.zeros(n, 2, 8, dtype=dtype)
    for interval in (0.05, 0.1, 1 / 3):
        elapsed = torch.full((n, 1), interval, dtype=dtype)
        mixed = elapsed.clone()
        mixed[7] = 2 * interval
        for e in (elapsed, mixed):
            per_path = filters * torch.exp(-e[..., None] * rates)
            assert torch.equal(filter_update(filters, e, ages, no_incident, rates), per_path)


@pytest.mark.parametrize("slots", [1, 2, 3, 8])
def test_filter_update_with_incidents_matches_the_dense_sum_at_any_report_size(slots):
    """The sparse update (rows with an incident found by reading each row's mask as integer
    words) equals the dense sum over every slot, for report sizes whose rows are 2 to 16 bytes,
    and takes filters that are not contiguous."""
    g = torch.Generator().manual_seed(slots)
    n = 300
    mask = torch.rand(n, 2, slots, generator=g) < 0.05
    mask[5] = True  # a row full of incidents
    ages = torch.rand(n, 2, slots, generator=g, dtype=torch.float64) * 0.06
    elapsed = torch.full((n, 1), 0.0625, dtype=torch.float64)
    filters = torch.rand(n, len(RATES), 2, generator=g, dtype=torch.float64).transpose(1, 2)
    dense = filters * torch.exp(-elapsed[..., None] * RATES) + (
        mask[..., None] * torch.exp(-ages[..., None] * RATES)
    ).sum(-2)
    before = filters.clone()
    out = filter_update(filters, elapsed, ages, mask, RATES)
    torch.testing.assert_close(out, dense, rtol=1e-14, atol=1e-14)
    assert torch.equal(filters, before)  # the input is left as it was
    assert torch.equal(rows_with_any(mask), mask.flatten(1).any(1).nonzero().squeeze(1))


@pytest.mark.parametrize("width", [1, 3, 4, 6, 8, 16, 17])
def test_rows_with_any_is_the_row_wise_any(width):
    g = torch.Generator().manual_seed(width)
    mask = torch.rand(257, width, generator=g) < 0.1
    for m in (mask, mask.t().contiguous().t()):  # contiguous and not
        assert torch.equal(rows_with_any(m), m.any(1).nonzero().squeeze(1))
    assert rows_with_any(torch.zeros(5, width, dtype=torch.bool)).numel() == 0
