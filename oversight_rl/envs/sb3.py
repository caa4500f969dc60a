"""Stable-Baselines3 access to the batched simulator (the optional extra ``.[sb3]``).

SB3's algorithms take an SB3 ``VecEnv``, not a Gymnasium ``VectorEnv``. ``make_vec_env`` of
single Gymnasium envs steps every path through a simulator call of its own;
:class:`TurbulentOversightSB3VecEnv` steps all ``num_envs`` paths in one call of
:class:`~oversight_rl.envs.gym.TurbulentOversightVectorEnv` (numpy in and out).

Actions are normalised, as SB3 recommends: the action space is ``[-1, 1]^3`` (float32) and
``v`` maps affinely onto the physical control box,

    ``(a, e, nu) = (v + 1) / 2 * (action_max, effort_max, switch_rate_max)``

(the low bounds are 0; at baseline ``a = (v_0 + 1) / 2``, ``e = (v_1 + 1) / 2``,
``nu = 2 (v_2 + 1)``). ``v = -1`` is the zero control, ``v = 1`` the box's upper corner.
An action outside ``[-1, 1]`` (or NaN) raises ``ValueError``: nothing is clipped here (SB3's
PPO clips its Gaussian samples to the action space itself; SAC squashes them).

An episode ends at the horizon with ``done = True`` (a true termination: the terminal payoff is
in the last reward and the time is observed, so there is nothing to bootstrap;
``infos[i]["TimeLimit.truncated"]`` is False). The step that ends path ``i``'s episode returns
its next episode's first observation and the last one in ``infos[i]["terminal_observation"]``;
other infos are empty (the physical diagnostics, reward components included, are in the
Gymnasium vector env's info). ``VecMonitor`` adds each episode's return (the objective) and
length.

Seeding follows the simulator's common random numbers: one seed for all paths, which differ by
path id (path ``i`` is path ``i`` of the TorchRL env of
:func:`~oversight_rl.envs.factory.make_env` with that seed, episode by episode). ``seed(s)``
takes effect at the next ``reset()`` (as SB3 specifies; an SB3 model's ``seed=`` does this);
``reset()`` without a new seed starts every path's next episode (new noise).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from tensordict import TensorDictBase

try:
    from stable_baselines3.common.vec_env import VecEnv, unwrap_vec_normalize
except ImportError as err:  # the optional extra
    raise ImportError(
        "oversight_rl.envs.sb3 needs Stable-Baselines3: pip install -e '.[sb3]'"
    ) from err

from oversight_rl.common.checks import check_seed
from oversight_rl.envs.gym import Regimes, TurbulentOversightVectorEnv
from oversight_rl.envs.policy import Policy
from oversight_rl.envs.turbulent_oversight import ACTION_FIELDS
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.recommender import NominalRecommender
from oversight_rl.physics.regimes import AI, HUMAN


class TurbulentOversightSB3VecEnv(VecEnv):
    """``num_envs`` paths of one batched simulator as a Stable-Baselines3 ``VecEnv``.

    Observations are the 46-number policy observation of
    :class:`~oversight_rl.envs.gym.TurbulentOversightVectorEnv` (``[num_envs, 46]``, the
    simulator dtype), rewards ``[num_envs]`` float64, dones ``[num_envs]`` bool. The paths share
    one simulator, so ``get_attr`` returns the Gymnasium vector env's attribute once per
    requested index, and ``set_attr`` and ``env_method`` act on all paths together (indices
    must be None or every path).

    Args:
        num_envs: number of paths.
        params: model parameters (baseline if None).
        initial_regime: ``"split"`` (the first half Human, as the project's learners train),
            0 (Human), 1 (AI) or one entry per path; ``set_options({"initial_regime": r})``
            reassigns it at the next reset.
        filters: compute the filter bank (False: its 40 coordinates stay zero).
        dtype: simulator and observation dtype, ``"float32"`` or ``"float64"``.
        recommender: a prebuilt nominal recommender (built or loaded from its cache if None).
        device: torch device of the simulator.
        microstep: ``"eager"`` or ``"compiled"`` (numba, ``.[fast]``; equal to rounding).

    Examples:
        >>> env = TurbulentOversightSB3VecEnv(4, ModelParams(horizon=0.5))
        >>> env.seed(0)
        [0, 0, 0, 0]
        >>> env.reset().shape
        (4, 46)
        >>> obs, rewards, dones, infos = env.step(np.zeros((4, 3), dtype=np.float32))
        >>> rewards.shape, dones.dtype, infos[0]
        ((4,), dtype('bool'), {})
        >>> env.physical_action(np.array([[-1.0, 0.0, 1.0]]))
        array([[0. , 0.5, 4. ]])
    """

    def __init__(
        self,
        num_envs: int,
        params: ModelParams | None = None,
        initial_regime: Regimes = "split",
        filters: bool = True,
        dtype: str | torch.dtype = "float32",
        recommender: NominalRecommender | None = None,
        device: str = "cpu",
        microstep: str = "eager",
    ) -> None:
        self.vector_env = TurbulentOversightVectorEnv(
            num_envs, params, initial_regime, filters, dtype, recommender, device, microstep
        )
        box = self.vector_env.single_action_space
        self._low, self._width = box.low.astype(np.float64), (box.high - box.low).astype(np.float64)
        action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        super().__init__(self.vector_env.num_envs, self.vector_env.single_observation_space,
                         action_space)
        self._seed: int | None = None
        self._actions: np.ndarray | None = None

    # ------------------------------------------------------------------ actions
    def physical_action(self, actions: np.ndarray) -> np.ndarray:
        """The physical controls ``(a, e, nu)`` (float64) of normalised actions in ``[-1, 1]``."""
        return self._low + (np.asarray(actions, dtype=np.float64) + 1.0) * 0.5 * self._width

    def _checked(self, actions: np.ndarray) -> np.ndarray:
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs, 3):
            raise ValueError(
                f"actions must have shape ({self.num_envs}, 3) (one normalised (a, e, nu) per "
                f"path), got {actions.shape}"
            )
        bad = ~((actions >= -1.0) & (actions <= 1.0))  # NaN compares False: flagged too
        if bad.any():
            column = int(bad.any(0).nonzero()[0][0])
            value = actions[bad[:, column], column][0]
            raise ValueError(
                f"action component {column} ({ACTION_FIELDS[column]}, normalised) out of "
                f"[-1, 1] on {int(bad[:, column].sum())} path(s), e.g. {float(value)!r}; the "
                "env does not clip actions"
            )
        return actions

    # ------------------------------------------------------------------ the VecEnv API
    def seed(self, seed: int | None = None) -> list[int]:
        """Sets the seed of every path for the next ``reset()`` (a random one if None)."""
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
        self._seed = check_seed("seed", seed)
        return [self._seed] * self.num_envs

    def reset(self) -> np.ndarray:
        """Starts episode 0 of the seed set by ``seed()``, else every path's next episode."""
        obs, _ = self.vector_env.reset(seed=self._seed, options=self._regime_option())
        self._seed = None
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = self.physical_action(self._checked(actions))

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        obs, rewards, terminated, truncated, info = self.vector_env.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, rewards, dones, infos

    def close(self) -> None:
        self.vector_env.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.vector_env, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        self._all_paths(indices, f"set_attr({attr_name!r})")
        setattr(self.vector_env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: Any = None,
                   **method_kwargs) -> list[Any]:
        self._all_paths(indices, f"env_method({method_name!r})")
        result = getattr(self.vector_env, method_name)(*method_args, **method_kwargs)
        return [result] * self.num_envs

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))  # no Gymnasium wrapper inside

    # ------------------------------------------------------------------ helpers
    def _get_indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [int(indices)] if isinstance(indices, (int, np.integer)) else list(indices)

    def _all_paths(self, indices: int | Iterable[int] | None, what: str) -> None:
        if indices is not None and sorted(self._get_indices(indices)) != list(range(self.num_envs)):
            raise ValueError(
                f"{what}: the {self.num_envs} paths share one simulator; indices must be None "
                "(every path)"
            )

    def _regime_option(self) -> dict[str, Any]:
        """``set_options``' initial regimes as the vector env's reset option (none if unset)."""
        if not any(self._options):
            return {}
        if any(set(o) != {"initial_regime"} for o in self._options):
            raise ValueError(
                "set_options: the only option is 'initial_regime', for every path "
                f"(set_options({{'initial_regime': r}}) or one dict per path), got {self._options}"
            )
        regimes = [o["initial_regime"] for o in self._options]
        if all(repr(r) == repr(regimes[0]) for r in regimes):
            return {"initial_regime": regimes[0]}  # one assignment for the whole batch
        if any(isinstance(r, bool) or r not in (HUMAN, AI) for r in regimes):
            raise ValueError(
                "set_options: per-path initial_regime entries must be 0 (Human) or 1 (AI), got "
                f"{regimes}"
            )
        return {"initial_regime": np.asarray(regimes)}


