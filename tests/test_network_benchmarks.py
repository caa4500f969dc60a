"""The network benchmarks (docs/model.md section 11.6): pure AI, the static assignment and the
index policy, pinned by their definitions; the network evaluation (section 11.7)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_module
from hydra.errors import InstantiationException

from oversight_rl.app.store import register_configs
from oversight_rl.dgm.bound import lagrangian_bound
from oversight_rl.dgm.checkpoint import load_oracle
from oversight_rl.dgm.index import IndexPolicy, allocate, index, oracle_prices, static
from oversight_rl.envs.factory import EnvSpec, make_env, make_network_env
from oversight_rl.envs.network import GROUP
from oversight_rl.evaluate import evaluate
from oversight_rl.evaluation.baselines import (
    PureAIPolicy,
    StaticAssignmentPolicy,
    riskiest_agents,
)
from oversight_rl.evaluation.evaluator import Evaluator, NetworkEvaluator
from oversight_rl.physics.network import Network
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.regimes import AI, HUMAN
from oversight_rl.runs.cli import one_line

register_configs()
ROOT = Path(__file__).resolve().parents[1]
ORACLE = ROOT / "outputs/reports/oracle"
ORACLE_125 = ROOT / "outputs/reports/maps/oracles/human_cost_1.25"
ORACLE_EXC15 = ROOT / "outputs/reports/maps/oracles/excitation_1.5"


@pytest.fixture(scope="module")
def oracle():
    return load_oracle(str(ORACLE), ModelParams())


def _network_td(recommender, network, n=6, start="all_ai", steps=3, seed=0):
    """An observation of the network env after ``steps`` random intervals."""
    env = make_network_env(EnvSpec(recommender=recommender, network=network), n, start,
                           seed=seed)
    td = env.reset()
    g = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        td[GROUP, "action"] = torch.rand(n, network.agents, 3, generator=g) * torch.tensor(
            [1.0, 1.0, 0.0])
        td = env.step_mdp(env.step(td))
    return td


def test_riskiest_agents_by_excitation_then_index():
    net = Network(agents=5, supervisors=2, excitation_scale=[1.0, 1.2, 1.5, 1.2, 0.5])
    assert riskiest_agents(net) == [1, 2]
    assert riskiest_agents(Network(agents=4, supervisors=3)) == [0, 1, 2]


def test_pure_ai_network_commits_zero_controls(recommender):
    td = PureAIPolicy()(_network_td(recommender, Network(agents=3), steps=0))
    assert torch.equal(td[GROUP, "action"], torch.zeros(6, 3, 3))


def test_static_assignment_supervises_exactly_the_riskiest(recommender):
    """The Human regime on the riskiest agents, the AI elsewhere: an agent outside its regime
    switches at nu_max, one inside at nu = 0; the Human controls are the constants."""
    net = Network(agents=4, supervisors=1, excitation_scale=[1.0, 1.0, 1.2, 1.0])
    policy = StaticAssignmentPolicy(action=0.3, effort=0.7)
    p = ModelParams()
    policy.check_network(net, p)
    assert policy.supervised == [2]
    for start in ("all_ai", "supervised"):  # supervised: agent 0 Human, the wrong one
        td = policy(_network_td(recommender, net, start=start, steps=0))
        action = td[GROUP, "action"]
        regime = td[GROUP, "regime"].squeeze(-1)
        target = torch.tensor([AI, AI, HUMAN, AI]).expand_as(regime)
        want = torch.where(regime != target, p.switch_rate_max, 0.0)
        assert torch.equal(action[..., 2], want)
        assert bool((want[:, 2] == p.switch_rate_max).all())  # agent 2 starts under the AI
        assert torch.equal(action[..., :2], torch.tensor([0.3, 0.7]).expand(6, 4, 2))
    with pytest.raises(RuntimeError, match="check_network"):
        StaticAssignmentPolicy()(td)


def test_allocate_takes_the_highest_positive_index_within_capacity():
    """Hand-built states: the highest positive priorities take over while supervisors are
    free (the lower index first on ties), at the oracle's intensity; a Human agent hands back
    only below minus the fee."""
    fee, kappa, top = 0.2, 0.3, 4.0
    priority = torch.tensor([[0.5, 2.0, 1.0, -1.0],    # m free = 1: agent 1 only
                             [0.5, 0.8, 0.8, 0.9],     # 2 free: agent 3, then 1 (tie -> 1)
                             [-0.1, -0.5, 0.6, 0.6],   # agent 0 Human stays, 1 Human hands back
                             [0.3, 0.4, 0.5, 0.6]])    # no supervisor free
    regime = torch.tensor([[AI, AI, AI, AI], [AI, AI, AI, AI],
                           [HUMAN, HUMAN, AI, AI], [HUMAN, AI, AI, AI]])
    free = torch.tensor([1, 2, 0, 0])
    nu = allocate(priority, regime, free, fee, kappa, top)

    def rate(gain):
        return min(max((gain - fee) / kappa, 0.0), top)

    want = torch.tensor([[0.0, rate(2.0), 0.0, 0.0],
                         [0.0, rate(0.8), 0.0, rate(0.9)],
                         [rate(0.1), rate(0.5), 0.0, 0.0],
                         [0.0, 0.0, 0.0, 0.0]])
    assert torch.allclose(nu, want, atol=1e-7)
    assert nu[2, 0] == 0.0 and nu[2, 1] > 0.0


def test_allocate_never_requests_more_take_overs_than_free_supervisors():
    g = torch.Generator().manual_seed(3)
    for _ in range(50):
        priority = torch.randn(64, 5, generator=g)
        regime = torch.randint(0, 2, (64, 5), generator=g)
        free = torch.randint(0, 3, (64,), generator=g)
        nu = allocate(priority, regime, free, 0.0, 0.3, 4.0)
        takes = ((regime == AI) & (nu > 0)).sum(-1)
        assert bool((takes <= free).all())
        best = torch.where(regime == AI, priority, -torch.inf).max(-1)
        wanted = (free > 0) & (best.values > 0)  # the best AI agent is always among them
        assert bool((nu[wanted, best.indices[wanted]] > 0).all())


def test_index_policy_of_one_agent_is_the_oracle(recommender, oracle):
    """N = 1, m = 1, threshold 0: the index rule is the oracle's switching rule, so the
    committed controls equal the oracle's on the same observations wherever they are used (the
    Human controls of an agent that stays under the AI are not computed: zero), to float32
    rounding (the index evaluates its networks on other batches)."""
    spec = EnvSpec(recommender=recommender)
    single = make_env(spec, 8, "split", seed=4)
    net = make_network_env(EnvSpec(recommender=recommender, network=Network(agents=1)), 8,
                           "split", seed=4)
    policy = IndexPolicy(oracle)
    policy.check_network(Network(agents=1), ModelParams())
    td_s, td_n = single.reset(), net.reset()
    for _ in range(3):
        td_s, td_n = oracle(td_s), policy(td_n)
        mine, want = td_n[GROUP, "action"][:, 0], td_s["action"]
        used = (td_s["regime"].squeeze(-1) == HUMAN) | (want[:, 2] > 0)
        torch.testing.assert_close(mine[:, 2], want[:, 2], rtol=1e-6, atol=1e-6)
        torch.testing.assert_close(mine[used], want[used], rtol=1e-6, atol=1e-6)
        assert bool(used.any()) and bool((mine[~used, :2] == 0).all())
        td_s, td_n = single.step_mdp(single.step(td_s)), net.step_mdp(net.step(td_n))
    assert bool((td_s["regime"] == HUMAN).any())


def test_index_priority_is_the_oracle_advantage_less_the_threshold(recommender, oracle):
    net = Network(agents=3)
    td = _network_td(recommender, net, steps=2)
    base = IndexPolicy(oracle).priority(td[GROUP])
    shifted = IndexPolicy(oracle, threshold=0.5).priority(td[GROUP])
    loc = oracle.human_local(oracle.points(td[GROUP].reshape(-1)))
    torch.testing.assert_close(base, (loc.value - loc.value_other).view(6, 3), rtol=1e-6,
                               atol=1e-6)
    assert torch.allclose(shifted, base - 0.5)


def test_oracle_prices_and_refusals(oracle):
    high = load_oracle(str(ORACLE_125), ModelParams(human_cost_scale=1.25))
    assert oracle_prices(high.hjb.params, Network(agents=2), ModelParams()) == pytest.approx(
        [0.8125, 0.8125])
    assert oracle_prices(oracle.hjb.params, Network(agents=2), ModelParams()) == [0.0, 0.0]
    with pytest.raises(ValueError, match=r"agent 1's: excitation_scale=1.5 \(oracle: 1.0\)"):
        oracle_prices(oracle.hjb.params, Network(agents=2, excitation_scale=[1, 1.5]),
                      ModelParams())
    with pytest.raises(ValueError, match="negative price"):
        oracle_prices(oracle.hjb.params, Network(agents=2, human_cost_scale=[1, 1.25]),
                      ModelParams())
    with pytest.raises(ValueError, match=r"^policy\.oracle is not set"):
        index()
    with pytest.raises(ValueError, match=r"^policy\.oracle=.* holds no solved network"):
        static(oracle=str(ROOT))
    with pytest.raises(ValueError, match=r"^policy\.threshold=-1"):
        IndexPolicy(oracle, threshold=-1.0)


def test_index_of_agents_with_their_own_oracles(recommender, oracle):
    """A heterogeneous network (agent 1 at excitation 1.5): agent i's priority and Human
    controls are its own oracle's, column by column; the oracles' order matters."""
    risky = load_oracle(str(ORACLE_EXC15), ModelParams(excitation_scale=1.5))
    net = Network(agents=3, excitation_scale=[1, 1.5, 1])
    td = _network_td(recommender, net, steps=2)
    policy = IndexPolicy([oracle, risky, oracle])
    policy.check_network(net, ModelParams())
    assert policy.prices == [0.0, 0.0, 0.0]
    priority = policy.priority(td[GROUP])
    needed = torch.ones(6, 3, dtype=torch.bool)
    needed[::2, 0] = False
    human = policy.human_controls(td[GROUP], needed)
    for i, own in enumerate([oracle, risky, oracle]):
        loc = own.human_local(own.points(td[GROUP][:, i]))
        torch.testing.assert_close(priority[:, i], loc.value - loc.value_other, rtol=1e-6,
                                   atol=1e-6)
        controls = own.hjb.greedy_controls(HUMAN, loc)
        want = torch.stack([controls.action, controls.effort], -1)
        torch.testing.assert_close(human[:, i][needed[:, i]], want[needed[:, i]], rtol=1e-6,
                                   atol=1e-6)
    assert bool((human[::2, 0] == 0).all())
    loc = oracle.human_local(oracle.points(td[GROUP][:, 1]))
    assert not torch.allclose(priority[:, 1], loc.value - loc.value_other)
    out = policy(td.clone())
    assert out[GROUP, "action"].shape == (6, 3, 3)
    with pytest.raises(ValueError, match=r"agent 1's: excitation_scale=1.5 \(oracle: 1.0\)"):
        IndexPolicy([oracle, oracle, oracle]).check_network(net, ModelParams())
    with pytest.raises(ValueError, match=r"lists 2 oracles; allowed: one, or one per agent"):
        IndexPolicy([oracle, risky]).check_network(net, ModelParams())


def test_network_statistics_are_sums_of_the_agents_path_by_path(recommender):
    """A coupled network under the static assignment: each agent's objective is its summed
    reward, the network's total is the sum over agents path by path, and the network's
    utilisation and refusals are the agents' summed."""
    net = Network(agents=3, supervisors=1, coupling=0.2, excitation_scale=[1, 1.2, 1])
    spec = EnvSpec(recommender=recommender, network=net)
    evaluator = NetworkEvaluator(spec, paths=24, seed=7, progress=False)
    policy = StaticAssignmentPolicy()
    records = evaluator.run(policy)
    summary = evaluator.summarise(records)
    for start, r in records.items():
        assert r["objective"].shape == (24, 3)
        # the rewards are float32 sums of the components: equal to float32 rounding
        assert torch.allclose(r["objective"], r["reward"], rtol=1e-6, atol=0)
        s = summary[start]
        total = r["objective"].sum(-1)
        assert s["network"]["objective"]["mean"] == pytest.approx(total.mean().item(), abs=1e-9)
        per_agent = [s["agents"][f"agent_{i}"] for i in range(3)]
        assert s["network"]["objective"]["mean"] == pytest.approx(
            sum(a["objective"]["mean"] for a in per_agent), abs=1e-9)
        assert s["network"]["per_agent_objective"]["mean"] == pytest.approx(
            total.mean().item() / 3, abs=1e-9)
        assert s["network"]["supervisor_utilisation_pct"]["mean"] == pytest.approx(
            sum(a["human_time_pct"]["mean"] for a in per_agent), abs=1e-9)  # m = 1
        assert s["network"]["refused"]["mean"] == pytest.approx(
            sum(a["refused"]["mean"] for a in per_agent), abs=1e-12)
        assert per_agent[1]["human_time_pct"]["mean"] > 50.0  # agent 1 is the supervised one
        assert per_agent[0]["human_time_pct"]["mean"] < 50.0
    assert summary["human_start"]["network"]["refused"]["mean"] > 0.0  # 0 hands back late


