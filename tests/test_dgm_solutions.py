"""Short DGM solves against references: the finite-difference solver without excitation, and
the deployed greedy policies against the simple benchmarks on shared paths."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from oversight_rl.dgm.checkpoint import NetworkSpec, build_hjb, build_values
from oversight_rl.dgm.collocation import CollocationConfig, CollocationSampler
from oversight_rl.dgm.greedy import GreedyHJBPolicy
from oversight_rl.dgm.hjb import PureHumanHJB, StatePoints
from oversight_rl.dgm.train import TrainConfig, train
from oversight_rl.envs.factory import EnvSpec, make_env
from oversight_rl.evaluation.baselines import ConstantPolicy, PureAIPolicy
from oversight_rl.evaluation.evaluator import Evaluator, paired_contrast
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.recommender import solve_hjb
from oversight_rl.physics.regimes import AI, HUMAN

HUMAN_COLLOCATION = CollocationConfig(project_drift=2.5, project_spread=0.6)


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """Training steps are many small ops: on a shared 2-core machine two intra-op threads
    slow them down by an order of magnitude when the other core is busy."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


def short_solve(hjb, width: int, updates: int, batch: int, collocation: CollocationConfig,
                offset: float | None = None, seed: int = 0):
    torch.manual_seed(seed)
    spec = NetworkSpec("test", width, 1, hjb.offset if offset is None else offset)
    values = build_values(hjb, spec)
    sampler = CollocationSampler(hjb.params, hjb.rates, collocation, hjb.with_error)
    train(hjb, values, sampler, TrainConfig(updates=updates, batch_size=batch, seed=seed,
                                            progress=False))
    return values


