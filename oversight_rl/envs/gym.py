"""Gymnasium access to the turbulent-oversight simulator.

Both classes drive the batched TorchRL simulator built by
:func:`oversight_rl.envs.factory.make_env` (the simulator, the Hawkes filter bank and the
46-number policy observation of docs/model.md section 5); no physics lives here.

* :class:`TurbulentOversightGymEnv`: one path, a ``gymnasium.Env``.
* :class:`TurbulentOversightVectorEnv`: ``num_envs`` paths in one batched simulator, a
  ``gymnasium.vector.VectorEnv`` with same-step autoreset.

Importing :mod:`oversight_rl.envs` registers ``"oversight_rl/TurbulentOversight-v0"`` for
``gymnasium.make`` and ``gymnasium.make_vec``.

Seeding follows the simulator's common random numbers: the noise of a path depends only on the
seed, its path id and how many episodes it has started since the seed was set. ``reset(seed=s)``
sets the seed and starts episode 0; ``reset()`` starts the next episode (new noise). The first
reset of an env that was never seeded draws the seed from the env's ``np_random`` (OS entropy),
as Gymnasium specifies.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import TransformedEnv

from oversight_rl.common.checks import check_integer, check_seed
from oversight_rl.envs.factory import EnvSpec, make_env, torch_dtype
from oversight_rl.physics.params import REWARD_COMPONENTS, ModelParams, as_params
from oversight_rl.physics.recommender import NominalRecommender
from oversight_rl.physics.regimes import AI, HUMAN, initial_regimes

ENV_ID = "oversight_rl/TurbulentOversight-v0"
INFO_SCALARS = ("recommendation_error", "qv", "human_time", "human_effort", "switches")
Regimes = int | str | Sequence[int] | np.ndarray


def _make_env(
    params: ModelParams,
    batch_size: int,
    initial_regime: Regimes,
    filters: bool,
    dtype: str | torch.dtype,
    recommender: NominalRecommender | None,
    path_ids: torch.Tensor | None = None,
    device: str = "cpu",
    microstep: str = "eager",
) -> TransformedEnv:
    spec = EnvSpec(
        params, torch_dtype(dtype, "dtype"), device, recommender=recommender, microstep=microstep
    )
    regimes = initial_regimes(initial_regime, batch_size)
    return make_env(spec, batch_size, regimes, filters=filters, path_ids=path_ids)


def _action_box(env: TransformedEnv) -> spaces.Box:
    """The float32 Box of the simulator's action box, rounded inwards where float32 cannot hold
    a bound exactly, so that every float32 action the Box contains is inside the simulator's box
    in the simulator's own dtype."""
    box = env.action_spec.space
    low, high = (bound[0].double().cpu().numpy() for bound in (box.low, box.high))
    low32, high32 = low.astype(np.float32), high.astype(np.float32)
    low32 = np.where(low32 < low, np.nextafter(low32, np.float32(np.inf)), low32)
    high32 = np.where(high32 > high, np.nextafter(high32, np.float32(-np.inf)), high32)
    return spaces.Box(low32, high32, dtype=np.float32)


def _observation_box(env: TransformedEnv, params: ModelParams) -> spaces.Box:
    """``O = (t, X, I, Z (2 x n_filters, S first), N^S, N^A, 1{I=1} a_raw)`` with its sign
    constraints: t, the filters and the counts are non-negative, I is 0 or 1."""
    spec = env.observation_spec["observation"]
    size = spec.shape[-1]
    filters = 2 * int(params.n_filters)
    if size != filters + 6:
        raise RuntimeError(f"expected a {filters + 6}-number observation, the env has {size}")
    low, high = np.full(size, -np.inf), np.full(size, np.inf)
    low[0] = 0.0  # t
    low[2], high[2] = HUMAN, AI  # regime
    low[3 : 5 + filters] = 0.0  # filters, N^S, N^A
    dtype = np.float32 if spec.dtype == torch.float32 else np.float64
    return spaces.Box(low.astype(dtype), high.astype(dtype), dtype=dtype)


def _action_tensor(env: TransformedEnv, action: Any, shape: tuple[int, ...]) -> torch.Tensor:
    array = np.asarray(action)
    if array.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {array.shape}")
    return torch.as_tensor(array, device=env.device).to(env.action_spec.dtype).reshape(-1, 3)