def test_pure_ai_of_one_agent_network_is_the_single_agent_evaluation(recommender):
    spec = EnvSpec(recommender=recommender, network=Network(agents=1))
    network = NetworkEvaluator(spec, paths=16, seed=3, progress=False)
    single = Evaluator(spec, paths=16, seed=3, progress=False)
    got = network.run(PureAIPolicy())["ai_start"]
    want = single.run(PureAIPolicy())["ai_start"]
    for key, value in want.items():
        assert torch.equal(got[key][:, 0], value), key
    s_net = network.summarise({"ai_start": got})["ai_start"]
    assert s_net["agents"]["agent_0"]["objective"] == single.summarise(
        {"ai_start": want})["ai_start"]["objective"]


def _compose(*overrides: str):
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        return compose(config_name="evaluate",
                       overrides=["env=network", "eval.paths=8", "eval.progress=false",
                                  *overrides])


def test_evaluate_on_a_network_writes_its_summary(tmp_path):
    summary = evaluate(_compose("env.agents=2", "policy=static"), tmp_path / "run")
    data = json.loads((tmp_path / "run/summary.json").read_text())
    assert data["status"]["valid"] and data["method"].startswith("StaticAssignment")
    assert sorted(data["human_start"]["agents"]) == ["agent_0", "agent_1"]
    assert data["human_start"]["network"]["objective"]["mean"] == pytest.approx(
        summary["human_start"]["network"]["objective"]["mean"])
    table = (tmp_path / "run/table.md").read_text()
    assert "supervisor utilisation %" in table and "human_start / agent_1" in table


