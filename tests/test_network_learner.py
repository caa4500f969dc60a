"""The network learners (docs/model.md sections 7.6, 7.7).

Network Hawkes-PPO: its networks pool over the agents by definition, relabelling the agents
permutes the actions and leaves the value unchanged, the joint log-density and the network
reward are the agents' sums, and a network run lives like every training run (SIGTERM,
``resume=auto``, the same results and paths as a run never stopped, ``paths.csv`` on the final
evaluation's seed); the commands refuse a network checkpoint where one agent is meant, and the
reverse. MAPPO and IPPO: local shared actors (relabelling permutes the actions), a local critic
that permutes or a centralised one that is the same for every agent, and the network's or each
agent's reward."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_module
from tensordict import TensorDict
from torch.distributions import Normal
from torchrl.envs.utils import ExplorationType, set_exploration_type

from oversight_rl.algorithms.marl_ppo import MARLPPO, MARLPPOConfig
from oversight_rl.algorithms.network_ppo import NetworkPPO
from oversight_rl.algorithms.ppo import PPOConfig
from oversight_rl.analysis.maps import NONE, MapConfig
from oversight_rl.analysis.network_maps import network_map
from oversight_rl.app.store import register_configs
from oversight_rl.envs.factory import EnvSpec
from oversight_rl.envs.policy import Policy
from oversight_rl.evaluation.paths import read_paths
from oversight_rl.models.actor_critic import ModelConfig
from oversight_rl.models.network import OthersSummary
from oversight_rl.physics.network import Network
from oversight_rl.physics.regimes import HUMAN
from oversight_rl.training.config import check_train_config
from oversight_rl.training.run import train

register_configs()
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}
ENV.pop("HYDRA_FULL_ERROR", None)
HIGH = (1.0, 1.0, 4.0)
N = 4
NET = ["algo=network_hawkes_ppo", "env.agents=2", "experiment=smoke", "progress=false",
       "threads=1", "checkpoint_interval=2048", "eval.save_paths=true"]


def _compose(overrides: list[str]):
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        return compose(config_name="train", overrides=overrides)


def _moved(learner, seed: int):
    """``learner`` with every actor and critic parameter moved off its initialisation (the
    actor's output layer starts near zero, which would make every comparison below loose)."""
    g = torch.Generator().manual_seed(seed + 1)
    with torch.no_grad():
        for p in [*learner.actor.parameters(), *learner.critic.parameters()]:
            p.add_(0.3 * torch.randn(p.shape, generator=g))
    return learner


def _learner(seed: int = 0) -> NetworkPPO:
    """A small network learner, moved off its start."""
    torch.manual_seed(seed)
    return _moved(NetworkPPO(PPOConfig(learner="network_ppo"), ModelConfig(hidden=[16, 16]), 46,
                             HIGH), seed)


def _state(seed: int = 2, paths: int = 5) -> TensorDict:
    """Random observations of ``N`` agents, mixed regimes, a free-supervisor count per path."""
    g = torch.Generator().manual_seed(seed)
    agents = TensorDict(
        observation=torch.randn(paths, N, 46, generator=g),
        regime=torch.randint(0, 2, (paths, N, 1), generator=g),
        batch_size=[paths, N],
    )
    free = torch.randint(0, 2, (paths, 1), generator=g).float()
    return TensorDict({"agents": agents, "free_supervisors": free}, batch_size=[paths])


def _act(learner: NetworkPPO, td: TensorDict) -> TensorDict:
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        return learner.collection_policy(td.clone())


def test_others_summary_is_the_mean_and_max_over_the_other_agents():
    """By definition on asymmetric encodings: agent i's summary is the mean and the max of
    ``h_j`` over ``j != i`` (its own encoding excluded); a single agent gets zeros."""
    g = torch.Generator().manual_seed(0)
    h = torch.randn(3, N, 5, generator=g)
    out = OthersSummary()(h)
    for i in range(N):
        others = h[:, [j for j in range(N) if j != i]]
        torch.testing.assert_close(out[:, i, :5], others.mean(1))
        torch.testing.assert_close(out[:, i, 5:], others.amax(1))
    assert torch.equal(OthersSummary()(h[:, :1]), torch.zeros(3, 1, 10))


@pytest.mark.parametrize("seed", [0, 1])
def test_relabelling_the_agents_permutes_the_actions_and_keeps_the_value(seed):
    """A random permutation of the agents' observations and regimes permutes the deterministic
    controls and the Gaussian's parameters the same way and leaves the critic's value of the
    network state unchanged (float32 rounding); the agents' controls differ, so the check is
    not met by a policy that gives every agent the same controls."""
    learner = _learner(seed)
    td = _state(seed + 2)
    perm = torch.randperm(N, generator=torch.Generator().manual_seed(seed))
    moved = td.clone()
    moved["agents"] = td["agents"][:, perm]
    out, out_moved = _act(learner, td), _act(learner, moved)
    for key in (("agents", "action"), "loc", "scale"):
        torch.testing.assert_close(out_moved[key], out[key][:, perm], rtol=1e-5, atol=1e-6)
    assert (out["agents", "action"][:, 0] - out["agents", "action"][:, 1]).abs().max() > 1e-2
    with torch.no_grad():
        torch.testing.assert_close(learner.critic_value(moved), learner.critic_value(td),
                                   rtol=1e-5, atol=1e-6)


def test_an_agent_sees_the_others_and_the_free_supervisors():
    """Agent 0's controls change when only agent 3's observation changes, or only the number
    of free supervisors: the summary and the supervisor count reach the actor."""
    learner = _learner()
    td = _state()
    base = _act(learner, td)["agents", "action"][:, 0]
    other = td.clone()
    other["agents", "observation"][:, 3] += 1.0
    free = td.clone()
    free["free_supervisors"] = 1.0 - td["free_supervisors"]
    for changed in (other, free):
        assert (_act(learner, changed)["agents", "action"][:, 0] - base).abs().max() > 1e-3


def test_the_joint_log_density_is_the_sum_over_agents_and_controls():
    """``latent_log_prob`` of a sampled joint latent equals the sum of the agents' Normal
    log-densities of their three latents (the PPO ratio is the joint action's)."""
    learner = _learner()
    torch.manual_seed(5)
    with torch.no_grad():
        out = learner.collection_policy(_state())
    by_hand = Normal(out["loc"], out["scale"]).log_prob(out["latent"]).sum((-1, -2))
    torch.testing.assert_close(out["latent_log_prob"], by_hand, rtol=1e-5, atol=1e-5)


def test_the_network_reward_is_the_sum_of_the_agents_rewards():
    """``estimate`` writes ``("next", "reward")`` = the agents' rewards summed, and its GAE
    reads it: the scaled reward is that sum over ``reward_scale``."""
    learner = _learner()
    paths, decisions = 3, 4
    td = torch.stack([_state(seed=s, paths=paths) for s in range(decisions)], dim=1)
    g = torch.Generator().manual_seed(7)
    td["next"] = td.clone()
    td["next", "agents", "reward"] = torch.randn(paths, decisions, N, 1, generator=g)
    td["next", "done"] = torch.zeros(paths, decisions, 1, dtype=torch.bool)
    td["next", "terminated"] = td["next", "done"].clone()
    learner.estimate(td)
    total = td["next", "agents", "reward"].sum(-2)
    assert torch.equal(td["next", "reward"], total)
    torch.testing.assert_close(td["next", "train_reward"], total / 50.0)


def test_single_agent_learners_and_the_full_observation_are_refused_where_they_do_not_fit():
    """One error naming the setting: a single-agent learner on a network, a network learner
    on the full observation."""
    with pytest.raises(ValueError, match=r"^env.agents=2 is a network; algo=hawkes_ppo"):
        check_train_config(_compose(["env.agents=2", "experiment=smoke"]))
    with pytest.raises(ValueError, match=r"^env.observation=full is not available"):
        check_train_config(_compose(["algo=network_hawkes_ppo", "env.observation=full",
                                     "experiment=smoke"]))


def _command(args: list[str]) -> list[str]:
    return [sys.executable, "-m", *args]


def test_a_network_run_stops_on_sigterm_resumes_and_is_refused_by_single_agent_commands(
        tmp_path):
    """A network run: SIGTERM leaves a resumable checkpoint, ``resume=auto`` finishes it with
    the same summary as a run never stopped; its checkpoint is refused by the maps (one
    agent's rule), and a single-agent checkpoint by the network evaluator."""
    run = tmp_path / "run"
    proc = subprocess.Popen(_command(["oversight_rl.train", *NET, f"hydra.run.dir={run}"]),
                            cwd=tmp_path, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        while not (run / "checkpoints" / "last.pt").exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, (stdout + stderr)[-3000:]
    info = json.loads((run / "run_info.json").read_text())
    assert info["status"] == "terminated" and 0 < info["transitions"] < 8192
    done = subprocess.run(_command(["oversight_rl.train", "resume=auto", "progress=false",
                                    f"hydra.run.dir={run}"]),
                          check=False, cwd=tmp_path, env=ENV, capture_output=True, text=True,
        timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    threads = torch.get_num_threads()
    try:
        train(_compose(NET), tmp_path / "whole")
    finally:
        torch.set_num_threads(threads)
    resumed = json.loads((run / "summary.json").read_text())
    whole = json.loads((tmp_path / "whole" / "summary.json").read_text())
    resumed.pop("commit", None), whole.pop("commit", None)
    assert resumed == whole
    assert set(resumed["ai_start"]) >= {"network", "agents"}
    # the final evaluation's paths: eval.seed's (2024), not the training seed's (0)
    assert read_paths(run)["seed"] == 2024
    assert (run / "paths.csv").read_text() == (tmp_path / "whole" / "paths.csv").read_text()

    refused = subprocess.run(
        _command(["oversight_rl.maps", f"checkpoint={run}", f"hydra.run.dir={tmp_path / 'm'}"]),
        check=False, cwd=tmp_path, env=ENV, capture_output=True, text=True,
        timeout=300)
    assert refused.returncode != 0
    assert refused.stderr.strip().splitlines()[-1] == (
        "error: policy Network-Hawkes-PPO acts on a network of agents; its maps need one: "
        "allowed: env=network env.agents >= 2")
    drawn = subprocess.run(
        _command(["oversight_rl.maps", f"checkpoint={run}", "env=network", "env.agents=2",
                  "eval.paths=16", "eval.progress=false", f"hydra.run.dir={tmp_path / 'n'}"]),
        check=False, cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=300)
    assert drawn.returncode == 0, drawn.stderr[-3000:]
    for name in ("network_rules.csv", "figures/network_maps.png", "summary.json"):
        assert (tmp_path / "n" / name).is_file(), name
    single = Path(__file__).resolve().parents[1] / "outputs/reports/hawkes_ppo/best.pt"
    refused = subprocess.run(
        _command(["oversight_rl.evaluate", f"checkpoint={single}", "env.agents=2",
                  "eval.paths=16", f"hydra.run.dir={tmp_path / 'e'}"]),
        check=False, cwd=tmp_path, env=ENV, capture_output=True, text=True,
        timeout=300)
    assert refused.returncode != 0
    assert refused.stderr.strip().splitlines()[-1].startswith(
        "error: policy Hawkes-PPO is a single-agent policy; allowed on a network of agents=2")


# ---------------------------------------------------------------------------------- MAPPO, IPPO
def _marl(critic: str, seed: int = 0) -> MARLPPO:
    """MAPPO (``centralised``) or IPPO (``local``) on ``N`` agents, moved off its start."""
    torch.manual_seed(seed)
    return _moved(MARLPPO(MARLPPOConfig(critic=critic), ModelConfig(hidden=[16, 16]), 46, HIGH,
                          agents=N), seed)


@pytest.mark.parametrize("critic", ["centralised", "local"])
def test_marl_actors_are_local_and_relabelling_permutes_their_actions(critic):
    """The shared local actor: agent i's controls depend on its own input only (changing agent
    3's observation leaves agents 0-2 unchanged), so relabelling permutes the actions. The
    local critic's values permute with the agents; the centralised one gives every agent the
    same value, the network's, read from the inputs in agent order."""
    learner = _marl(critic)
    td = _state()
    perm = torch.randperm(N, generator=torch.Generator().manual_seed(3))
    moved = td.clone()
    moved["agents"] = td["agents"][:, perm]
    out, out_moved = _act(learner, td), _act(learner, moved)
    torch.testing.assert_close(out_moved["agents", "action"], out["agents", "action"][:, perm],
                               rtol=1e-5, atol=1e-6)
    other = td.clone()
    other["agents", "observation"][:, 3] += 1.0
    torch.testing.assert_close(_act(learner, other)["agents", "action"][:, :3],
                               out["agents", "action"][:, :3])
    with torch.no_grad():
        value, value_moved = learner.critic_value(td), learner.critic_value(moved)
    if critic == "local":
        torch.testing.assert_close(value_moved, value[:, perm], rtol=1e-5, atol=1e-6)
    else:
        assert torch.equal(value, value[:, :1].expand_as(value))


@pytest.mark.parametrize("critic", ["centralised", "local"])
def test_marl_rewards_are_the_networks_or_each_agents_own(critic):
    """``estimate``: under MAPPO every agent's training reward is the network's (the agents'
    sum) over ``reward_scale``, under IPPO its own; the path's done flags stand beside every
    agent, and each agent gets its own advantage."""
    learner = _marl(critic)
    paths, decisions = 3, 4
    td = torch.stack([_state(seed=s, paths=paths) for s in range(decisions)], dim=1)
    g = torch.Generator().manual_seed(7)
    td["next"] = td.clone()
    td["next", "agents", "reward"] = torch.randn(paths, decisions, N, 1, generator=g)
    td["next", "done"] = torch.zeros(paths, decisions, 1, dtype=torch.bool)
    td["next", "done"][:, -1] = True
    td["next", "terminated"] = td["next", "done"].clone()
    learner.estimate(td)
    own = td["next", "agents", "reward"]
    expected = own.sum(-2, keepdim=True).expand_as(own) if critic == "centralised" else own
    torch.testing.assert_close(td["next", "agents", "train_reward"], expected / 50.0)
    assert torch.equal(td["next", "agents", "done"], td["next", "done"][..., None, :].expand(
        paths, decisions, N, 1))
    assert td["agents", "advantage"].shape == (paths, decisions, N, 1)


# ---------------------------------------------------------------------------------- network maps
class _TakesOverWhenWorse(Policy):
    """Agent i takes over at ``nu_max`` iff its incident count exceeds every other agent's."""

    envs = ("network",)
    filters = True

    def __call__(self, td):
        counts = td.get(("agents", "incident_counts"))[..., 0]  # [n, N]
        others = torch.stack([torch.cat([counts[:, :i], counts[:, i + 1:]], 1).amax(1)
                              for i in range(counts.shape[1])], 1)
        nu = torch.where(counts > others, 4.0, 0.0)
        action = torch.stack([torch.full_like(nu, 0.5), torch.full_like(nu, 0.5), nu], -1)
        return td.set(("agents", "action"), action)


def test_network_map_rule_by_definition():
    """On a policy that takes over exactly when the agent's own load exceeds its neighbours',
    the map's take-over threshold is ``k' + 1`` for each neighbours' load ``k'`` (none at the
    grid's top), for the supervisor free or busy alike (the policy ignores it); under the Human
    and busy elsewhere with one supervisor the state cannot occur (no threshold); agent 0's
    neighbours hold the neighbours' load on 3 agents as on 2."""
    config = MapConfig(loads=4, times=[2.0])
    for agents in (2, 3):
        spec = EnvSpec(network=Network(agents=agents, supervisors=1))
        dmap = network_map(_TakesOverWhenWorse(), spec, config, name="stub")
        rule = dmap.rule()
        assert rule["take_back"][0, 0].tolist() == [1, 2, 3, 4, NONE]
        assert rule["take_back"][0, 1].tolist() == [1, 2, 3, 4, NONE]
        assert rule["hand_back"][0, 1].tolist() == [NONE] * 5
        assert torch.isnan(dmap.controls[0, HUMAN, 1]).all()
        assert not torch.isnan(dmap.controls[0, HUMAN, 0]).any()


NETWORK_CONFIGS = {  # the network study's seven configurations: (N, coupling, excitation scales)
    "N2_m1_c0": (2, 0.0, 1.0), "N2_m1_c0.5": (2, 0.5, 1.0), "N4_m1_c0": (4, 0.0, 1.0),
    "N4_m1_c0.1667": (4, 0.5 / 3, 1.0), "N8_m1_c0": (8, 0.0, 1.0),
    "N8_m1_c0.0714": (8, 0.5 / 7, 1.0), "N4_m1_c0_het": (4, 0.0, [1, 1, 1, 1.5]),
}


@pytest.mark.parametrize("name", NETWORK_CONFIGS)
def test_the_network_study_configurations(name):
    """``experiment=network_study +network=<name>``: network Hawkes-PPO at the paper budget on
    the configuration's N, m = 1, c = 0.5 / (N - 1) or 0 (the benchmarks' values exactly) and
    scales, every path saved for the pairing."""
    agents, coupling, scales = NETWORK_CONFIGS[name]
    s = check_train_config(_compose(["experiment=network_study", f"+network={name}"]))
    assert (s.env.agents, s.env.supervisors, s.env.coupling) == (agents, 1, coupling)
    assert s.env.agent_scales.excitation_scale == scales
    assert s.algo.name == "network_hawkes_ppo" and s.collector.total_transitions == 15_728_640
    assert s.eval.save_paths