def test_without_excitation_dgm_matches_the_finite_difference_solution():
    """With A = 0, mu_S = 0 and gamma = 0 the fixed-Human problem loses the filters, the jumps
    of X and the turbulence: it is the 1-D HJB of the recommender with the human's costs
    (k_AI -> k0; ka = 1, the recommender's coefficient of a^2). Effort buys nothing, so e* = 0,
    and W must not depend on z (action incidents still move the filters).

    Tolerances: 1% of |W(0, 0)| ~ 30 for the value and 0.06 RMS for the action, on
    x in [-1, 3] where the collocation is dense; 1,000 updates at batch 256 and width 32 reach
    about half of that (the finite-difference error, O(dt + dx^2) ~ 1e-3, is negligible).
    """
    p = ModelParams(excitation_scale=0.0, baseline_state=0.0, gamma0=0.0, gamma1=0.0,
                    human_action_cost=1.0)
    fd = solve_hjb(dataclasses.replace(p, ai_fixed_cost=p.human_fixed_cost), dx=0.02, dt=0.02,
                   x_out=4.0, dt_out=0.1)
    hjb = PureHumanHJB(p)
    values = short_solve(hjb, width=32, updates=1000, batch=256, collocation=HUMAN_COLLOCATION,
                         offset=-4.0)
    x_grid = torch.as_tensor(fd.x_grid)
    window = (x_grid >= -1) & (x_grid <= 3)
    x = x_grid[window].float()
    scale = abs(float(fd.value[0][len(fd.x_grid) // 2]))
    for row in (0, 40, 70):  # t = 0, 4, 7
        v_fd = torch.as_tensor(fd.value[row][window.numpy()]).float()
        a_fd = torch.as_tensor(fd.action[row][window.numpy()]).float()
        for z in (0.0, 1.0):
            pts = StatePoints(torch.full_like(x, fd.t_grid[row]), x,
                              torch.full((len(x), 2, hjb.n_filters), z))
            loc = hjb.local(list(values), pts, create_graph=False)[HUMAN].detach()
            c = hjb.greedy_controls(HUMAN, loc)
            err = (loc.value - v_fd).abs().max().item()
            assert err <= 0.01 * scale, f"t={fd.t_grid[row]}, z={z}: max |W - W_fd| = {err:.3f}"
            rms = (c.action - a_fd).square().mean().sqrt().item()
            assert rms <= 0.06, f"t={fd.t_grid[row]}, z={z}: action RMS error {rms:.3f}"
            assert bool((c.effort == 0).all())


@pytest.fixture(scope="module")
def evaluator(recommender):
    return Evaluator(EnvSpec(recommender=recommender), paths=256, seed=11, progress=False)


def test_deployed_pure_human_beats_constant_human_policies(evaluator):
    """The greedy policy of a short solve (500 updates) against constant controls, paired on
    the same paths: never worse (upper 90% bound >= 0), and in fact clearly better."""
    hjb = PureHumanHJB(ModelParams())
    values = short_solve(hjb, width=32, updates=500, batch=256, collocation=HUMAN_COLLOCATION)
    policy = GreedyHJBPolicy(hjb, values)
    records = evaluator.run(policy)
    assert list(records) == ["human_start"]
    assert float(records["human_start"]["switches"].max()) == 0.0
    for constant in (ConstantPolicy(0.35, 0.45, 0.0), ConstantPolicy(0.5, 0.5, 0.0)):
        contrast = paired_contrast(records, evaluator.run(constant))["human_start"]
        assert contrast["ci_high"] >= 0, f"worse than {constant}: {contrast}"
        assert contrast["ci_low"] > 0, f"not better than {constant}: {contrast}"


def test_deployed_oracle_is_not_worse_than_pure_ai(evaluator, recommender):
    """The oracle (short solve, 500 updates) against pure AI from the AI start, paired."""
    hjb = build_hjb("oracle", ModelParams(), recommender)
    values = short_solve(hjb, width=32, updates=500, batch=256, collocation=CollocationConfig())
    records = evaluator.run(GreedyHJBPolicy(hjb, values))
    assert set(records) == {"ai_start", "human_start"}
    contrast = paired_contrast(records, evaluator.run(PureAIPolicy()))["ai_start"]
    assert contrast["ci_high"] >= 0, f"oracle worse than pure AI: {contrast}"


@pytest.mark.parametrize("benchmark", ["pure_human", "oracle"])
def test_policy_reads_the_state_it_is_entitled_to(recommender, benchmark):
    """Actions equal the greedy controls at the simulator's state (public filters restricted to
    the active ones = the simulator's z; R for the oracle only), inside the action box."""
    p = ModelParams()
    hjb = build_hjb(benchmark, p, recommender)
    torch.manual_seed(4)
    values = build_values(hjb, NetworkSpec(benchmark, 8, 1, hjb.offset))
    with torch.no_grad():
        for v in values:
            v.net.output_layer.weight.normal_(0, 0.5)
    policy = GreedyHJBPolicy(hjb, values)
    env = make_env(EnvSpec(p, recommender=recommender), 64, "split")
    td = env.reset()
    for _ in range(30):  # move away from the empty initial state
        td = env.step(td.set("action", torch.tensor([0.4, 0.5, 1.0]).expand(64, 3)))
        td = td["next"]
    state = env.base_env.state
    with torch.no_grad():
        action = policy(td.clone())["action"]
    low, high = torch.zeros(3), torch.tensor([1.0, 1.0, 4.0])
    assert bool(((action >= low) & (action <= high)).all())
    t = state.microstep.float() * p.microstep
    pts = StatePoints(t, state.x, state.z, state.r if hjb.with_error else None)
    locs = hjb.local(list(values), pts, quadrature=3, create_graph=False)
    human = hjb.greedy_controls(HUMAN, locs[HUMAN].detach())
    torch.testing.assert_close(action[:, 0], human.action, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(action[:, 1], human.effort, rtol=1e-4, atol=1e-5)
    if hjb.switching:
        ai = hjb.greedy_controls(AI, locs[AI].detach())
        expected = torch.where(state.regime == AI, ai.switch, human.switch)
        # nu* = (V_{1-i} - V_i - chi) / kappa: a difference of float32 values of size ~100
        # (ulp 7.6e-6) divided by kappa = 0.3, hence the wider absolute tolerance
        torch.testing.assert_close(action[:, 2], expected, rtol=1e-4, atol=1e-4)
    else:
        assert bool((action[:, 2] == 0).all())
    shifted = td.clone()
    shifted["info", "recommendation_error"] = shifted["info", "recommendation_error"] - 0.5
    with torch.no_grad():
        moved = policy(shifted)["action"]
    assert torch.equal(moved, action) != hjb.with_error  # only the oracle reads R