class SB3Policy(Policy):
    """A trained SB3 model as a policy of the project's
    :class:`~oversight_rl.evaluation.evaluator.Evaluator` (its deterministic action, mapped to the
    physical controls; observations normalised as the ``VecNormalize`` wrapper of ``env``, if
    any, does).

    Args:
        model: the SB3 algorithm (``PPO``, ``SAC``, ...).
        env: the VecEnv the model was trained on (the adapter, possibly wrapped).
        starts: the starts the policy is evaluated on.
    """

    observation = "public"  # the adapter's observation

    def __init__(
        self, model: Any, env: VecEnv, starts: Sequence[str] = ("ai_start", "human_start")
    ):
        adapter = env.unwrapped
        if not isinstance(adapter, TurbulentOversightSB3VecEnv):
            raise TypeError(
                f"env must wrap a TurbulentOversightSB3VecEnv, got {type(adapter).__name__}"
            )
        self.model, self.adapter, self.starts = model, adapter, tuple(starts)
        self.normalize = unwrap_vec_normalize(env)

    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase:
        observation = tensordict.get("observation")
        obs = observation.detach().cpu().numpy()
        if self.normalize is not None:
            obs = self.normalize.normalize_obs(obs)
        actions, _ = self.model.predict(obs, deterministic=True)
        physical = torch.as_tensor(self.adapter.physical_action(actions))
        return tensordict.set("action", physical.to(observation.dtype).to(observation.device))

    def __repr__(self) -> str:
        return f"SB3Policy({type(self.model).__name__})"
