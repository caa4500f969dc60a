"""The compiled interval (numba) against the eager reference: the same paths to rounding and
the same discrete events on fixed seeds, the same flags on stressed paths, clear errors."""

from __future__ import annotations

import warnings

import pytest
import torch

from oversight_rl.envs.factory import EnvConfig, EnvSpec
from oversight_rl.evaluation.baselines import PureAIPolicy, StaticAssignmentPolicy
from oversight_rl.evaluation.evaluator import Evaluator, NetworkEvaluator
from oversight_rl.physics import compiled
from oversight_rl.physics.network import Network
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.recommender import NominalRecommender
from oversight_rl.physics.simulator import Simulator
from oversight_rl.physics.threads import use_threads

pytest.importorskip("numba")

EXACT = ("regime", "counts", "invalid", "microstep")
CLOSE = ("x", "r", "recommendation", "qv", "z", "history")


def _episode(params, recommender, microstep, n, seed, actions, **kwargs):
    """Every interval of one episode from mixed initial regimes: states and outcomes."""
    sim = Simulator(params, recommender, microstep=microstep, **kwargs)
    state = sim.initial_state(torch.arange(n), torch.arange(n) % 2, seed=seed)
    states, outcomes = [], []
    for action in actions:
        state, outcome = sim.advance(state, action)
        states.append(state)
        outcomes.append(outcome)
    return states, outcomes


def _actions(n, decisions, seed):
    """Random controls in their boxes, switching intensities up to 2 (many switches)."""
    g = torch.Generator().manual_seed(seed)
    high = torch.tensor([1.0, 1.0, 2.0])
    return [torch.rand(n, 3, generator=g) * high for _ in range(decisions)]


def _compare(eager, fast, atol):
    for (se, oe), (sc, oc) in zip(zip(*eager), zip(*fast)):
        for name in EXACT:
            assert torch.equal(getattr(se, name), getattr(sc, name)), name
        for name in CLOSE:
            torch.testing.assert_close(getattr(sc, name), getattr(se, name), atol=atol, rtol=0)
        assert torch.equal(oe.incident_mask, oc.incident_mask)
        assert torch.equal(oe.switches, oc.switches)
        torch.testing.assert_close(oc.incident_ages, oe.incident_ages, atol=1e-6, rtol=0)
        torch.testing.assert_close(oc.reward_components, oe.reward_components, atol=atol, rtol=0)
        torch.testing.assert_close(oc.intensity, oe.intensity, atol=atol, rtol=1e-5)


@pytest.mark.parametrize(("seed", "kernel"), [(0, "mixture"), (11, "mixture"), (0, "power_law")])
def test_compiled_interval_matches_the_eager_reference_over_an_episode(recommender, seed, kernel):
    """A whole episode of 256 paths under random controls, in the mixture world and in the
    exact power-law world: discrete events (regimes, counts, incident reports, switches, flags)
    identical; continuous state (the power law's stored incident times too) and rewards to
    rounding."""
    params = ModelParams(kernel=kernel)
    actions = _actions(256, params.decisions_per_episode, seed)
    eager = _episode(params, recommender, "eager", 256, seed, actions)
    fast = _episode(params, recommender, "compiled", 256, seed, actions)
    _compare(eager, fast, atol=1e-4)
    final = eager[0][-1]
    assert final.counts.sum() > 1000 and eager[0][-1].regime.float().mean() not in (0.0, 1.0)
    assert sum(o.switches.sum() for o in eager[1]) > 1000


@pytest.mark.parametrize(("seed", "kernel", "graph"), [
    (0, "mixture", "complete"), (5, "power_law", "ring"), (7, "mixture", [[0, 1, 0, 0],
                                                                          [0, 0, 1, 1],
                                                                          [1, 0, 0, 0],
                                                                          [0, 0, 1, 0]])])
def test_compiled_network_interval_matches_the_eager_reference(recommender, seed, kernel, graph):
    """Four heterogeneous agents, two supervisors, contagion over a graph (an asymmetric one
    too: G_ij, not G_ji), 128 paths under random controls for an episode: the same discrete
    events (regimes, counts, reports, switches, refused take-overs) and the rest to rounding."""
    params = ModelParams(kernel=kernel)
    net = Network(agents=4, supervisors=2, coupling=0.15, graph=graph,
                  excitation_scale=[1.0, 1.3, 0.8, 1.1], human_cost_scale=[1.0, 1.2, 1.0, 0.9],
                  switch_fee_scale=[1.0, 0.5, 2.0, 1.0], mu_scale=[1.0, 1.0, 1.2, 0.9])
    n = 128
    regime = torch.ones(n, 4, dtype=torch.long)
    regime[1::2, 1:3] = 0  # odd paths start with agents 1 and 2 supervised
    actions = _actions(n * 4, params.decisions_per_episode, seed)
    runs = []
    for microstep in ("eager", "compiled"):
        sim = Simulator(params, recommender, microstep=microstep, network=net)
        state = sim.initial_state(torch.arange(n), regime, seed=seed)
        states, outcomes = [], []
        for action in actions:
            state, outcome = sim.advance(state, action)
            states.append(state)
            outcomes.append(outcome)
        runs.append((states, outcomes))
    _compare(*runs, atol=1e-4)
    refused = [torch.stack([o.refused for o in run[1]]) for run in runs]
    assert torch.equal(refused[0], refused[1]) and refused[0].sum() > 100
    assert runs[0][0][-1].counts.sum() > 1000