@pytest.mark.parametrize(("overrides", "message"), [
    (["policy=index"], r"^policy\.oracle is not set; allowed: a solve folder"),
    (["policy=constant"], (r"is a single-agent policy; allowed on a network of agents=4: a "
                           r"network policy \(policy=pure_ai, static, index, or a network "
                           r"learner's checkpoint: algo=network_hawkes_ppo\)")),
    (["policy=dgm", f"policy.run_dir={ORACLE}"], r"is a single-agent policy"),
    (["policy=index", f"policy.oracle={ORACLE_125}", "env.params.excitation_scale=1.5"],
     r"other parameters than agent 0's: excitation_scale=1.5 \(oracle: 1.0\)"),
])
def test_evaluate_refuses_bad_network_input(tmp_path, overrides, message):
    """The message of the one `error:` line (the entry point's, tests/test_cli.py)."""
    with pytest.raises((ValueError, InstantiationException)) as info:
        evaluate(_compose(*overrides), tmp_path / "run")
    assert re.search(message, one_line(info.value)), one_line(info.value)
    assert not (tmp_path / "run/summary.json").exists()


def test_lagrangian_bound_by_definition():
    """min over the solved prices of sum_i V^i_lambda(s^i_0) + lambda m T, with the values the
    solves recorded for their networks at the start (benchmark.json), and refusals."""
    files = [json.loads((folder / "benchmark.json").read_text()) for folder in (ORACLE,
                                                                              ORACLE_125)]
    net = Network(agents=3, supervisors=1)
    bound = lagrangian_bound([ORACLE, ORACLE_125], net, ModelParams())
    for start, humans in (("ai_start", 0), ("human_start", 1)):
        sums = [humans * f["network_value"]["human_start"]
                + (3 - humans) * f["network_value"]["ai_start"] + price * 1 * 8.0
                for f, price in zip(files, (0.0, 0.8125), strict=True)]
        assert [r["dgm"] for r in bound[start]["prices"]] == pytest.approx(sums, abs=1e-4)
        assert bound[start]["estimate"] == min(r["dgm"] for r in bound[start]["prices"])
        mc = bound[start]["prices"][0]
        assert mc["monte_carlo"] == pytest.approx(
            humans * files[0]["value"]["human_start"]["mean"]
            + (3 - humans) * files[0]["value"]["ai_start"]["mean"])
    # agents of different parameters: one oracle per agent, each at its own start state
    exc = json.loads((ORACLE_EXC15 / "benchmark.json").read_text())
    het = lagrangian_bound([[ORACLE, ORACLE_EXC15, ORACLE]],
                           Network(agents=3, excitation_scale=[1, 1.5, 1]), ModelParams())
    value = files[0]["network_value"]
    assert het["human_start"]["estimate"] == pytest.approx(
        value["human_start"] + exc["network_value"]["ai_start"] + value["ai_start"], abs=1e-4)
    assert het["ai_start"]["prices"][0]["monte_carlo"] == pytest.approx(
        2 * files[0]["value"]["ai_start"]["mean"] + exc["value"]["ai_start"]["mean"])
    with pytest.raises(ValueError, match=r"agent 1's: excitation_scale=1.5 \(oracle: 1.0\)"):
        lagrangian_bound([[ORACLE, ORACLE, ORACLE]],
                         Network(agents=3, excitation_scale=[1, 1.5, 1]), ModelParams())
    with pytest.raises(ValueError, match=r"^coupling=0.1: the Lagrangian bound holds for "):
        lagrangian_bound([ORACLE], Network(agents=2, coupling=0.1), ModelParams())
    with pytest.raises(ValueError, match="different prices"):
        lagrangian_bound([ORACLE_125], Network(agents=2, human_cost_scale=[1, 1.1]),
                         ModelParams())


