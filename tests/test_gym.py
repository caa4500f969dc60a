"""Tests of the Gymnasium single and vector environments (oversight_rl.envs.gym)."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

from oversight_rl.envs.gym import (
    ENV_ID,
    TurbulentOversightGymEnv,
    TurbulentOversightVectorEnv,
    register_envs,
)
from oversight_rl.physics.params import REWARD_COMPONENTS, ModelParams
from oversight_rl.physics.recommender import NominalRecommender

SMALL = ModelParams(horizon=0.5)  # 10 decisions
# high baseline intensities: several incidents per path and episode, so the filters, counts and
# jumps take part in the path comparisons (the recommender does not depend on the baselines)
BUSY = ModelParams(horizon=0.5, baseline_state=4.0, baseline_action=4.0)
pytestmark = pytest.mark.filterwarnings(
    # the checker's advice on unbounded coordinates (X, a_raw) and on the physical action box
    "ignore:.*Box (action|observation) space:UserWarning"
)


@pytest.fixture(scope="module")
def recommender() -> NominalRecommender:
    return NominalRecommender(SMALL)


def random_actions(env_or_space, steps: int, seed: int) -> np.ndarray:
    """``steps`` actions drawn uniformly from a (single or batched) action Box."""
    space = getattr(env_or_space, "action_space", env_or_space)
    space.seed(seed)
    return np.stack([space.sample() for _ in range(steps)])


def single_stream(env, seed, actions, resets=None):
    """Plays ``actions`` with same-step autoreset, as the vector env does for one path.

    ``resets`` maps a step index to the options of a reset made just before that step.
    """
    obs, _ = env.reset(seed=seed)
    out = {"reset_obs": obs, "obs": [], "reward": [], "terminated": [], "final_obs": {},
           "intensity": [], "components": []}
    for k, action in enumerate(actions):
        if resets and k in resets:
            env.reset(options=resets[k])
        obs, reward, terminated, truncated, info = env.step(action)
        assert truncated is False
        out["intensity"].append(info["intensity"])
        out["components"].append([info["reward_components"][n] for n in REWARD_COMPONENTS])
        if terminated:
            out["final_obs"][k] = obs
            obs, _ = env.reset()
        out["obs"].append(obs)
        out["reward"].append(reward)
        out["terminated"].append(terminated)
    return {k: (v if isinstance(v, dict) else np.asarray(v)) for k, v in out.items()}


def components(info):
    return np.stack([info["reward_components"][n] for n in REWARD_COMPONENTS], axis=-1)


def vector_stream(envs, seed, actions, resets=None):
    """The vector env's stream; ``resets`` maps a step index to ``(mask, options)``."""
    obs, _ = envs.reset(seed=seed)
    out = {"reset_obs": obs, "obs": [], "reward": [], "terminated": [], "final_obs": {},
           "intensity": [], "components": []}
    for k, action in enumerate(actions):
        if resets and k in resets:
            mask, options = resets[k]
            envs.reset(options={"reset_mask": mask, **options})
        obs, reward, terminated, truncated, info = envs.step(action)
        assert not truncated.any()
        final = info.get("final_info", info)  # a terminating step's own info
        done = terminated[:, None]
        out["intensity"].append(np.where(done, final["intensity"], info["intensity"]))
        out["components"].append(np.where(done, components(final), components(info)))
        if terminated.any():
            assert (info["_final_obs"] == terminated).all()
            out["final_obs"][k] = info["final_obs"]
        out["obs"].append(obs)
        out["reward"].append(reward)
        out["terminated"].append(terminated)
    return {k: (v if isinstance(v, dict) else np.asarray(v)) for k, v in out.items()}