@pytest.mark.parametrize("kernel", [{}, {"kernel": "power_law", "history_capacity": 3}])
def test_compiled_interval_flags_the_same_invalid_paths(recommender, kernel):
    """An explosive excitation and a one-slot report (and for the power law a three-incident
    history): thinning-bound breaks and overflows flag the same paths in both."""
    params = ModelParams(excitation_scale=2.4, allow_explosive=True, **kernel)
    actions = [torch.tensor([[0.2, 0.0, 0.0]]).expand(128, 3)] * 40
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the explosive-process warning
        shared = recommender if recommender.solves(params) else NominalRecommender(params)
        eager = _episode(params, shared, "eager", 128, 5, actions, max_reported_incidents=1)
        fast = _episode(params, shared, "compiled", 128, 5, actions, max_reported_incidents=1)
    invalid = eager[0][-1].invalid
    assert 0 < int(invalid.sum()) < 128
    for se, sc in zip(eager[0], fast[0]):
        assert torch.equal(se.invalid, sc.invalid)
        assert torch.equal(se.counts, sc.counts)


def test_evaluation_with_the_compiled_interval_agrees(recommender):
    """The evaluator on 64 pure-AI paths: the same incidents per path, objectives to rounding."""
    records = {
        microstep: Evaluator(EnvSpec(recommender=recommender, microstep=microstep), paths=64,
                             seed=3, starts=["ai_start"], progress=False).run(PureAIPolicy())
        for microstep in ("eager", "compiled")
    }
    eager, fast = records["eager"]["ai_start"], records["compiled"]["ai_start"]
    assert torch.equal(eager["incidents"], fast["incidents"])
    torch.testing.assert_close(fast["objective"], eager["objective"], atol=1e-3, rtol=0)


def test_network_evaluation_with_the_compiled_interval_agrees(recommender):
    """The network evaluator (3 agents, one supervisor, c = 0.1) under the static assignment,
    whose supervised start meets refused take-overs: the same incidents and refusals per path
    and agent, objectives to rounding."""
    net = Network(agents=3, coupling=0.1, excitation_scale=[1.0, 1.0, 1.3])
    records = {}
    for microstep in ("eager", "compiled"):
        spec = EnvSpec(recommender=recommender, microstep=microstep, network=net)
        records[microstep] = NetworkEvaluator(spec, paths=64, seed=3, progress=False).run(
            StaticAssignmentPolicy())
    for start in ("ai_start", "human_start"):
        eager, fast = records["eager"][start], records["compiled"][start]
        assert torch.equal(eager["incidents"], fast["incidents"])
        assert torch.equal(eager["refused"], fast["refused"])
        torch.testing.assert_close(fast["objective"], eager["objective"], atol=1e-3, rtol=0)
    assert records["eager"]["human_start"]["refused"].sum() > 10


def test_bad_microstep_settings_fail_clearly(recommender, monkeypatch):
    with pytest.raises(ValueError, match=r"microstep='fused' is not supported.*eager"):
        Simulator(ModelParams(), recommender, microstep="fused")
    with pytest.raises(ValueError, match=r"float32 on the CPU.*torch.float64"):
        Simulator(ModelParams(), recommender, torch.float64, microstep="compiled")
    with pytest.raises(ValueError, match=r"env.microstep='fused' is not supported"):
        EnvConfig(microstep="fused")
    with pytest.raises(ValueError, match=r"env.microstep='compiled' runs in float32.*float64"):
        EnvConfig(microstep="compiled", dtype="float64")
    monkeypatch.setattr(compiled, "_KERNEL", [])
    monkeypatch.setattr(compiled, "available", lambda: False)
    with pytest.raises(ImportError, match=r"pip install -e '\.\[fast\]'"):
        Simulator(ModelParams(), recommender, microstep="compiled")


def test_the_kernel_threads_do_not_change_the_numbers(recommender):
    """Each path is walked by one thread: one or two kernel threads give the same numbers."""
    params = ModelParams()
    actions = _actions(96, 16, 4)
    compiled._kernel()  # numba is loaded with the kernel
    runs = []
    try:
        for threads in (1, 2):
            use_threads(None, threads)
            assert compiled.threads() == min(threads, compiled.numba.config.NUMBA_NUM_THREADS)
            runs.append(_episode(params, recommender, "compiled", 96, 4, actions))
    finally:
        use_threads(None, None)
    assert compiled.threads() == min(torch.get_num_threads(),
                                     compiled.numba.config.NUMBA_NUM_THREADS)
    for (s1, o1), (s2, o2) in zip(zip(*runs[0]), zip(*runs[1])):
        for name in EXACT + CLOSE:
            assert torch.equal(getattr(s1, name), getattr(s2, name)), name
        assert torch.equal(o1.reward_components, o2.reward_components)
        assert torch.equal(o1.intensity, o2.intensity)
    with pytest.raises(ValueError, match=r"kernel_threads=0 is out of range; allowed: integers"):
        use_threads(1, 0)
    too_many = compiled.numba.config.NUMBA_NUM_THREADS + 1
    try:
        use_threads(None, too_many)
        with pytest.raises(ValueError, match=rf"kernel_threads={too_many} is out of range; "
                                             r"allowed: integers in \[1, \d+\] \(numba"):
            Simulator(params, recommender, microstep="compiled")
    finally:
        use_threads(None, None)
    with pytest.raises(ValueError, match=r"^threads=1.5 is out of range; allowed: integers"):
        use_threads(1.5, None)
