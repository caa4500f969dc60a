"""The network of agents (docs/model.md, "Networks of agents"): exact consistency with the
single-agent model, the capacity rule, the cross-agent term, mean counts against the
discretised multivariate renewal equation, the branching ratio and bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from helpers import assert_mean_close
from torchrl.envs.utils import check_env_specs

from oversight_rl.envs.factory import AgentScales, EnvConfig, EnvSpec, make_env, make_network_env
from oversight_rl.envs.network import NetworkOversightEnv
from oversight_rl.physics.kernel import fit_kernel
from oversight_rl.physics.network import Network
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.regimes import AI, HUMAN
from oversight_rl.physics.simulator import Simulator

STATE = ("x", "r", "z", "recommendation", "regime", "counts", "qv", "microstep", "key",
         "invalid")
OUTCOME = ("reward_components", "incident_ages", "incident_mask", "human_time", "human_effort",
           "switches", "intensity")
HETEROGENEOUS = {"excitation_scale": [1.0, 1.5, 0.5], "human_cost_scale": [1.0, 1.25, 0.75],
                 "switch_fee_scale": [1.0, 2.0, 0.5], "mu_scale": [1.0, 1.2, 0.8]}


def _actions(shape, steps, seed, nu_max=2.0):
    """Random controls in their boxes (switching up to ``nu_max``: many switch candidates)."""
    g = torch.Generator().manual_seed(seed)
    high = torch.tensor([1.0, 1.0, nu_max])
    return [torch.rand(*shape, 3, generator=g) * high for _ in range(steps)]


def test_one_agent_one_supervisor_is_the_single_agent_env(recommender):
    """N = 1, m = 1: the network env is the single-agent env bit for bit on the same seed
    (observations with the filters, rewards, reward components, the simulator state) under
    random controls from mixed starts, before and after a partial reset."""
    n, p = 16, ModelParams()
    spec = EnvSpec(p, recommender=recommender, network=Network(agents=1))
    single = make_env(spec, n, "split", seed=3)
    net = make_network_env(spec, n, "split", seed=3)
    td_s, td_n = single.reset(), net.reset()
    assert torch.equal(td_n["agents", "observation"][:, 0], td_s["observation"])
    for k, action in enumerate(_actions((n,), 60, seed=1)):
        if k == 40:  # reset half of the paths (a new episode of their streams)
            reset = torch.arange(n) % 2 == 0
            td_s = single.reset(td_s.set("_reset", reset[:, None]))
            td_n = net.reset(td_n.set("_reset", reset[:, None]))
            assert torch.equal(td_n["agents", "observation"][:, 0], td_s["observation"])
        td_s["action"] = action
        td_n["agents", "action"] = action[:, None]
        out_s, out_n = single.step(td_s)["next"], net.step(td_n)["next"]
        agent = out_n["agents"][:, 0]
        assert torch.equal(agent["observation"], out_s["observation"])
        assert torch.equal(agent["reward"], out_s["reward"])
        assert torch.equal(agent["running_reward"], out_s["running_reward"])
        for key in ("reward_components", "intensity", "qv", "switches", "invalid"):
            assert torch.equal(agent["info", key], out_s["info", key]), key
        assert torch.equal(out_n["done"], out_s["done"])
        assert (agent["info", "refused"] == 0).all()
        assert torch.equal(out_n["free_supervisors"], 1.0 - (agent["regime"] == HUMAN).float())
        td_s, td_n = out_s, out_n
    for name in STATE:
        assert torch.equal(getattr(net.base_env.state, name), getattr(single.base_env.state, name))


def test_one_agent_network_folds_its_multipliers_into_the_parameters(recommender):
    """A one-agent network with multipliers is the single-agent model of the scaled
    parameters (the spec folds them; the simulator does the same)."""
    net = Network(agents=1, excitation_scale=1.5, human_cost_scale=0.75, mu_scale=1.2)
    spec = EnvSpec(recommender=recommender, network=net)
    assert spec.network == Network()
    assert spec.params == ModelParams(excitation_scale=1.5, human_cost_scale=0.75,
                                      baseline_state=0.35 * 1.2, baseline_action=0.25 * 1.2)
    assert Simulator(ModelParams(), recommender, network=net).params == spec.params


def _single_agent_rows(params, recommender, keys, regimes, actions):
    """The single-agent simulator of ``params`` on the given rows' noise keys."""
    sim = Simulator(params, recommender, dtype=torch.float64)
    rows = keys.shape[0]
    state = dataclasses.replace(sim.initial_state(torch.arange(rows), regimes, 0), key=keys)
    states, outcomes = [], []
    for action in actions:
        state, outcome = sim.advance(state, action)
        states.append(state)
        outcomes.append(outcome)
    return states, outcomes


