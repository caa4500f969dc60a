"""Regime-routed networks, initialisation and the squashed-Gaussian policy (docs/model.md
section 7.1)."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torch import distributions as D
from torchrl.envs.utils import ExplorationType, set_exploration_type

from oversight_rl.models.actor_critic import (
    DeterministicPolicy,
    ModelConfig,
    controls_log_prob,
    latent_to_controls,
    make_actor,
    make_critic,
)
from oversight_rl.models.routed import RegimeRouted, orthogonal_mlp

HIGH = (1.0, 1.0, 4.0)
GAUSS = 0.5 * math.log(2 * math.pi * math.e)


def _batch(regimes, seed=0, obs_dim=46):
    g = torch.Generator().manual_seed(seed)
    regime = torch.tensor(regimes).reshape(-1, 1)
    obs = torch.randn(len(regimes), obs_dim, generator=g)
    return TensorDict(observation=obs, regime=regime, batch_size=[len(regimes)])


def _grads(module):
    return [None if p.grad is None else p.grad.clone() for p in module.parameters()]


@pytest.mark.parametrize("which", ["actor", "critic"])
def test_a_regime0_sample_changes_only_the_regime0_network_gradients(which):
    torch.manual_seed(0)
    if which == "actor":
        module, _ = make_actor(ModelConfig(), 46, HIGH)
        routed = module.module[0].module.routed

        def loss_of(td):
            dist = module.get_dist(td)
            return dist.log_prob(torch.zeros(td.shape[0], 3)).sum() + dist.entropy().sum()
    else:
        module = make_critic(ModelConfig(), 46)
        routed = module.module

        def loss_of(td):
            return module(td)["state_value"].square().sum()

    net0, net1 = routed.networks
    base = _batch([0, 1, 1, 0, 1, 0, 0, 1, 1, 1])
    extra = _batch([0], seed=1)
    grads = {}
    for name, td in (("base", base), ("more", torch.cat([base, extra]))):
        module.zero_grad(set_to_none=True)
        loss_of(td).backward()
        grads[name] = (_grads(net0), _grads(net1))
    for before, after in zip(grads["base"][1], grads["more"][1]):
        assert torch.equal(before, after)  # regime 1 untouched, bit for bit
    assert any(not torch.equal(b, a) for b, a in zip(grads["base"][0], grads["more"][0]))

    # a batch of regime-0 samples only never reaches the regime-1 network
    module.zero_grad(set_to_none=True)
    loss_of(_batch([0, 0, 0])).backward()
    assert all(p.grad is None for p in net1.parameters())
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in net0.parameters())


def test_routing_equals_each_network_on_its_rows_and_shares_nothing():
    torch.manual_seed(1)
    routed = RegimeRouted([orthogonal_mlp(5, 2, (8,)), orthogonal_mlp(5, 2, (8,))])
    x = torch.randn(4, 7, 5)
    regime = torch.randint(0, 2, (4, 7, 1))
    out = routed(x, regime)
    assert out.shape == (4, 7, 2)
    for r in (0, 1):
        rows = regime.squeeze(-1) == r
        torch.testing.assert_close(out[rows], routed.networks[r](x[rows]), rtol=1e-6, atol=1e-7)
    ids0 = {id(p) for p in routed.networks[0].parameters()}
    assert ids0.isdisjoint(id(p) for p in routed.networks[1].parameters())
    assert not torch.equal(routed.networks[0][0].weight, routed.networks[1][0].weight)


def test_routing_output_does_not_depend_on_how_many_rows_share_a_call():
    """To rounding: BLAS libraries block a product differently by its row count (and CPU)."""
    torch.manual_seed(2)
    routed = RegimeRouted([orthogonal_mlp(46, 6), orthogonal_mlp(46, 6)])
    x = torch.randn(300, 46)
    regime = torch.randint(0, 2, (300,))
    with torch.no_grad():
        full = routed(x, regime)
        for m in (1, 2, 3, 5, 7, 64, 129):
            torch.testing.assert_close(routed(x[:m], regime[:m]), full[:m], rtol=1e-5, atol=1e-7)
        assert torch.equal(routed(x, regime), full)  # the same call repeated: the same bits


def test_bad_regime_values_and_shapes_raise():
    routed = RegimeRouted([orthogonal_mlp(3, 1, (4,)), orthogonal_mlp(3, 1, (4,))])
    with pytest.raises(ValueError, match=r"regime values must lie in \[0, 1\]"):
        routed(torch.zeros(2, 3), torch.tensor([0, 2]))
    with pytest.raises(ValueError, match="regime has shape"):
        routed(torch.zeros(2, 3), torch.zeros(3, dtype=torch.long))


def test_initialisation_of_spec_section_7():
    torch.manual_seed(3)
    actor, policy = make_actor(ModelConfig(), 46, HIGH)
    routed = actor.module[0].module.routed
    for net in routed.networks:
        linears = [m for m in net.modules() if isinstance(m, torch.nn.Linear)]
        assert [tuple(lin.weight.shape) for lin in linears] == [(128, 46), (128, 128), (6, 128)]
        assert all(isinstance(m, torch.nn.SiLU) for m in net if not isinstance(m, torch.nn.Linear))
        w0, w1, w2 = (lin.weight.detach().double() for lin in linears)
        torch.testing.assert_close(
            w0.T @ w0, 2.0 * torch.eye(46, dtype=torch.float64), atol=1e-5, rtol=0
        )
        torch.testing.assert_close(
            w1 @ w1.T, 2.0 * torch.eye(128, dtype=torch.float64), atol=1e-5, rtol=0
        )
        torch.testing.assert_close(
            w2 @ w2.T, 1e-4 * torch.eye(6, dtype=torch.float64), atol=1e-9, rtol=0
        )
        bias = linears[-1].bias.detach()
        torch.testing.assert_close(bias[:3], torch.tensor([0.0, 0.0, math.atanh(-0.95)]))
        torch.testing.assert_close(bias[3:], torch.full((3,), -0.7))
    critic = make_critic(ModelConfig(), 46)
    for net in critic.module.networks:
        head = [m for m in net.modules() if isinstance(m, torch.nn.Linear)][-1]
        assert head.weight.shape == (1, 128)
        torch.testing.assert_close(head.weight.norm().item(), 1.0, rtol=1e-5, atol=0)

    td = _batch([0, 1, 0, 1])
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        out = policy(td.clone())
    # small output gain: the mean controls start near (0.5, 0.5, 0.1), the std near exp(-0.7)
    torch.testing.assert_close(
        out["action"], torch.tensor([0.5, 0.5, 0.1]).expand(4, 3), atol=0.05, rtol=0
    )
    torch.testing.assert_close(out["scale"], torch.full((4, 3), math.exp(-0.7)), rtol=0.05, atol=0)
    torch.testing.assert_close(out["latent"], out["loc"], rtol=0, atol=0)  # deterministic = mean


def test_controls_stay_in_the_box_and_log_prob_includes_the_tanh_jacobian():
    high = torch.tensor(HIGH)
    extreme = torch.tensor([[-40.0, 40.0, 40.0], [40.0, -40.0, -40.0]])
    u = latent_to_controls(extreme, high)
    assert (u >= 0).all() and (u <= high).all() and u.max() == 4.0

    loc, scale = torch.tensor([0.3, -0.5, -1.8]), torch.tensor([0.5, 0.8, 0.4])
    latent = loc + scale * torch.tensor([[0.4, -1.1, 0.9], [-0.2, 0.7, -1.5]])
    gaussian = D.Independent(D.Normal(loc.double(), scale.double()), 1)
    squashed = D.TransformedDistribution(
        gaussian, [D.TanhTransform(), D.AffineTransform(high.double() / 2, high.double() / 2)]
    )
    expected = squashed.log_prob(latent_to_controls(latent.double(), high.double()))
    got = controls_log_prob(latent.double(), gaussian.log_prob(latent.double()), high.double())
    torch.testing.assert_close(got, expected, rtol=1e-9, atol=1e-9)


def test_log_std_is_clipped_and_deterministic_policy_wraps_the_mean():
    torch.manual_seed(4)
    actor, module = make_actor(ModelConfig(), 46, HIGH)
    head = [
        m
        for m in actor.module[0].module.routed.networks[1].modules()
        if isinstance(m, torch.nn.Linear)
    ][-1]
    with torch.no_grad():
        head.bias[3:] = -20.0
    td = _batch([1, 1])
    assert torch.equal(actor.get_dist(td).base_dist.scale, torch.full((2, 3), math.exp(-5.0)))
    policy = DeterministicPolicy(module, filters=False, name="PPO")
    out = policy(td.clone())
    assert torch.equal(out["action"], latent_to_controls(out["loc"], torch.tensor(HIGH)))
    assert repr(policy) == "PPO" and policy.filters is False
    with pytest.raises(ValueError, match="trained without the Hawkes filter bank"):
        policy(td.clone().set("filters", torch.ones(2, 2, 20)))
    policy(td.clone().set("filters", torch.zeros(2, 2, 20)))  # zero filters are fine
    assert set(policy.starts) == {"ai_start", "human_start"}


def test_bad_model_config_names_the_field():
    with pytest.raises(
        ValueError, match=r"model.switch_rate_init=5.0 is out of range; allowed: \(0, 4\)"
    ):
        make_actor(ModelConfig(switch_rate_init=5.0), 46, HIGH)
    with pytest.raises(ValueError, match="model.activation"):
        make_actor(ModelConfig(activation="gelu2"), 46, HIGH)
    with pytest.raises(ValueError, match="model.log_std_min"):
        make_actor(ModelConfig(log_std_min=2.0), 46, HIGH)