def assert_same_path(vector, i, single, dtype):
    """Path ``i`` of a vector stream is a single-env stream.

    Discrete outcomes (terminations, regimes, incident counts) agree exactly, continuous values
    to rounding: the simulator's BLAS mat-vecs (the excitation ``z @ weights``) round differently
    for different batch sizes (in the last bit). A different noise stream would differ at order
    one.
    """
    tol = {"float32": 1e-5, "float64": 1e-12}[dtype]
    discrete = [2, 3 + 2 * BUSY.n_filters, 4 + 2 * BUSY.n_filters]  # I, N^S, N^A
    np.testing.assert_array_equal(vector["reset_obs"][i], single["reset_obs"])
    np.testing.assert_array_equal(vector["obs"][:, i][:, discrete], single["obs"][:, discrete])
    np.testing.assert_array_equal(vector["terminated"][:, i], single["terminated"])
    for key in ("obs", "reward", "intensity", "components"):
        np.testing.assert_allclose(vector[key][:, i], single[key], rtol=tol, atol=tol, err_msg=key)
    done = {k for k, rows in vector["final_obs"].items() if rows[i] is not None}
    assert done == set(single["final_obs"])
    for k in done:
        np.testing.assert_allclose(vector["final_obs"][k][i], single["final_obs"][k], rtol=tol,
                                   atol=tol)


# ---------------------------------------------------------------------------------- single env
@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_env_checker_passes(recommender, dtype):
    env = gymnasium.make(ENV_ID, params=SMALL, recommender=recommender, dtype=dtype)
    check_env(env.unwrapped)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == env.observation_space.dtype == np.dtype(dtype)
    assert env.action_space.dtype == np.float32
    np.testing.assert_array_equal(env.action_space.low, [0, 0, 0])
    np.testing.assert_array_equal(env.action_space.high, [1, 1, 4])
    env.close()
    env.close()


def test_registration_is_idempotent():
    spec = gymnasium.spec(ENV_ID)  # registered when oversight_rl.envs was imported
    assert spec.entry_point == "oversight_rl.envs.gym:TurbulentOversightGymEnv"
    assert spec.vector_entry_point == "oversight_rl.envs.gym:TurbulentOversightVectorEnv"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # gymnasium warns when an id is registered again
        register_envs()
    assert gymnasium.spec(ENV_ID) is spec


def test_make_and_make_vec(recommender):
    env = gymnasium.make(ENV_ID, params=SMALL, recommender=recommender)
    assert isinstance(env.unwrapped, TurbulentOversightGymEnv)
    assert env.observation_space.shape == (46,) and env.action_space.shape == (3,)
    envs = gymnasium.make_vec(
        ENV_ID, num_envs=8, vectorization_mode="vector_entry_point", params=SMALL,
        recommender=recommender,
    )
    assert isinstance(envs, TurbulentOversightVectorEnv) and envs.num_envs == 8
    assert envs.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert envs.single_observation_space == env.observation_space
    assert envs.single_action_space == env.action_space
    assert envs.observation_space.shape == (8, 46) and envs.action_space.shape == (8, 3)
    obs, info = envs.reset(seed=0)
    assert obs.shape == (8, 46) and obs in envs.observation_space
    assert info["intensity"].shape == (8, 2) and info["_intensity"].all()
    obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
    assert reward.shape == terminated.shape == truncated.shape == (8,)
    assert set(info["reward_components"]) >= set(REWARD_COMPONENTS)
    envs.close()


def test_episode_terminates_at_the_horizon(recommender):
    env = TurbulentOversightGymEnv(SMALL, recommender=recommender)
    obs, info = env.reset(seed=3)
    assert obs[0] == 0.0 and obs[2] == 1.0  # t, AI regime
    actions = random_actions(env, SMALL.decisions_per_episode, seed=3)
    for k, action in enumerate(actions):
        obs, reward, terminated, truncated, info = env.step(action)
        assert isinstance(reward, float) and truncated is False
        assert terminated is (k == SMALL.decisions_per_episode - 1)
        assert reward == pytest.approx(sum(info["reward_components"].values()), abs=1e-5)
        assert isinstance(info["invalid"], bool) and info["intensity"].shape == (2,)
    assert obs[0] == pytest.approx(SMALL.horizon)
    assert info["reward_components"]["terminal_benefit"] != 0.0
    with pytest.raises(gymnasium.error.ResetNeeded, match=r"call reset\(\) after terminated"):
        env.step(actions[0])
    env.reset()
    env.step(actions[0])  # a reset makes the env steppable again


