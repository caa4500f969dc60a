"""The nominal AI recommender ``a*(t, x)`` (docs/model.md section 4).

The AI solves a project-only problem (no incidents, no turbulence, no error, no switching),
``b in [0, b_max]``, ``sigma(b) = sigma0 + sigma1 b``, ``v(T, x) = g(x)``:

    0 = v_t + sup_b { (b - delta x) v_x + sigma(b)^2 v_xx / 2
                      + f(x) - k_AI - b^2 - (eta/2) sigma(b)^2 }.

Scheme (:func:`solve_hjb`): fully implicit Euler in time with Howard policy iteration at every
time step (each iteration solves one tridiagonal system), on ``x in [-x_max, x_max]``. The
drift is differenced centrally at the nodes where that keeps the scheme monotone for every
``b`` (``|b - delta x| dx <= sigma0^2``, i.e. ``x in [-8.7, 14.2]`` at the baseline with
``dx = 0.01``) and upwind elsewhere; the policy at each node maximises the *discrete*
Hamiltonian, so policy iteration is Newton's method on a monotone scheme and converges
(Bokanowski, Maroso and Zidani, SIAM J. Numer. Anal. 47, 2009). The scheme is second order in
``x`` where central and first order in ``t``. At ``x = +-x_max`` the affine asymptote
``v ~ p(t) x + c(t)`` is imposed as ``v_xx = 0``, ``v_x = p(t)`` (Neumann), with

    p(t) = f_lin / delta + (g_lin - f_lin / delta) exp(-delta (T - t)).

The drift points into the domain at both ends (``delta x_max > b_max`` is required), so the
boundary acts on the interior only through diffusion against that drift, in a layer of width
about ``sigma^2 / (2 |b - delta x|)``: at the baseline, moving the boundary from 40 to 12.5
changes ``v`` by less than 1e-12 at 0.2 inside it. ``x_max = 20`` leaves a wide margin around
the exported range ``|x| <= 12``.

The exported action is the spec's greedy control (:func:`greedy_action`) of the solved ``v``
with ``p = v_x`` (central difference) and ``q = v_xx``. Outside the exported x-range the
recommender uses the affine-tail action (:func:`tail_action`), the greedy control at ``q = 0``,
``p = p(t)``.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
from scipy.linalg import solve_banded

from oversight_rl.physics.params import ModelParams

SOLVER_VERSION = "fd-implicit-howard-v1"
AI_ACTION_COST = 1.0  # coefficient of a^2 in the AI operating cost c_1(a) = k_AI + a^2
POLICY_TOL = 1e-8  # policy iteration stops when an improvement moves b by at most this,
VALUE_TOL = 1e-12  # or an evaluation moves v by at most this (guards against near-ties in b)
MAX_POLICY_ITERATIONS = 50
CACHE_ENV_VAR = "OVERSIGHT_RL_CACHE"  # cache root; the recommender uses <root>/recommender
_PARAM_FIELDS = (
    "horizon",
    "action_max",
    "delta",
    "sigma0",
    "sigma1",
    "running_linear",
    "running_tanh",
    "terminal_linear",
    "terminal_tanh",
    "tanh_center",
    "ai_fixed_cost",
    "qv_penalty",
)


class HJBSolution(NamedTuple):
    """Finite-difference solution on ``t_grid x x_grid`` (``x_grid`` is the exported window).

    Attributes:
        t_grid: time nodes ``0, dt, ..., T``.
        x_grid: space nodes ``-x_out, ..., x_out``.
        value: ``v(t, x)``, shape ``(len(t_grid), len(x_grid))``.
        action: greedy ``a*(t, x)`` from central differences of ``v``, same shape.
    """

    t_grid: np.ndarray
    x_grid: np.ndarray
    value: np.ndarray
    action: np.ndarray


def _exp(z):
    return z.exp() if isinstance(z, torch.Tensor) else np.exp(z)


def _action_terms(b, q, params: ModelParams):
    """``-c b^2 + (q/2 - eta/2) sigma(b)^2``: the part of the Hamiltonian without the drift."""
    sigma = params.sigma0 + params.sigma1 * b
    return -AI_ACTION_COST * b * b + 0.5 * (q - params.qv_penalty) * sigma * sigma


def _stationary(p, q, params: ModelParams):
    """Stationary point of ``b p + _action_terms(b, q)``; 0 where that function is not concave."""
    s0, s1 = params.sigma0, params.sigma1
    curvature = 2.0 * AI_ACTION_COST - (q - params.qv_penalty) * s1 * s1
    return (p + (q - params.qv_penalty) * s0 * s1) / np.where(curvature > 0, curvature, np.inf)


def control_hamiltonian(b, p, q, params: ModelParams):
    """The b-dependent part ``H(b) = b p - b^2 + (q/2 - eta/2) (sigma0 + sigma1 b)^2``.

    The full Hamiltonian adds ``-delta x p + f(x) - k_AI``, which does not depend on ``b``.
    """
    return b * p + _action_terms(b, q, params)


def _best_candidate(candidates, objective) -> np.ndarray:
    """Node-wise maximiser of ``objective`` over a short tuple of candidate arrays."""
    best = candidates[0]
    best_h = objective(best)
    for b in candidates[1:]:
        h = objective(b)
        better = h > best_h
        best, best_h = np.where(better, b, best), np.where(better, h, best_h)
    return best


def greedy_action(p, q, params: ModelParams) -> np.ndarray:
    """Maximiser of :func:`control_hamiltonian` over ``b in [0, action_max]`` (docs/model.md
    section 4).

    Compares the endpoints and, where ``H`` is concave, the clipped stationary point
    ``(p + (q - eta) sigma0 sigma1) / (2 - (q - eta) sigma1^2)``.

    Args:
        p: ``v_x`` (array-like).
        q: ``v_xx`` (array-like, broadcastable with ``p``).
        params: model parameters.

    Returns:
        The maximiser, with the broadcast shape of ``p`` and ``q``.

    Examples:
        >>> float(greedy_action(0.32 + 2.08 * 0.25, 0.0, ModelParams()))
        0.25
    """
    p, q = np.broadcast_arrays(np.asarray(p, dtype=float), np.asarray(q, dtype=float))
    b_max = params.action_max
    candidates = (
        np.clip(_stationary(p, q, params), 0, b_max),
        np.zeros_like(p),
        np.full_like(p, b_max),
    )
    return _best_candidate(candidates, lambda b: control_hamiltonian(b, p, q, params))


def asymptotic_slope(t, params: ModelParams):
    """``p(t) = f_lin/delta + (g_lin - f_lin/delta) exp(-delta (T - t))``, the limit of ``v_x``.

    ``v_x(t, x) = E[int_t^T f'(Y_s) e^(-delta (s - t)) ds + g'(Y_T) e^(-delta (T - t))]`` for every
    control, and ``f'``, ``g'`` tend to the linear coefficients as ``|x| -> inf``.

    Works on floats, NumPy arrays and tensors.
    """
    steady = params.running_linear / params.delta
    return steady + (params.terminal_linear - steady) * _exp(-params.delta * (params.horizon - t))


def tail_action(t, params: ModelParams):
    """Affine-tail action ``clip((p(t) - eta sigma0 sigma1) / (2 + eta sigma1^2), 0, b_max)``.

    The greedy control with ``q = 0`` and ``p = p(t)`` (:func:`asymptotic_slope`); at the baseline
    ``(p(t) - 0.32) / 2.08``. Works on floats, NumPy arrays and tensors (``t`` is not clamped).
    """
    s0, s1, eta = params.sigma0, params.sigma1, params.qv_penalty
    p = asymptotic_slope(t if isinstance(t, torch.Tensor) else np.asarray(t, dtype=float), params)
    return ((p - eta * s0 * s1) / (2.0 * AI_ACTION_COST + eta * s1 * s1)).clip(0, params.action_max)


def _steps(length: float, step: float, name: str) -> int:
    n = round(length / step)
    if n < 1 or abs(n * step - length) > 1e-9 * length:
        raise ValueError(f"{name}={step} must divide {length} into a whole number of steps")
    return n


def _scheme_policy(fwd, bwd, curv, drift0, params: ModelParams) -> np.ndarray:
    """Maximiser over ``b`` of the discrete Hamiltonian of the scheme.

    ``h(b) = max(mu, 0) fwd + min(mu, 0) bwd + _action_terms(b, curv)`` with ``mu = b + drift0``
    (``fwd = bwd`` at the centrally differenced nodes). ``h`` is quadratic on each side of the
    kink ``b = -drift0``; the candidates are both endpoints and the stationary point of each
    piece clipped to that piece (which is the kink when the pieces are not concave).
    """
    b_max = params.action_max
    kink = np.clip(-drift0, 0, b_max)
    candidates = (
        np.clip(_stationary(bwd, curv, params), 0, kink),
        np.clip(_stationary(fwd, curv, params), kink, b_max),
        np.zeros_like(kink),
        np.full_like(kink, b_max),
    )

    def discrete_hamiltonian(b):
        mu = b + drift0
        return np.maximum(mu, 0) * fwd + np.minimum(mu, 0) * bwd + _action_terms(b, curv, params)

    return _best_candidate(candidates, discrete_hamiltonian)


def solve_hjb(
    params: ModelParams | None = None,
    dx: float = 0.01,
    dt: float = 0.005,
    *,
    x_max: float = 20.0,
    x_out: float = 12.0,
    dt_out: float = 0.01,
) -> HJBSolution:
    """Solve the nominal AI's HJB by the monotone implicit scheme of the module docstring.

    Args:
        params: model parameters (baseline if None).
        dx: space step, also the step of the returned window; must divide ``x_out`` and
            ``x_max``.
        dt: time step of the solver; must divide ``dt_out``.
        x_max: half-width of the computational domain; ``delta x_max > action_max`` is required
            so that the drift points into the domain at both ends.
        x_out: half-width of the returned window, ``x_out < x_max - dx``.
        dt_out: time step of the returned grid; must divide the horizon.

    Returns:
        The :class:`HJBSolution` on ``{0, dt_out, ..., T} x {-x_out, ..., x_out}``.

    Raises:
        ValueError: on steps that do not divide the ranges, or a domain that is too narrow.
        RuntimeError: if policy iteration does not converge at some time step.

    Examples:
        >>> t, x, v, a = solve_hjb(dx=0.05, dt=0.05, x_out=1.0, dt_out=0.1)
        >>> v.shape, a.shape
        ((81, 41), (81, 41))
    """
    params = params or ModelParams()
    n_out_t = _steps(params.horizon, dt_out, "dt_out")
    stride = _steps(dt_out, dt, "dt")
    n_x = _steps(x_max, dx, "dx")
    n_out = _steps(x_out, dx, "dx")
    if n_out >= n_x - 1:
        raise ValueError(f"x_out={x_out} must be smaller than x_max - dx = {x_max - dx}")
    if params.delta * x_max <= params.action_max:
        raise ValueError(f"x_max={x_max} must exceed action_max / delta for the drift to point in")

    x = dx * np.arange(-n_x, n_x + 1)
    t = np.linspace(0.0, params.horizon, n_out_t * stride + 1)
    drift0 = -params.delta * x
    running = params.running_reward(x) - params.ai_fixed_cost
    central = (
        np.maximum(np.abs(drift0), np.abs(params.action_max + drift0)) * dx <= params.sigma0**2
    )
    central[[0, -1]] = False
    window = slice(n_x - n_out - 1, n_x + n_out + 2)  # returned nodes plus one on each side

    def derivatives(v: np.ndarray, slope: float):
        d = np.diff(v) / dx
        fwd = np.concatenate((d, [slope]))
        bwd = np.concatenate(([slope], d))
        fwd[0] = bwd[-1] = slope  # Neumann data v_x = p(t) at both ends
        mid = 0.5 * (fwd + bwd)
        curv = np.zeros_like(v)
        curv[1:-1] = np.diff(d) / dx  # v_xx = 0 at both ends
        return np.where(central, mid, fwd), np.where(central, mid, bwd), curv

    def implicit_step(b: np.ndarray, v_next: np.ndarray, slope: float) -> np.ndarray:
        mu = b + drift0
        diffusion = 0.5 * (params.sigma0 + params.sigma1 * b) ** 2 / dx**2
        lower = diffusion + np.where(central, -mu / (2 * dx), np.maximum(-mu, 0) / dx)
        upper = diffusion + np.where(central, mu / (2 * dx), np.maximum(mu, 0) / dx)
        lower[[0, -1]] = upper[[0, -1]] = 0.0
        rhs = v_next + dt * (running + _action_terms(b, 0.0, params))
        rhs[[0, -1]] += dt * mu[[0, -1]] * slope
        banded = np.empty((3, len(x)))
        banded[0, 1:] = -dt * upper[:-1]
        banded[1] = 1.0 + dt * (lower + upper)
        banded[2, :-1] = -dt * lower[1:]
        return solve_banded((1, 1), banded, rhs, overwrite_ab=True, check_finite=False)

    def export(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w = v[window]
        p = (w[2:] - w[:-2]) / (2 * dx)
        q = (w[2:] - 2 * w[1:-1] + w[:-2]) / dx**2
        return w[1:-1], greedy_action(p, q, params)

    value = np.empty((n_out_t + 1, 2 * n_out + 1))
    action = np.empty_like(value)
    v = params.terminal_reward(x)
    value[-1], action[-1] = export(v)
    b = _scheme_policy(*derivatives(v, asymptotic_slope(params.horizon, params)), drift0, params)
    for n in range(len(t) - 2, -1, -1):
        slope = asymptotic_slope(t[n], params)
        v_next = v_old = v
        for _ in range(MAX_POLICY_ITERATIONS):  # Howard: evaluate the policy, then improve it
            v = implicit_step(b, v_next, slope)
            b_new = _scheme_policy(*derivatives(v, slope), drift0, params)
            converged = (
                np.max(np.abs(b_new - b)) <= POLICY_TOL or np.max(np.abs(v - v_old)) <= VALUE_TOL
            )
            b, v_old = b_new, v
            if converged:
                break
        else:
            raise RuntimeError(f"policy iteration did not converge at t={t[n]:.4f}")
        if n % stride == 0:
            value[n // stride], action[n // stride] = export(v)
    return HJBSolution(t[::stride], x[window][1:-1], value, action)


def default_cache_dir() -> Path:
    """``$OVERSIGHT_RL_CACHE/recommender``; the cache root defaults to ``~/.cache/oversight_rl``."""
    root = os.environ.get(CACHE_ENV_VAR) or Path.home() / ".cache" / "oversight_rl"
    return Path(root).expanduser() / "recommender"


class NominalRecommender:
    """The frozen nominal AI recommender ``a*(t, x)`` of docs/model.md section 4, as a lookup table.

    Construction solves the HJB with :func:`solve_hjb` (about 2 s at the default resolution)
    or loads the result from an ``.npz`` cache keyed by the relevant :class:`ModelParams`
    fields, the grid settings and :data:`SOLVER_VERSION`.

    Args:
        params: model parameters (baseline if None).
        dx: space step of the solver and of the table.
        dt: time step of the solver.
        dt_table: time step of the table; a whole multiple of ``dt``.
        x_max: half-width of the solver's domain.
        x_table: half-width of the table; outside it :meth:`action` uses the affine-tail action.
        cache_dir: cache folder (default :func:`default_cache_dir`).
        use_cache: read and write the cache; False always solves and writes nothing.

    Attributes:
        params: the model parameters.
        t_grid: time nodes of the table, float64 tensor.
        x_grid: space nodes of the table, float64 tensor.
        table: ``a*`` on ``t_grid x x_grid``, float64 tensor of shape
            ``(len(t_grid), len(x_grid))``.
        values: ``v`` on the same grid.
        cache_path: the cache file (None when ``use_cache`` is False).
        loaded_from_cache: whether the table came from the cache.

    Examples:
        >>> rec = NominalRecommender(dx=0.05, dt=0.05, dt_table=0.05, use_cache=False)
        >>> a = rec.action(torch.zeros(4096), torch.zeros(4096))
        >>> a.shape, round(a[0].item(), 2)
        (torch.Size([4096]), 0.3)
    """

    def __init__(
        self,
        params: ModelParams | None = None,
        *,
        dx: float = 0.01,
        dt: float = 0.005,
        dt_table: float = 0.01,
        x_max: float = 20.0,
        x_table: float = 12.0,
        cache_dir: str | Path | None = None,
        use_cache: bool = True,
    ) -> None:
        self.params = params or ModelParams()
        settings = {"dx": dx, "dt": dt, "x_max": x_max, "x_out": x_table, "dt_out": dt_table}
        key = json.dumps(
            {
                "version": SOLVER_VERSION,
                "ai_action_cost": AI_ACTION_COST,
                "tolerances": [POLICY_TOL, VALUE_TOL],
                "params": {name: float(getattr(self.params, name)) for name in _PARAM_FIELDS},
                "settings": settings,
            },
            sort_keys=True,
        )
        self.cache_path = None
        self.loaded_from_cache = False
        solution = None
        if use_cache:
            folder = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
            digest = hashlib.sha256(key.encode()).hexdigest()[:20]
            self.cache_path = folder / f"nominal_{digest}.npz"
            solution = _load(self.cache_path, key)
            self.loaded_from_cache = solution is not None
        if solution is None:
            solution = solve_hjb(self.params, **settings)
            if self.cache_path is not None:
                _save(self.cache_path, key, solution)

        self.t_grid = torch.from_numpy(solution.t_grid)
        self.x_grid = torch.from_numpy(solution.x_grid)
        self.table = torch.from_numpy(solution.action)
        self.values = torch.from_numpy(solution.value)
        self._dt = self.params.horizon / (len(solution.t_grid) - 1)
        self._dx, self._x_table = dx, x_table
        self._flat: dict[tuple[str, torch.device, torch.dtype], tuple[torch.Tensor, ...]] = {}

    def solves(self, params: ModelParams) -> bool:
        """Whether this recommender was solved for ``params`` (the fields the AI's own problem
        uses: horizon, dynamics, rewards, the AI cost and the QV penalty)."""
        return all(getattr(self.params, f) == getattr(params, f) for f in _PARAM_FIELDS)

    def action(self, t: torch.Tensor | float, x: torch.Tensor) -> torch.Tensor:
        """``a*(t, x)``: bilinear in the table, the affine-tail action outside its x-range.

        Args:
            t: time, a tensor broadcastable with ``x`` or a float; clamped to ``[0, T]``.
            x: project quality, a floating tensor of any shape.

        Returns:
            ``a*`` with the broadcast shape, and the dtype and device of ``x``.
        """
        t, x = self._prepare(t, x)
        inside = self._interpolate("action", t, x.clamp(-self._x_table, self._x_table))
        return torch.where(x.abs() <= self._x_table, inside, tail_action(t, self.params))

    def value(self, t: torch.Tensor | float, x: torch.Tensor) -> torch.Tensor:
        """``v(t, x)``: bilinear in the table, extended outside it along the asymptotic slope.

        Outside ``|x| <= x_table`` the value is ``v(t, +-x_table) + p(t) (x -+ x_table)``, the
        affine asymptote anchored at the table's edge (an approximation, as ``v_x`` reaches
        ``p(t)`` only as ``|x| -> inf``).

        Args:
            t: time, a tensor broadcastable with ``x`` or a float; clamped to ``[0, T]``.
            x: project quality, a floating tensor of any shape.

        Returns:
            ``v`` with the broadcast shape, and the dtype and device of ``x``.
        """
        t, x = self._prepare(t, x)
        edge = x.clamp(-self._x_table, self._x_table)
        return self._interpolate("value", t, edge) + asymptotic_slope(t, self.params) * (x - edge)

    def _prepare(self, t, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        t = torch.as_tensor(t, dtype=x.dtype, device=x.device).clamp(0.0, self.params.horizon)
        return torch.broadcast_tensors(t, x)

    def _interpolate(self, name: str, t: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """Bilinear interpolation of a table at ``t in [0, T]``, ``x in [-x_table, x_table]``."""
        a00, a01, a10, a11 = self._corners(name, x.device, x.dtype)
        n_t, n_x = self.table.shape
        u = t / self._dt
        s = (x + self._x_table) / self._dx
        i = u.floor().clamp_(0, n_t - 2)
        j = s.floor().clamp_(0, n_x - 2)
        k = i.long() * n_x + j.long()
        wu, wx = u - i, s - j
        low = torch.lerp(a00[k], a01[k], wx)
        return torch.lerp(low, torch.lerp(a10[k], a11[k], wx), wu)

    def _corners(
        self, name: str, device: torch.device, dtype: torch.dtype
    ) -> tuple[torch.Tensor, ...]:
        """The flattened table and its views shifted to the cell's other three corners."""
        key = (name, device, dtype)
        if key not in self._flat:
            grid = self.table if name == "action" else self.values
            flat = grid.reshape(-1).to(device=device, dtype=dtype)
            n_x = grid.shape[1]
            self._flat[key] = (flat, flat[1:], flat[n_x:], flat[n_x + 1 :])
        return self._flat[key]


def _load(path: Path, key: str) -> HJBSolution | None:
    if not path.is_file():
        return None
    with np.load(path) as data:
        if str(data["key"]) != key:
            return None
        return HJBSolution(data["t_grid"], data["x_grid"], data["value"], data["action"])


def _save(path: Path, key: str, solution: HJBSolution) -> None:
    """Write atomically (temporary file, then rename): concurrent runs never see a partial file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".npz", delete=False) as handle:
        np.savez(handle, key=np.array(key), **solution._asdict())
    os.replace(handle.name, path)