def test_bench_sim_runs_the_network_beside_one_agent(tmp_path, capsys):
    from oversight_rl.bench.__main__ import main

    out = tmp_path / "sim.json"
    main(["sim", "--batch", "8", "--decisions", "2", "--repeats", "1", "--warmup", "1",
          "--profile-decisions", "2", "--threads", "1", "--agents", "3", "--json", str(out)])
    result = json.loads(out.read_text())
    rows = {(r["agents"], r["layer"]): r for r in result["results"]}
    assert set(rows) == {(a, layer) for a in (1, 3) for layer in "abcd"}
    for (a, _), r in rows.items():
        assert r["agent_path_microsteps_per_s_median"] == pytest.approx(
            a * r["path_microsteps_per_s_median"])
    assert [line["layer"] for line in result["network"]] == list("abcd")
    for line in result["network"]:
        assert line["ratio"] == pytest.approx(
            rows[(3, line["layer"])]["agent_path_microsteps_per_s_median"]
            / rows[(1, line["layer"])]["agent_path_microsteps_per_s_median"])
    assert "(d) NetworkEvaluator.run" in capsys.readouterr().out


def test_bench_sim_compares_the_compiled_network_with_one_compiled_agent(tmp_path):
    pytest.importorskip("numba")
    from oversight_rl.bench.__main__ import main

    out = tmp_path / "sim.json"
    main(["sim", "--batch", "8", "--decisions", "2", "--repeats", "1", "--warmup", "1",
          "--profile-decisions", "2", "--threads", "1", "--agents", "3", "--microstep",
          "eager", "compiled", "--json", str(out)])
    result = json.loads(out.read_text())
    rate = "agent_path_microsteps_per_s_median"
    rows = {(r["microstep"], r["agents"], r["layer"]): r[rate] for r in result["results"]}
    lines = {(line["microstep"], line["layer"]): line for line in result["network"]}
    assert set(lines) == {(m, layer) for m in ("eager", "compiled") for layer in "abcd"}
    for (microstep, layer), line in lines.items():
        assert line["ratio"] == pytest.approx(rows[(microstep, 3, layer)]
                                              / rows[(microstep, 1, layer)])
        assert line["ratio_to_compiled"] == pytest.approx(rows[(microstep, 3, layer)]
                                                          / rows[("compiled", 1, layer)])