def _numpy(tensor: torch.Tensor) -> np.ndarray:
    """A fresh array (never a view of a tensor the simulator may later update in place)."""
    return tensor.detach().cpu().numpy().copy()


def _info(td: TensorDictBase) -> dict[str, Any]:
    """Batched info arrays: true intensities, reward components by name, interval totals."""
    info = td.get("info")
    components = _numpy(info.get("reward_components"))
    out: dict[str, Any] = {"intensity": _numpy(info.get("intensity"))}
    out.update({key: _numpy(info.get(key).squeeze(-1)) for key in INFO_SCALARS})
    out["reward_components"] = {
        name: components[:, i].copy() for i, name in enumerate(REWARD_COMPONENTS)
    }
    out["invalid"] = _numpy(info.get("invalid").squeeze(-1))
    return out


def _path_info(info: dict[str, Any], i: int) -> dict[str, Any]:
    """Path ``i``'s info with Python scalars (and arrays for vector entries)."""
    return {
        key: _path_info(value, i)
        if isinstance(value, dict)
        else (value[i].item() if value.ndim == 1 else value[i].copy())
        for key, value in info.items()
    }


def _masked(info: dict[str, Any], mask: np.ndarray) -> dict[str, Any]:
    """Gymnasium's vector-info layout: each ``key`` with a boolean ``_key`` of the paths it
    describes (nested dicts likewise)."""
    out: dict[str, Any] = {}
    for key, value in info.items():
        out[key] = _masked(value, mask) if isinstance(value, dict) else value
        out[f"_{key}"] = mask.copy()
    return out


def _reset_options(options: dict[str, Any] | None, allowed: tuple[str, ...]) -> dict[str, Any]:
    options = dict(options or {})
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise ValueError(f"unknown reset options {unknown}; allowed: {list(allowed)}")
    return options


class TurbulentOversightGymEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """One path of the turbulent-oversight simulator as a Gymnasium environment.

    The observation is the spec's 46-number vector (section 5) in the simulator dtype; the
    action is the physical control ``(a, e, nu)`` in
    ``[0, action_max] x [0, effort_max] x [0, switch_rate_max]`` (float32); an action outside
    that box raises ``ValueError`` (never clipped). One step is one decision interval; the
    episode terminates at the horizon (``truncated`` is always False). ``info`` holds what a
    learner never observes: the true ``intensity`` (S, A), the ``recommendation_error`` R, the
    quadratic variation ``qv``, the ``reward_components`` by name (they sum to the reward), the
    interval's ``human_time``, ``human_effort`` and ``switches``, and ``invalid`` (the path broke
    a simulator bound).

    Args:
        params: model parameters (baseline if None).
        initial_regime: 0 (Human) or 1 (AI); ``reset(options={"initial_regime": r})`` reassigns
            it for that and every later reset.
        filters: compute the filter bank (False: its 40 coordinates stay zero).
        dtype: simulator and observation dtype, ``"float32"`` or ``"float64"`` (or torch dtype).
        recommender: a prebuilt nominal recommender (built or loaded from its cache if None).
        path_id: the path's noise identity (path ``i`` of :class:`TurbulentOversightVectorEnv`
            under the same seed and actions is this env with ``path_id=i``).
        microstep: ``"eager"`` or ``"compiled"`` (numba, ``.[fast]``: the interval in one
            compiled call, several times faster for one path; equal to rounding, not bit for
            bit, see :class:`~oversight_rl.physics.Simulator`).

    Examples:
        >>> env = TurbulentOversightGymEnv(ModelParams(horizon=0.5))
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape, sorted(info["reward_components"])[:2]
        ((46,), ['ai_cost', 'human_cost'])
        >>> obs, reward, terminated, truncated, info = env.step(np.array([0.5, 0.5, 0.0]))
        >>> terminated, truncated
        (False, False)
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        params: ModelParams | None = None,
        initial_regime: int = AI,
        filters: bool = True,
        dtype: str | torch.dtype = "float32",
        recommender: NominalRecommender | None = None,
        path_id: int = 0,
        microstep: str = "eager",
    ) -> None:
        self.params = as_params(params)  # a ModelParams, or a dict of its fields
        self.path_id = int(path_id)
        self._env = _make_env(
            self.params, 1, initial_regime, filters, dtype, recommender,
            path_ids=torch.tensor([self.path_id]), microstep=microstep,
        )
        self.observation_space = _observation_box(self._env, self.params)
        self.action_space = _action_box(self._env)
        self._td: TensorDictBase | None = None
        self._ended = False
        self._seeded = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Starts an episode: episode 0 of ``seed`` if given, else the path's next episode.

        Args:
            seed: the simulator seed (common random numbers: the same seed, the same path).
            options: may hold ``initial_regime`` (0 or 1), kept for later resets.
        """
        options = _reset_options(options, ("initial_regime",))
        if seed is not None:
            seed = check_seed("seed", seed)
        super().reset(seed=seed)
        if seed is not None or not self._seeded:
            self._env.set_seed(seed if seed is not None else int(self.np_random.integers(2**32)))
            self._seeded = True
        request = TensorDict({}, batch_size=[1], device=self._env.device)
        if "initial_regime" in options:
            regime = initial_regimes(options["initial_regime"], 1).to(self._env.device)
            request.set("initial_regime", regime[:, None])
        self._td = self._env.reset(request)
        self._ended = False
        return _numpy(self._td.get("observation"))[0], _path_info(_info(self._td), 0)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Advances one decision interval under the physical control ``(a, e, nu)``."""
        if self._td is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        if self._ended:
            raise gymnasium.error.ResetNeeded(
                "the episode has ended (terminated or truncated): call reset() after "
                "terminated/truncated before the next step()"
            )
        self._td.set("action", _action_tensor(self._env, action, (3,)))
        nxt = self._env.step(self._td).get("next")
        self._td = self._env.step_mdp(self._td)
        terminated, truncated = bool(nxt.get("terminated")), bool(nxt.get("truncated"))
        self._ended = terminated or truncated
        return (
            _numpy(nxt.get("observation"))[0],
            float(nxt.get("reward")),
            terminated,
            truncated,
            _path_info(_info(nxt), 0),
        )

    def close(self) -> None:
        """Releases the simulator (closing twice is allowed)."""
        self._env.close(raise_if_closed=False)
        self._td = None


class TurbulentOversightVectorEnv(VectorEnv):
    """``num_envs`` paths in one batched simulator, as a Gymnasium vector environment.

    Spaces, observations and info entries are those of :class:`TurbulentOversightGymEnv` with a
    leading path dimension; the info follows Gymnasium's vector layout (each ``key`` comes with a
    boolean ``_key`` of the paths it describes). Path ``i`` has noise identity ``i``: under the
    same seed and actions it is :class:`TurbulentOversightGymEnv` with ``path_id=i``, episode by
    episode.

    Autoreset is ``AutoresetMode.SAME_STEP`` (TorchRL's ``step_and_maybe_reset``; a batched
    simulator cannot hold back the paths that a next-step reset would skip): the step on which a
    path terminates returns that step's reward and ``terminated=True`` together with the first
    observation of its next episode; its last observation is in ``info["final_obs"]`` and that
    step's info in ``info["final_info"]`` (masked by ``info["_final_obs"]`` and
    ``info["_final_info"]``), while the top-level info of that path describes the new episode.
    ``reset(options={"reset_mask": mask})`` resets only the masked paths (the others continue).

    Args:
        num_envs: number of paths.
        params: model parameters (baseline if None).
        initial_regime: 0 (Human), 1 (AI), ``"split"`` (first half Human) or one entry per
            path; ``reset(options={"initial_regime": ...})`` reassigns it for the paths reset
            then and every later reset.
        filters: compute the filter bank (False: its 40 coordinates stay zero).
        dtype: simulator and observation dtype, ``"float32"`` or ``"float64"`` (or torch dtype).
        recommender: a prebuilt nominal recommender (built or loaded from its cache if None).
        device: torch device of the simulator.
        microstep: ``"eager"`` or ``"compiled"`` (as for :class:`TurbulentOversightGymEnv`).

    Examples:
        >>> envs = TurbulentOversightVectorEnv(4, ModelParams(horizon=0.5))
        >>> obs, info = envs.reset(seed=0)
        >>> obs.shape, info["intensity"].shape
        ((4, 46), (4, 2))
        >>> obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        >>> reward.shape, terminated.dtype
        ((4,), dtype('bool'))
    """

    metadata: ClassVar[dict[str, Any]] = {
        "autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []
    }

    def __init__(
        self,
        num_envs: int = 1,
        params: ModelParams | None = None,
        initial_regime: Regimes = AI,
        filters: bool = True,
        dtype: str | torch.dtype = "float32",
        recommender: NominalRecommender | None = None,
        device: str = "cpu",
        microstep: str = "eager",
    ) -> None:
        self.num_envs = check_integer("num_envs", num_envs, 1)
        self.params = as_params(params)  # a ModelParams, or a dict of its fields
        self._env = _make_env(
            self.params, self.num_envs, initial_regime, filters, dtype, recommender,
            device=device, microstep=microstep,
        )
        self.single_observation_space = _observation_box(self._env, self.params)
        self.single_action_space = _action_box(self._env)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._td: TensorDictBase | None = None
        self._seeded = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Starts episodes: episode 0 of ``seed`` on every path if given, else each reset
        path's next episode.

        Args:
            seed: one simulator seed for all paths (they differ by path id, not by seed).
            options: may hold ``reset_mask`` (bool array ``[num_envs]``: reset only these paths;
                not with ``seed``) and ``initial_regime`` (as in the constructor).
        """
        options = _reset_options(options, ("reset_mask", "initial_regime"))
        mask = self._reset_mask(options.get("reset_mask"), seed)
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise TypeError(
                f"seed must be one int for all paths (common random numbers), got {seed!r}"
            )
        super().reset(seed=None if seed is None else check_seed("seed", seed))
        if seed is not None or not self._seeded:
            self._env.set_seed(
                int(seed) if seed is not None else int(self.np_random.integers(2**32))
            )
            self._seeded = True
        base = self._env.base_env
        reset = torch.as_tensor(mask, device=self._env.device)
        if mask.all():
            request = TensorDict({}, batch_size=[self.num_envs], device=self._env.device)
        else:
            request = self._td.set("_reset", reset[:, None])
        if "initial_regime" in options:
            regimes = initial_regimes(options["initial_regime"], self.num_envs).to(self._env.device)
            request.set("initial_regime", torch.where(reset, regimes, base.initial_regime)[:, None])
        self._td = self._env.reset(request)
        return _numpy(self._td.get("observation")), _masked(_info(self._td), mask)

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advances every path by one decision interval (``actions`` of shape
        ``[num_envs, 3]``) and resets the paths that terminated (same-step autoreset)."""
        if self._td is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        self._td.set("action", _action_tensor(self._env, actions, (self.num_envs, 3)))
        td, self._td = self._env.step_and_maybe_reset(self._td)
        nxt = td.get("next")
        terminated = _numpy(nxt.get("terminated").squeeze(-1))
        truncated = _numpy(nxt.get("truncated").squeeze(-1))
        info = _masked(_info(self._td), np.ones(self.num_envs, dtype=bool))
        done = terminated | truncated
        if done.any():
            final = _numpy(nxt.get("observation"))
            info["final_obs"] = np.fromiter(
                (row if d else None for row, d in zip(final, done)), dtype=object,
                count=self.num_envs,
            )
            info["_final_obs"] = done.copy()
            info["final_info"] = _masked(_info(nxt), done)
            info["_final_info"] = done.copy()
        reward = _numpy(nxt.get("reward").squeeze(-1)).astype(np.float64)
        return _numpy(self._td.get("observation")), reward, terminated, truncated, info

    def close_extras(self, **kwargs: Any) -> None:
        """Releases the simulator."""
        self._env.close(raise_if_closed=False)
        self._td = None

    def _reset_mask(self, mask: np.ndarray | None, seed: int | None) -> np.ndarray:
        if mask is None:
            return np.ones(self.num_envs, dtype=bool)
        if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_:
            raise TypeError(f"options['reset_mask'] must be a numpy bool array, got {mask!r}")
        if mask.shape != (self.num_envs,) or not mask.any():
            raise ValueError(
                f"options['reset_mask'] must have shape ({self.num_envs},) and a True entry, "
                f"got {mask}"
            )
        if not mask.all() and (seed is not None or self._td is None):
            raise ValueError(
                "a partial reset_mask needs running episodes and no seed (the seed is shared by "
                "all paths: reset them all)"
            )
        return mask.copy()


def register_envs() -> None:
    """Registers :data:`ENV_ID` (single and vector entry points) unless already registered."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point=f"{__name__}:TurbulentOversightGymEnv",
            vector_entry_point=f"{__name__}:TurbulentOversightVectorEnv",
        )


register_envs()
