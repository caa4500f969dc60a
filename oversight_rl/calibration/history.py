"""What the log-likelihood needs from the incident histories, computed once: with the kernel an
exponential mixture on the fixed filter rates ``beta_k``, every parameter enters linearly
through numbers that depend on the log alone (docs/calibration.md).

For each incident ``n`` (type ``i_n`` at ``t_n``) and each exciting type ``j`` and rate ``k``:

* ``z[n, j, k] = sum over type-j incidents s < t_n of exp(-beta_k (t_n - s))`` (the filters),
* ``drive[n, j, k] = int_0^{t_n} (1 - e_bar(u)) Z^{k,j}(u) du`` (for the compensator at
  ``t_n``, the time-rescaling check),

and per stream ``drive_end[s, j, k]``, the same integral over its whole horizon. One pass over
each stream's incidents and effort changes, in time order (the filters decay by
``exp(-beta_k gap)`` and the integral gains ``(1 - e_bar) Z (1 - exp(-beta_k gap)) / beta_k``
over each gap): O(points x rates), vectorised across streams.

With a ``microstep``, the same numbers for the simulator's discretisation (docs/model.md 5):
the filters frozen at the start of each microstep ``m dt`` (so an incident sees only those of
earlier microsteps, at their exact ages), and the integral of the frozen filters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from oversight_rl.calibration.log import IncidentLog

_PIECE, _GRID, _INCIDENT, _END = 0, 1, 2, 3  # order of the points of one stream at one time


@dataclass(frozen=True)
class Histories:
    """The log's parameter-free numbers (shapes: ``n`` incidents, ``S`` streams, ``K`` rates).

    Attributes:
        rates: the filter rates ``beta_k`` ``[K]``.
        times, types, stream: each incident's time, type (0 S, 1 A) and stream ``[n]``,
            ordered by stream and time.
        keep: ``1 - e_bar`` at each incident ``[n]`` (the effort of the piece it falls in).
        z: the filters just before each incident ``[n, 2, K]`` (incidents at the same time do
            not excite each other).
        drive: ``int_0^{t_n} (1 - e_bar) Z du`` at each incident ``[n, 2, K]``.
        drive_end: the integral over each stream's horizon ``[S, 2, K]``.
        horizons: ``[S]``.
    """

    rates: np.ndarray
    times: np.ndarray
    types: np.ndarray
    stream: np.ndarray
    keep: np.ndarray
    z: np.ndarray
    drive: np.ndarray
    drive_end: np.ndarray
    horizons: np.ndarray


def histories(log: IncidentLog, rates: np.ndarray, ai_effort: float,
              microstep: float | None = None) -> Histories:
    """The numbers of :class:`Histories` for ``log`` with filter rates ``rates`` and the
    model's AI-regime effort ``ai_effort``; with ``microstep``, those of the simulator's
    frozen intensities (the module docstring)."""
    rates = np.asarray(rates, dtype=float)
    streams = log.streams
    n_streams, n_rates = len(streams), len(rates)
    # every point of every stream: piece starts (with their 1 - e_bar), the microstep grid,
    # incidents, the end
    parts = [(s.starts, s.times, _grid(s.horizon, microstep), s) for s in streams]
    time = np.concatenate([np.concatenate([p, g, t, [s.horizon]]) for p, t, g, s in parts])
    kind = np.concatenate([np.repeat([_PIECE, _GRID, _INCIDENT, _END], [len(p), len(g), len(t), 1])
                           for p, t, g, _ in parts])
    point_type = np.concatenate([np.concatenate([np.full(len(p) + len(g), -1), s.types, [-1]])
                                 for p, t, g, s in parts]).astype(int)
    owner = np.repeat(np.arange(n_streams), [len(p) + len(g) + len(t) + 1 for p, t, g, _ in parts])
    keep = np.concatenate([1.0 - s.effective_effort(ai_effort) for s in streams])
    order = np.lexsort((kind, time, owner))
    time, kind, owner, point_type = time[order], kind[order], owner[order], point_type[order]
    is_piece, is_incident = kind == _PIECE, kind == _INCIDENT
    # the piece in force at each point: the last piece start at or before it (pieces are
    # numbered in stream and time order, and each stream opens with one at time 0)
    piece = np.maximum.accumulate(np.where(is_piece, np.cumsum(is_piece) - 1, -1))
    point_keep = keep[piece]
    incident = np.full(len(time), -1)
    incident[is_incident] = np.arange(int(is_incident.sum()))  # incidents in time order
    sizes = np.bincount(owner, minlength=n_streams)
    slot = np.arange(len(time)) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    width = int(sizes.max())
    horizons = np.array([s.horizon for s in streams])
    # padded [stream, slot] tables; padding sits at the horizon and does nothing
    pad_time = np.repeat(horizons[:, None], width, axis=1)
    pad_keep = np.zeros((n_streams, width))
    pad_incident = np.full((n_streams, width), -1)
    pad_grid = np.zeros((n_streams, width), dtype=bool)
    pad_time[owner, slot], pad_keep[owner, slot] = time, point_keep
    pad_incident[owner, slot], pad_grid[owner, slot] = incident, kind == _GRID

    n = int(is_incident.sum())
    types = point_type[is_incident]
    z_out, drive_out = np.zeros((n, 2, n_rates)), np.zeros((n, 2, n_rates))
    z, drive = np.zeros((n_streams, 2, n_rates)), np.zeros((n_streams, 2, n_rates))
    frozen = np.zeros((n_streams, 2, n_rates))  # the filters at the microstep's start
    pending = np.zeros((n_streams, 2))  # incidents at the current time, not yet in z
    last_time, last_keep = np.zeros(n_streams), np.zeros(n_streams)
    rows = np.arange(n_streams)
    for m in range(width):
        gap = pad_time[:, m] - last_time
        moved = gap > 0
        z += (pending * moved[:, None])[:, :, None]
        pending[moved] = 0.0
        decay = np.exp(-np.multiply.outer(gap, rates))  # [S, K]
        if microstep is None:
            drive += last_keep[:, None, None] * z * ((1.0 - decay) / rates)[:, None, :]
        else:
            drive += (last_keep * gap)[:, None, None] * frozen
        z *= decay[:, None, :]
        grid = pad_grid[:, m]
        frozen[grid] = z[grid]
        hit = pad_incident[:, m] >= 0
        if hit.any():
            idx = pad_incident[hit, m]
            z_out[idx] = z[hit] if microstep is None else frozen[hit]
            drive_out[idx] = drive[hit]
            pending[rows[hit], types[idx]] += 1.0
        last_time, last_keep = pad_time[:, m], pad_keep[:, m]
    return Histories(rates=rates, times=time[is_incident], types=types,
                     stream=owner[is_incident], keep=point_keep[is_incident], z=z_out,
                     drive=drive_out, drive_end=drive, horizons=horizons)


def _grid(horizon: float, microstep: float | None) -> np.ndarray:
    """The microstep starts ``m dt < horizon`` (none in continuous time)."""
    if microstep is None:
        return np.zeros(0)
    return np.arange(int(np.ceil(horizon / microstep - 1e-9))) * microstep