def test_compiled_microsteps_follow_the_eager_env(recommender):
    """``microstep="compiled"`` (the fast single env): two and a half episodes under random
    controls, the same regimes, counts and episode ends, the rest to float32 rounding."""
    pytest.importorskip("numba")
    env = TurbulentOversightGymEnv(BUSY, recommender=recommender)
    actions = random_actions(env, 25, 3)
    eager = single_stream(env, 4, actions)
    fast = single_stream(
        TurbulentOversightGymEnv(BUSY, recommender=recommender, microstep="compiled"), 4, actions
    )
    discrete = [2, 3 + 2 * BUSY.n_filters, 4 + 2 * BUSY.n_filters]  # I, N^S, N^A
    np.testing.assert_array_equal(fast["obs"][:, discrete], eager["obs"][:, discrete])
    np.testing.assert_array_equal(fast["terminated"], eager["terminated"])
    assert eager["obs"][:, discrete[1:]].max() > 0  # incidents happened
    for key in ("obs", "reward", "intensity", "components"):
        np.testing.assert_allclose(fast[key], eager[key], rtol=1e-4, atol=1e-4, err_msg=key)


def test_same_seed_same_path_and_reset_continues(recommender):
    episode = random_actions(TurbulentOversightGymEnv(BUSY, recommender=recommender), 10, 5)
    actions = np.concatenate([episode, episode])
    first, second = (
        single_stream(TurbulentOversightGymEnv(BUSY, recommender=recommender), 11, actions)
        for _ in range(2)
    )
    for key in ("obs", "reward", "terminated", "components"):
        np.testing.assert_array_equal(first[key], second[key])
    assert first["obs"][:, 3:45].sum() > 0  # incidents happened (filters and counts)
    # the unseeded reset after the first episode starts episode 1: same actions, other noise
    assert not np.array_equal(first["obs"][:9], first["obs"][10:19])
    assert not np.array_equal(first["reward"][:10], first["reward"][10:])
    other = single_stream(TurbulentOversightGymEnv(BUSY, recommender=recommender), 12, actions)
    assert not np.array_equal(first["obs"], other["obs"])
    # a never-seeded env draws its seed from OS entropy on the first reset
    rewards = set()
    for _ in range(2):
        env = TurbulentOversightGymEnv(BUSY, recommender=recommender)
        env.reset()
        rewards.add(env.step(actions[0])[1])
    assert len(rewards) == 2


def test_initial_regime_option_is_kept(recommender):
    env = TurbulentOversightGymEnv(SMALL, recommender=recommender)
    obs, _ = env.reset(seed=0, options={"initial_regime": 0})
    assert obs[2] == 0.0 and obs[-1] == 0.0  # Human mode: the recommendation entry is masked
    obs, _ = env.reset()
    assert obs[2] == 0.0
    obs, _ = env.reset(options={"initial_regime": 1})
    assert obs[2] == 1.0 and obs[-1] > 0.0
    with pytest.raises(ValueError, match="initial_regime"):
        env.reset(options={"initial_regime": 2})
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"regime": 0})


def test_out_of_box_actions_raise(recommender):
    env = TurbulentOversightGymEnv(SMALL, recommender=recommender)
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(np.zeros(3, dtype=np.float32))
    env.reset(seed=0)
    for bad in ([1.01, 0, 0], [0, -1e-3, 0], [0, 0, 4.0001], [0, 0, np.nan]):
        with pytest.raises(ValueError, match="out of its box"):
            env.step(np.array(bad, dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2, dtype=np.float32))
    env.step(env.action_space.high)  # the corner of the box is inside
    envs = TurbulentOversightVectorEnv(3, SMALL, recommender=recommender)
    envs.reset(seed=0)
    actions = np.zeros((3, 3), dtype=np.float32)
    actions[1, 2] = 4.5
    with pytest.raises(ValueError, match="out of its box"):
        envs.step(actions)
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros(3, dtype=np.float32))


