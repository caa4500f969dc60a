"""The gated DGM network, the terminal-condition ansatz, the collocation distributions and the
training schedule."""

from __future__ import annotations

import copy
import math

import pytest
import torch
from helpers import Z_TEST, assert_mean_close

from oversight_rl.common.schedule import cosine_factor
from oversight_rl.dgm.collocation import CollocationConfig, CollocationSampler
from oversight_rl.dgm.hjb import PureHumanHJB
from oversight_rl.dgm.network import DGMNet, DGMValue
from oversight_rl.dgm.train import TrainConfig, train
from oversight_rl.physics.params import ModelParams

F64 = torch.float64


def perturbed(module: torch.nn.Module, seed: int = 0) -> torch.nn.Module:
    """Random weights everywhere (the output layer starts at zero)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.copy_(0.5 * torch.randn(p.shape, generator=g, dtype=p.dtype))
    return module


def test_dgm_net_is_the_gated_architecture():
    """Forward pass equals the Sirignano-Spiliopoulos equations written out by hand."""
    net = perturbed(DGMNet(5, width=7, depth=2).double())
    s = torch.randn(11, 5, dtype=F64)
    state = torch.tanh(net.input_layer(s))
    for block in net.blocks:
        u = list(zip(block.input_gates.weight.split(7), block.input_gates.bias.split(7)))
        wz, wg, wr = block.state_gates.weight.split(7)
        z = torch.tanh(s @ u[0][0].T + u[0][1] + state @ wz.T)
        g = torch.tanh(s @ u[1][0].T + u[1][1] + state @ wg.T)
        r = torch.tanh(s @ u[2][0].T + u[2][1] + state @ wr.T)
        h = torch.tanh(s @ u[3][0].T + u[3][1] + (state * r) @ block.state_h.weight.T)
        state = (1 - g) * h + z * state
    expected = state @ net.output_layer.weight[0] + net.output_layer.bias[0]
    torch.testing.assert_close(net(s), expected)
    assert sum(p.numel() for p in DGMNet(15, 64, 1).parameters()) == (
        15 * 64 + 64 + 15 * 256 + 256 + 64 * 192 + 64 * 64 + 64 + 1
    )


def test_terminal_condition_is_exact_and_offset_is_the_rate():
    p = ModelParams()
    v = perturbed(DGMValue(p, 6, width=9, depth=1, offset=-8.0).double(), seed=3)
    s = torch.randn(20, 6, dtype=F64) * 3
    s[:, 0] = p.horizon
    torch.testing.assert_close(v(s), p.terminal_reward(s[:, 1]), rtol=0, atol=0)
    fresh = DGMValue(p, 6, width=9, offset=-8.0).double()  # F = 0 at initialisation
    s[:, 0] = 2.0
    torch.testing.assert_close(fresh(s), p.terminal_reward(s[:, 1]) - 8.0 * 6.0)


def test_network_rejects_bad_shapes():
    with pytest.raises(ValueError, match="input features"):
        DGMNet(4)(torch.zeros(3, 5))
    with pytest.raises(ValueError, match=">= 1"):
        DGMNet(4, width=0)
    with pytest.raises(ValueError, match="at least"):
        DGMValue(ModelParams(), 1)


def test_schedule_and_curriculum_are_the_spec_formulas():
    for n in (0, 1234, 3000, 6000):
        assert cosine_factor(n, 0, 6000, 0.1) == pytest.approx(
            0.1 + 0.45 * (1 + math.cos(math.pi * n / 6000))
        )
    sampler = CollocationSampler(ModelParams(), torch.tensor([0.25]))
    for n in (0, 700, 2099, 2100, 5000):
        assert sampler.horizon(n, 6000) == pytest.approx(min(8.0, 0.5 + 7.5 * n / 2100))
    with pytest.raises(ValueError, match="updates"):
        TrainConfig(updates=0)
    with pytest.raises(ValueError, match="left_end_fraction"):
        CollocationConfig(left_end_fraction=1.5)


def test_collocation_is_seeded_and_respects_the_time_window():
    sampler = CollocationSampler(ModelParams(), torch.tensor([0.25, 1.0, 5.0]))
    a = sampler.sample(4000, 3.0, torch.Generator().manual_seed(1))
    b = sampler.sample(4000, 3.0, torch.Generator().manual_seed(1))
    for name in ("t", "x", "z", "zeta"):
        assert torch.equal(getattr(a, name), getattr(b, name))
    assert bool((a.t >= 5.0).all()) and bool((a.t <= 8.0).all())
    left = (a.t == 5.0).double()  # 12% at the left end (plus a null set of uniform draws)
    assert_mean_close(left, 0.12, what="left-end fraction")
    empty = (a.z.sum((1, 2)) == 0).double()  # 15% zeroed + histories without incidents
    assert float(empty.mean()) >= 0.15 - Z_TEST * math.sqrt(0.15 * 0.85 / 4000)


def test_collocation_moments_match_their_formulas():
    """At a fixed time, without the mixtures: E z^k = E[rate] t E[e^{-beta_k U t}],
    E x = d (1 - e^{-delta t}), Var x = s^2 t, E zeta = -m_A E[rate] (1 - e^{-2 t}) / 2."""
    p = ModelParams()
    t0 = 3.0
    rates = torch.tensor([0.25, 1.0, 5.0], dtype=F64)
    plain = CollocationConfig(squared_age_fraction=0.0, zero_filter_fraction=0.0,
                              project_wide_fraction=0.0, error_wide_fraction=0.0,
                              left_end_fraction=1.0, project_drift=2.5, project_spread=0.6)
    sampler = CollocationSampler(p, rates, plain, with_error=True, dtype=F64)
    pts = sampler.sample(40000, p.horizon - t0, torch.Generator().manual_seed(2))
    assert bool((pts.t == t0).all())
    mean_rate = 0.5 * (0.15 + 1.25)  # the cap of 32 incidents is ~20 sd above the mean here
    for k, beta in enumerate(rates.tolist()):
        expected = mean_rate * (1 - math.exp(-beta * t0)) / beta
        assert_mean_close(pts.z[:, 0, k], expected, what=f"state filter beta={beta}")
        assert_mean_close(pts.z[:, 1, k], expected, what=f"action filter beta={beta}")
    assert_mean_close(pts.x, 2.5 * (1 - math.exp(-0.18 * t0)), what="project mean")
    centred = (pts.x - 2.5 * (1 - math.exp(-0.18 * t0))) ** 2
    assert_mean_close(centred, 0.36 * t0, what="project variance")
    assert_mean_close(pts.zeta, -0.6 * mean_rate * (1 - math.exp(-2 * t0)) / 2, what="error mean")


def test_training_keeps_the_best_development_checkpoint():
    """The development callback sees the current networks; the best score's weights are
    loaded at the end; a nan score is never selected."""
    p = ModelParams()
    hjb = PureHumanHJB(p)
    values = torch.nn.ModuleList([DGMValue(p, hjb.in_features, width=4, offset=-12.0)])
    sampler = CollocationSampler(p, hjb.rates, with_error=False)
    scores = iter([-3.0, -1.0, float("nan"), -2.0])
    seen = []

    def dev():
        seen.append(copy.deepcopy(values.state_dict()))
        return {"human_start": next(scores)}

    result = train(hjb, values, sampler, TrainConfig(updates=8, batch_size=8, dev_interval=2,
                                                      progress=False), dev)
    assert [row["update"] for row in result.dev] == [2, 4, 6, 8]
    assert result.best_update == 4 and result.best_score == -1.0
    for key, tensor in values.state_dict().items():
        assert torch.equal(tensor, seen[1][key])
    output = "0.net.output_layer.weight"
    assert not torch.equal(seen[1][output], seen[3][output])
    assert len(result.curve) == 8 and result.seconds_per_update > 0

    with pytest.warns(RuntimeWarning, match="finite"):
        result = train(hjb, values, sampler, TrainConfig(updates=2, batch_size=8, dev_interval=1,
                                                          progress=False),
                       lambda: {"human_start": float("nan")})
    assert result.best_update == 2
