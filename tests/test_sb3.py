"""The Stable-Baselines3 adapter (oversight_rl.envs.sb3) against SB3's expectations and the
project's own env: shapes and dtypes, auto-reset with ``terminal_observation``, seeding that
gives the TorchRL env's paths, SB3's PPO and SAC learning on it, and its models evaluated by the
project's Evaluator on the same paths as an SB3 rollout."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO, SAC
from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor, VecNormalize

from oversight_rl.envs.factory import EnvSpec, make_env
from oversight_rl.envs.sb3 import SB3Policy, TurbulentOversightSB3VecEnv
from oversight_rl.evaluation.evaluator import Evaluator
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.recommender import NominalRecommender
from oversight_rl.physics.regimes import AI, HUMAN

SMALL = ModelParams(horizon=0.5)  # 10 decisions
# several incidents per path and episode, so that jumps, counts and filters take part
BUSY = ModelParams(horizon=0.5, baseline_state=4.0, baseline_action=4.0)
DECISIONS = 10


@pytest.fixture(scope="module")
def recommender() -> NominalRecommender:
    return NominalRecommender(SMALL)  # the recommender does not depend on the baselines


def uniform_actions(n: int, steps: int, seed: int) -> np.ndarray:
    """Normalised actions, the switching rate kept low enough for episodes with few switches."""
    actions = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(steps, n, 3))
    actions[..., 2] = np.minimum(actions[..., 2], -0.5)
    return actions.astype(np.float32)


def test_shapes_dtypes_and_spaces(recommender):
    env = TurbulentOversightSB3VecEnv(6, SMALL, recommender=recommender)
    env.seed(3)
    obs = env.reset()
    assert obs.shape == (6, 46) and obs.dtype == np.float32
    assert env.observation_space.contains(obs[0])
    assert env.action_space.shape == (3,) and env.action_space.dtype == np.float32
    assert (env.action_space.low == -1).all() and (env.action_space.high == 1).all()
    obs, rewards, dones, infos = env.step(uniform_actions(6, 1, 0)[0])
    assert obs.shape == (6, 46) and obs.dtype == np.float32
    assert rewards.shape == (6,) and rewards.dtype == np.float64
    assert dones.shape == (6,) and dones.dtype == np.bool_ and not dones.any()
    assert infos == [{}] * 6
    assert env.render_mode is None and env.reset_infos == [{}] * 6
    # the initial regimes: "split" by default, the regime is coordinate 2 of the observation
    assert obs[:, 2].tolist() == [HUMAN] * 3 + [AI] * 3


def test_the_action_map_is_affine_onto_the_physical_box(recommender):
    params = ModelParams(horizon=0.5, action_max=2.0, switch_rate_max=3.0)
    env = TurbulentOversightSB3VecEnv(3, params, recommender=NominalRecommender(params))
    v = np.array([[-1.0, -1.0, -1.0], [0.0, 0.5, -0.5], [1.0, 1.0, 1.0]])
    np.testing.assert_array_equal(
        env.physical_action(v), [[0.0, 0.0, 0.0], [1.0, 0.75, 0.75], [2.0, 1.0, 3.0]]
    )


def test_paths_and_autoreset_equal_the_torchrl_env(recommender):
    """Two and a half episodes of 6 paths: the adapter's observations, rewards, dones and
    terminal observations are the TorchRL env's (the same seed, the physical actions) exactly,
    and SB3's terminal_observation is the episode's last observation, not the reset one."""
    n, steps, seed = 6, 25, 7
    actions = uniform_actions(n, steps, 1)
    env = TurbulentOversightSB3VecEnv(n, BUSY, recommender=recommender)
    assert env.seed(seed) == [seed] * n
    obs = env.reset()
    ref = make_env(EnvSpec(BUSY, recommender=recommender), n, "split", seed=seed)
    td = ref.reset()
    np.testing.assert_array_equal(obs, td["observation"].numpy())
    incidents = 0
    for k, v in enumerate(actions):
        obs, rewards, dones, infos = env.step(v)
        td["action"] = torch.as_tensor(env.physical_action(v), dtype=torch.float32)
        out, td = ref.step_and_maybe_reset(td)
        nxt = out["next"]
        np.testing.assert_array_equal(rewards, nxt["reward"].squeeze(-1).double().numpy())
        np.testing.assert_array_equal(dones, nxt["done"].squeeze(-1).numpy())
        np.testing.assert_array_equal(obs, td["observation"].numpy())
        assert dones.all() == ((k + 1) % DECISIONS == 0) and dones.all() == dones.any()
        incidents += int(nxt["incident_mask"].sum())
        for i, info in enumerate(infos):
            if dones[i]:
                assert info["TimeLimit.truncated"] is False
                np.testing.assert_array_equal(info["terminal_observation"],
                                              nxt["observation"][i].numpy())
                assert info["terminal_observation"][0] == pytest.approx(BUSY.horizon)
                assert obs[i, 0] == 0.0  # the next episode's first observation
            else:
                assert info == {}
    assert incidents > 20  # the paths carry incidents, not only diffusion


def test_reset_repeats_a_seed_and_otherwise_starts_new_episodes(recommender):
    env = TurbulentOversightSB3VecEnv(4, BUSY, recommender=recommender)
    v = uniform_actions(4, 3, 2)

    def play():
        return np.stack([env.step(a)[0] for a in v])

    env.seed(5)
    env.reset()
    first = play()
    env.reset()  # the next episode: new noise
    second = play()
    env.seed(5)
    env.reset()
    np.testing.assert_array_equal(play(), first)
    assert not np.array_equal(first, second)


def test_bad_actions_and_indices_raise_one_clear_error(recommender):
    env = TurbulentOversightSB3VecEnv(2, SMALL, recommender=recommender)
    env.reset()
    with pytest.raises(ValueError, match=r"component 2 \(switching intensity nu, normalised\) "
                                         r"out of \[-1, 1\] on 1 path\(s\), e\.g\. 1\.5"):
        env.step(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.5]]))
    with pytest.raises(ValueError, match=r"component 0 .* e\.g\. nan"):
        env.step(np.array([[np.nan, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    with pytest.raises(ValueError, match=r"shape \(2, 3\)"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="share one simulator"):
        env.set_attr("params", SMALL, indices=[0])
    with pytest.raises(ValueError, match=r"seed=-1 is out of range"):
        env.seed(-1)


@pytest.mark.parametrize("num_envs", [2.5, 4.0, "4", True, None, 0])
def test_a_number_of_envs_that_is_not_a_positive_integer_is_refused(num_envs):
    with pytest.raises(ValueError, match=f"num_envs={num_envs!r} is out of range; allowed: "
                                         r"integers in \[1, inf\)"):
        TurbulentOversightSB3VecEnv(num_envs, SMALL)
    assert TurbulentOversightSB3VecEnv(np.int64(3), SMALL).num_envs == 3


def test_get_attr_set_attr_env_method_and_wrappers(recommender):
    env = TurbulentOversightSB3VecEnv(3, SMALL, recommender=recommender)
    assert env.get_attr("params") == [SMALL] * 3 and env.get_attr("num_envs", [1]) == [3]
    assert env.has_attr("params") and not env.has_attr("no_such_attribute")
    env.set_attr("marker", 1.5)
    assert env.get_attr("marker", 0) == [1.5]
    assert env.env_method("__repr__")[0] == repr(env.vector_env)
    assert env.env_is_wrapped(object) == [False] * 3


def test_set_options_assigns_initial_regimes(recommender):
    env = TurbulentOversightSB3VecEnv(4, SMALL, recommender=recommender)
    env.set_options({"initial_regime": HUMAN})
    assert env.reset()[:, 2].tolist() == [HUMAN] * 4
    assert env.reset()[:, 2].tolist() == [HUMAN] * 4  # kept for later resets
    env.set_options([{"initial_regime": r} for r in (AI, HUMAN, AI, HUMAN)])
    assert env.reset()[:, 2].tolist() == [AI, HUMAN, AI, HUMAN]
    env.set_options({"initial_regime": "split"})
    assert env.reset()[:, 2].tolist() == [HUMAN, HUMAN, AI, AI]
    env.set_options({"horizon": 1.0})
    with pytest.raises(ValueError, match="the only option is 'initial_regime'"):
        env.reset()


def test_sb3_ppo_learns_through_its_own_wrappers(recommender):
    """A few hundred PPO transitions through VecCheckNan (SB3's check of every observation,
    reward and action) and VecMonitor (the episodes' returns: the summed rewards)."""
    env = TurbulentOversightSB3VecEnv(16, SMALL, recommender=recommender)
    wrapped = VecCheckNan(VecMonitor(env), raise_exception=True)
    model = PPO("MlpPolicy", wrapped, n_steps=DECISIONS, batch_size=80, n_epochs=2, gamma=1.0,
                seed=0, device="cpu")
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(3 * 16 * DECISIONS)
    assert model.num_timesteps == 480
    episodes = list(model.ep_info_buffer)
    assert len(episodes) == 48 and all(e["l"] == DECISIONS for e in episodes)
    assert all(-60.0 < e["r"] < 0.0 for e in episodes)  # an episode's objective, about -30
    assert any(not torch.equal(b, p) for b, p in zip(before, model.policy.parameters()))


def test_sb3_sac_learns_and_stores_terminal_observations(recommender):
    env = TurbulentOversightSB3VecEnv(8, SMALL, recommender=recommender)
    model = SAC("MlpPolicy", env, learning_starts=16, batch_size=32, buffer_size=1000,
                seed=0, device="cpu")
    model.learn(12 * 8)
    buffer = model.replay_buffer
    rows = buffer.pos
    assert rows == 12 and model.num_timesteps == 96
    dones = buffer.dones[:rows].astype(bool)
    assert dones.sum() == 8 and dones[DECISIONS - 1].all()  # every path ended at step 10
    # the stored next observation of the last transition is the episode's last observation
    np.testing.assert_array_equal(buffer.next_observations[DECISIONS - 1, :, 0], SMALL.horizon)
    np.testing.assert_array_equal(buffer.observations[DECISIONS, :, 0], 0.0)
    assert np.isfinite(model.logger.name_to_value.get("train/critic_loss", 0.0))


def test_the_evaluator_runs_an_sb3_model_on_the_paths_of_an_sb3_rollout(recommender):
    """SB3Policy in the project's Evaluator (AI start, seed 2024, paths 0..n-1) gives each path
    the return of the same model's deterministic rollout on the adapter seeded alike, with the
    observations normalised as VecNormalize does."""
    n = 8
    env = VecNormalize(TurbulentOversightSB3VecEnv(n, BUSY, initial_regime=AI,
                                                   recommender=recommender), norm_reward=False)
    model = PPO("MlpPolicy", env, n_steps=DECISIONS, batch_size=80, n_epochs=1, seed=1,
                device="cpu")
    model.learn(n * DECISIONS)
    env.training = False
    evaluator = Evaluator(EnvSpec(BUSY, recommender=recommender), paths=n, seed=2024,
                          starts=("ai_start",), progress=False)
    records = evaluator.run(SB3Policy(model, env, starts=("ai_start",)))["ai_start"]

    env.seed(2024)
    obs = env.reset()
    returns = np.zeros(n)
    for _ in range(DECISIONS):
        actions, _ = model.predict(obs, deterministic=True)
        obs, _, dones, _ = env.step(actions)
        returns += env.get_original_reward()
    assert dones.all()
    np.testing.assert_allclose(records["reward"].numpy(), returns, rtol=1e-12)
    assert records["switches"].sum() >= 0 and records["objective"].shape == (n,)