def test_action_box_is_exact_for_bounds_float32_cannot_hold(recommender):
    # 0.3 is not a float32: the Box bound rounds down, so its samples fit a float64 simulator
    params = ModelParams(horizon=0.5, effort_max=0.3)
    env = TurbulentOversightGymEnv(params, dtype="float64", recommender=recommender)
    high = env.action_space.high
    assert float(high[1]) <= 0.3 < float(np.nextafter(high[1], np.float32(1)))
    env.reset(seed=0)
    env.step(high)
    with pytest.raises(ValueError, match="out of its box"):
        env.step(np.array([0.0, np.nextafter(high[1], np.float32(1)), 0.0], dtype=np.float32))
    # a float32 simulator's box is the float32 bound itself
    env32 = TurbulentOversightGymEnv(params, dtype="float32", recommender=recommender)
    assert env32.action_space.high[1] == np.float32(0.3)


# ---------------------------------------------------------------------------------- vector env
@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_vector_paths_are_single_paths(recommender, dtype):
    """Common random numbers: path i of the batch is the single env with path_id=i, through
    two episodes joined by the same-step autoreset."""
    n, steps = 4, 2 * BUSY.decisions_per_episode + 3
    envs = TurbulentOversightVectorEnv(n, BUSY, initial_regime=[0, 1, 0, 1], dtype=dtype,
                                       recommender=recommender)
    actions = random_actions(envs, steps, seed=1)
    vector = vector_stream(envs, 21, actions)
    assert vector["obs"][..., 3:45].sum() > 0  # incidents happened
    assert sorted(vector["final_obs"]) == [9, 19]
    for i in range(n):
        env = TurbulentOversightGymEnv(BUSY, initial_regime=i % 2, dtype=dtype,
                                       recommender=recommender, path_id=i)
        assert_same_path(vector, i, single_stream(env, 21, actions[:, i]), dtype)
    again = vector_stream(envs, 21, actions)
    for key in ("obs", "reward", "terminated", "components"):
        np.testing.assert_array_equal(vector[key], again[key])


def test_same_step_autoreset(recommender):
    n, T = 3, SMALL.decisions_per_episode
    envs = TurbulentOversightVectorEnv(n, SMALL, recommender=recommender)
    envs.reset(seed=2)
    actions = random_actions(envs, T + 1, seed=2)
    for k in range(T):
        obs, reward, terminated, truncated, info = envs.step(actions[k])
        assert terminated.all() == (k == T - 1) and not truncated.any()
    # the terminal step: its reward and terminated=True, the next episode's first observation
    np.testing.assert_array_equal(obs[:, 0], 0.0)
    np.testing.assert_array_equal(info["reward_components"]["terminal_benefit"], 0.0)
    assert info["_final_obs"].all() and info["_final_info"].all()
    final = np.stack(info["final_obs"])
    np.testing.assert_allclose(final[:, 0], SMALL.horizon)
    components = info["final_info"]["reward_components"]
    assert (components["terminal_benefit"] != 0).all()
    np.testing.assert_allclose(sum(components[c] for c in REWARD_COMPONENTS), reward, atol=1e-5)
    # the new episode runs at once (no skipped step) and carries no final entries
    obs, reward, terminated, truncated, info = envs.step(actions[T])
    assert not terminated.any() and "final_obs" not in info
    np.testing.assert_allclose(obs[:, 0], SMALL.decision_interval, rtol=1e-6)


def test_partial_reset_and_partial_autoreset(recommender):
    """reset_mask restarts one path (with a new initial regime) while the others continue; the
    paths then terminate on different steps, each autoreset alone."""
    n, steps = 3, 14
    envs = TurbulentOversightVectorEnv(n, BUSY, recommender=recommender)
    actions = random_actions(envs, steps, seed=4)
    mask = np.array([True, False, False])
    vector = vector_stream(envs, 5, actions, resets={4: (mask, {"initial_regime": 0})})
    assert sorted(vector["final_obs"]) == [9, 13]
    assert vector["terminated"][9].tolist() == [False, True, True]
    assert vector["terminated"][13].tolist() == [True, False, False]
    for i in range(n):
        env = TurbulentOversightGymEnv(BUSY, recommender=recommender, path_id=i)
        resets = {4: {"initial_regime": 0}} if mask[i] else None
        assert_same_path(vector, i, single_stream(env, 5, actions[:, i], resets), "float32")
    with pytest.raises(ValueError, match="reset_mask"):
        envs.reset(seed=1, options={"reset_mask": mask})
    with pytest.raises(TypeError, match="one int"):
        envs.reset(seed=[1, 2, 3])