def test_uncoupled_agents_are_single_agent_paths_on_their_own_streams(recommender):
    """c = 0, m = N, heterogeneous agents: agent i's path equals, bit for bit, the
    single-agent simulator's path with agent i's parameters on agent i's streams (every state
    field and every interval's outcome). The single-agent reference runs on the network's row
    layout (its rows keyed as the network's: agent j's streams in row p N + j), since torch's
    vectorised kernels may round a column differently at another position of a batch
    (tests/test_env.py); its agent-i rows are compared. The agents' streams differ."""
    n, N, seed = 16, 3, 7
    net = Network(agents=N, supervisors=N, coupling=0.0, **HETEROGENEOUS)
    sim = Simulator(ModelParams(), recommender, dtype=torch.float64, network=net)
    regimes = torch.tensor([[HUMAN, AI, HUMAN], [AI, HUMAN, AI]]).repeat(n // 2, 1)
    actions = [a.double().reshape(-1, 3) for a in _actions((n, N), 40, seed=2)]
    state = sim.initial_state(torch.arange(n), regimes, seed)
    single = Simulator(ModelParams(), recommender).initial_state(torch.arange(n), regimes[:, 0],
                                                                 seed)
    assert torch.equal(state.key.view(n, N)[:, 0], single.key)  # agent 0: the single streams
    keys = state.key
    states, outcomes = [], []
    for action in actions:
        state, outcome = sim.advance(state, action)
        states.append(state)
        outcomes.append(outcome)
    switched = 0
    for i, params in enumerate(sim.agent_params):
        ref_states, ref_outcomes = _single_agent_rows(
            params, recommender, keys, regimes.reshape(-1), actions)
        for k in range(len(actions)):
            for name in STATE:
                got, ref = getattr(states[k], name), getattr(ref_states[k], name)
                assert torch.equal(got[i::N], ref[i::N]), (i, k, name)
            for name in OUTCOME:
                got, ref = getattr(outcomes[k], name), getattr(ref_outcomes[k], name)
                assert torch.equal(got[i::N], ref[i::N]), (i, k, name)
        switched += int(sum(o.switches[i::N].sum() for o in ref_outcomes))
    assert switched > 0
    x = states[-1].x.view(n, N)
    assert not torch.equal(x[:, 0], x[:, 1])


def test_capacity_rule_order_within_a_microstep(recommender):
    """Hand-backs free their supervisors first, then take-overs are granted in agent order;
    the others are refused."""
    cases = [  # (m, Human now, accepted candidates) -> (realised flips, refused)
        (1, [1, 0, 0, 0], [1, 1, 1, 0], [1, 1, 0, 0], [0, 0, 1, 0]),
        (2, [1, 1, 0, 0], [0, 1, 1, 1], [0, 1, 1, 0], [0, 0, 0, 1]),
        (1, [0, 0, 1, 0], [0, 1, 1, 0], [0, 1, 1, 0], [0, 0, 0, 0]),  # a swap, lower index
        (1, [0, 0, 0, 1], [1, 1, 0, 0], [0, 0, 0, 0], [1, 1, 0, 0]),  # no one hands back
        (2, [0, 0, 0, 0], [0, 1, 1, 1], [0, 1, 1, 0], [0, 0, 0, 1]),
    ]
    for m, human, flips, want_flips, want_refused in cases:
        sim = Simulator(ModelParams(), recommender,
                        network=Network(agents=4, supervisors=m))
        got, refused = sim.capacity_rule(torch.tensor(flips, dtype=torch.bool),
                                         torch.tensor(human, dtype=torch.float32))
        assert got.tolist() == [bool(v) for v in want_flips], (m, human, flips)
        assert refused.tolist() == want_refused, (m, human, flips)


@pytest.mark.parametrize("supervisors", [1, 2])
def test_capacity_never_exceeded_and_refusals_cost_nothing(recommender, supervisors):
    """Random controls with many switches, one microstep per decision (so every microstep is
    observed), over 3 seeds: at most m agents Human at every epoch; every accepted switch
    candidate is realised or refused (against the same network without the capacity); a
    refused take-over flips nothing and costs no fee; realised switches pay their fee."""
    p, decisions = ModelParams(decision_interval=0.01), 30
    N, n = 4, 16
    net = Network(agents=N, supervisors=supervisors, coupling=0.1, switch_fee_scale=[1, 2, 1, 3])
    sim = Simulator(p, recommender, network=net)
    free = Simulator(p, recommender, network=dataclasses.replace(net, supervisors=N))
    fee = torch.tensor([q.switch_fee_scaled for q in sim.agent_params]).repeat(n)
    refusals = 0
    for seed in range(3):
        regimes = torch.tensor([HUMAN] * supervisors + [AI] * (N - supervisors)).repeat(n, 1)
        state = sim.initial_state(torch.arange(n), regimes, seed)
        twin = free.initial_state(torch.arange(n), regimes, seed)
        for action in _actions((n * N,), decisions, seed, nu_max=4.0):
            new, outcome = sim.advance(state, action)
            twin, raw = free.advance(twin, action)
            humans = (new.regime.view(n, N) == HUMAN).sum(-1)
            assert int(humans.max()) <= supervisors
            flipped = (new.regime != state.regime).float()
            assert torch.equal(outcome.switches, flipped)
            assert torch.equal(outcome.switches + outcome.refused, raw.switches)
            refused = outcome.refused > 0
            assert (state.regime[refused] == AI).all() and (new.regime[refused] == AI).all()
            torch.testing.assert_close(outcome.reward_components[:, 5], -fee * flipped)
            refusals += int(refused.sum())
            state = new
    assert refusals > 30


def test_cross_term_raises_intensity_by_c_a_h(recommender):
    """lambda^i with coupling minus lambda^i without it is (1 - e_bar^i) c A^i sum_j G_ij H^j
    (a directed graph, heterogeneous excitation, random filters)."""
    graph = [[0, 1, 0], [0, 0, 1], [1, 1, 0]]
    c, n, N = 0.2, 5, 3
    net = Network(agents=N, supervisors=1, coupling=c, graph=graph,
                  excitation_scale=[1.0, 1.4, 0.6])
    coupled = Simulator(ModelParams(), recommender, dtype=torch.float64, network=net)
    alone = Simulator(ModelParams(), recommender, dtype=torch.float64,
                      network=dataclasses.replace(net, coupling=0.0))
    g = torch.Generator().manual_seed(0)
    z = torch.rand(n * N, 2, len(coupled.active_rates), generator=g, dtype=torch.float64)
    effort = torch.rand(n * N, generator=g, dtype=torch.float64)
    diff = (coupled.intensity(z, effort) - alone.intensity(z, effort)).view(n, N, 2)
    weights = fit_kernel(ModelParams()).weights[fit_kernel(ModelParams()).active]
    h = (z.numpy() @ weights).reshape(n, N, 2)  # H^{j,l}
    G = np.array(graph)
    for i, params in enumerate(coupled.agent_params):
        cross = np.einsum("j,pjl->pl", G[i], h)
        expected = (1 - effort.view(n, N)[:, i].numpy())[:, None] * (
            c * cross @ params.excitation_matrix.T)
        np.testing.assert_allclose(diff[:, i].numpy(), expected, rtol=1e-12, atol=1e-15)
    assert (diff.abs().sum() > 0)


def _network_mean_counts(net: Network, p: ModelParams, effort: float, steps: int) -> np.ndarray:
    """E[N^{i,k}_t] ``[N, 2]`` after ``steps`` microsteps of the simulator's discretisation:
    intensities frozen on each microstep, incidents uniform inside it, so the expected filters obey
    E Z^i(t+dt) = E Z^i(t) e^{-b dt} + E lambda^i(t) (1 - e^{-b dt}) / b with
    E lambda^i = mu^i + (1 - e) A^i (E H^i + c sum_j G_ij E H^j)."""
    fit, dt = fit_kernel(p), p.microstep
    rates, weights = fit.rates, fit.weights
    agents = net.agent_params(p)
    mu = np.array([q.baseline for q in agents])  # [N, 2]
    a = np.array([q.excitation_matrix for q in agents])  # [N, 2, 2]
    G = net.adjacency
    z = np.zeros((net.agents, 2, len(rates)))
    total = np.zeros((net.agents, 2))
    for _ in range(steps):
        h = z @ weights  # [N, 2]
        lam = mu + (1 - effort) * np.einsum("ikl,il->ik", a, h + net.coupling * G @ h)
        total += lam * dt
        z = z * np.exp(-rates * dt) + lam[..., None] * (1 - np.exp(-rates * dt)) / rates
    return total


def test_network_mean_counts_match_the_discretised_renewal_equation(recommender):
    """All agents under the AI (effort eps), no switching, a star with heterogeneous agents
    at c = 0.5 (branching ratio 0.90): each agent's mean counts per channel at t = 4 against
    the multivariate renewal equation discretised as the simulator is (4 standard errors).
    The check has teeth: the hub's expected count with the cross term exceeds the uncoupled
    one by more than 8 of its standard errors."""
    p, n = ModelParams(), 512
    net = Network(agents=3, supervisors=1, coupling=0.5, graph="star",
                  excitation_scale=[1.2, 1.0, 0.8], mu_scale=[1.0, 1.3, 0.7])
    sim = Simulator(p, recommender, dtype=torch.float64, network=net)
    state = sim.initial_state(torch.arange(n), torch.full((n, 3), AI), seed=5)
    action = torch.tensor([0.5, 0.5, 0.0], dtype=torch.float64).expand(n * 3, 3)
    decisions = 80  # t = 4
    for _ in range(decisions):
        state, _ = sim.advance(state, action)
    steps = decisions * p.microsteps_per_decision
    exact = _network_mean_counts(net, p, p.ai_effort, steps)
    counts = state.counts.view(n, 3, 2)
    for i in range(3):
        for k, name in enumerate("SA"):
            assert_mean_close(counts[:, i, k], exact[i, k], what=f"E[N^{i},{name}_4]")
    alone = _network_mean_counts(dataclasses.replace(net, coupling=0.0), p, p.ai_effort, steps)
    hub = counts[:, 0].sum(-1).double()
    se = hub.std().item() / n**0.5
    assert exact[0].sum() - alone[0].sum() > 8 * se  # the test tells the cross term apart
    assert not state.invalid.any()


def test_branching_ratio():
    """One agent: the single-agent ratio; identical agents on the complete graph:
    0.5 (1 + c (N - 1)) at baseline and the largest c is 1 / (N - 1); a ring: 0.5 (1 + 2c);
    heterogeneous uncoupled agents: the largest agent's ratio."""
    p = ModelParams()
    assert Network().branching_ratio(p) == pytest.approx(p.branching_ratio, rel=1e-12)
    for N, c in ((2, 0.3), (4, 0.2), (8, 0.1)):
        net = Network(agents=N, coupling=c)
        assert net.branching_ratio(p) == pytest.approx(0.5 * (1 + c * (N - 1)), rel=1e-12)
        assert net.largest_coupling(p) == pytest.approx(1 / (N - 1), rel=1e-12)
    assert Network(agents=5, coupling=0.3, graph="ring").branching_ratio(p) == pytest.approx(
        0.5 * 1.6, rel=1e-12)
    hetero = Network(agents=3, excitation_scale=[1.0, 1.8, 0.5])
    assert hetero.branching_ratio(p) == pytest.approx(0.9, rel=1e-12)
    assert hetero.largest_coupling(p) is None


BAD = [
    ({"agents": 0}, r"agents=0 is out of range; allowed: integers >= 1"),
    ({"agents": 2.5}, r"agents=2.5 is out of range; allowed: integers >= 1"),
    ({"agents": 3, "supervisors": 4},
     r"supervisors=4 is out of range; allowed: integers in \[1, agents=3\]"),
    ({"agents": 3, "supervisors": 0}, r"supervisors=0 is out of range"),
    ({"agents": 3, "coupling": -0.1}, r"coupling=-0.1 is out of range; allowed: finite numbers"),
    ({"agents": 2, "graph": [[1, 1], [1, 0]]},
     r"non-zero diagonal; allowed: complete, ring, star or a 0/1 matrix of shape 2 x 2"),
    ({"agents": 3, "graph": [[0, 1], [1, 0]]}, r"has shape \(2, 2\); allowed"),
    ({"agents": 2, "graph": [[0, 0.5], [1, 0]]}, r"entries other than 0 and 1"),
    ({"agents": 2, "graph": "grid"}, r"graph='grid' is not supported; allowed: complete, ring"),
    ({"agents": 3, "excitation_scale": [1, 2]},
     (r"excitation_scale=\[1, 2\] is invalid; allowed: one finite number >= 0 or a list of "
     r"agents=3")),
    ({"agents": 2, "mu_scale": [1, -1]}, r"mu_scale=\[1, -1\] is invalid"),
    ({"agents": 4, "coupling": 0.4},
     r"coupling=0.4: the network's branching ratio is 1.1 >= 1 .*coupling < 0.333333"),
]


@pytest.mark.parametrize(("settings", "message"), BAD)
def test_bad_network_settings_raise_naming_the_setting(settings, message):
    with pytest.raises(ValueError, match=message):
        Network(**settings).check_stable(ModelParams())


def test_bad_env_settings_name_the_env_setting():
    with pytest.raises(ValueError, match=r"^env\.agents=0 is out of range"):
        EnvConfig(agents=0)
    with pytest.raises(ValueError, match=r"^env\.agent_scales\.switch_fee_scale=\[1, 2, 3\]"):
        EnvConfig(agents=2, agent_scales=AgentScales(switch_fee_scale=[1, 2, 3]))
    with pytest.raises(ValueError, match=r"^env\.coupling=0.6: the network's branching ratio"):
        EnvConfig(agents=3, coupling=0.6)


def test_bad_starts_and_calls(recommender):
    net = Network(agents=3, supervisors=1)
    with pytest.raises(ValueError, match=r"puts 3 agents of a path in the Human regime; "
                                         r"allowed: at most supervisors=1"):
        NetworkOversightEnv(network=net, batch_size=2, initial_regime="human",
                            recommender=recommender)
    with pytest.raises(ValueError, match=r"initial_regime has shape \(2,\)"):
        NetworkOversightEnv(network=net, batch_size=2, initial_regime=torch.tensor([0, 1]),
                            recommender=recommender)
    sim = Simulator(ModelParams(), recommender, network=net)
    with pytest.raises(ValueError, match=r"puts 2 agents .* at most supervisors=1"):
        sim.initial_state(torch.arange(1), torch.tensor([[0, 0, 1]]), seed=0)
    with pytest.raises(ValueError, match=r"make_env builds the single-agent env; "
                                         r"env.agents=3 is a network"):
        make_env(EnvSpec(recommender=recommender, network=net), 2, "ai")
    env = make_network_env(EnvSpec(recommender=recommender, network=net), 2, "all_ai")
    td = env.reset()
    td["agents", "action"] = torch.full((2, 3, 3), 0.5).index_fill_(-1, torch.tensor([2]), 5.0)
    with pytest.raises(ValueError, match=r"action component 2 \(switching intensity nu\) out "
                                         r"of its box \[0, 4\]"):
        env.step(td)


def test_network_env_specs_filters_and_supervisors(recommender):
    """check_env_specs passes; every agent's filter bank rebuilds the simulator's exact
    filters; free_supervisors is m minus the Human agents; a partial reset restores the
    reset paths' starts only."""
    net = Network(agents=3, supervisors=2, coupling=0.2, graph="ring")
    spec = EnvSpec(dtype=torch.float64, recommender=recommender, network=net)
    env = make_network_env(spec, 6, "split", seed=1)
    check_env_specs(env, seed=None)
    td = env.reset()
    assert td["agents", "observation"].shape == (6, 3, 46)
    assert td["free_supervisors"].squeeze(-1).tolist() == [0, 0, 0, 2, 2, 2]
    sim = env.base_env.sim
    active = torch.as_tensor(sim.kernel.active)
    for action in _actions((6, 3), 40, seed=4):
        td["agents", "action"] = action.double()
        td = env.step(td)["next"]
        state = env.base_env.state
        filters = td["agents", "filters"][..., active].reshape(18, 2, -1)
        torch.testing.assert_close(filters, state.z, rtol=1e-10, atol=1e-12)
        humans = (td["agents", "regime"] == HUMAN).sum((-2, -1))
        assert torch.equal(td["free_supervisors"].squeeze(-1), 2.0 - humans)
    reset = torch.tensor([True, False, False, True, False, False])
    out = env.reset(td.set("_reset", reset[:, None]))
    assert (out["agents", "t"][reset] == 0).all() and (out["agents", "t"][~reset] == 2.0).all()
    assert (out["agents", "filters"][reset] == 0).all()
    start = env.base_env.initial_regime
    assert torch.equal(out["agents", "regime"][reset].squeeze(-1), start[reset])

