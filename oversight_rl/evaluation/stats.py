"""Summary statistics of per-path Monte Carlo records (docs/model.md section 8).

Inputs are 1-D torch tensors over paths (any dtype and device; the arithmetic is float64).
Outputs are plain Python floats, ints and dicts, so a summary can be written with ``json``;
undefined quantities are ``float("nan")`` (the writer turns them into ``null``).

Every interval is a 90% interval: the normal interval ``mean +- Z90 s / sqrt(n)`` with the
sample standard deviation (ddof=1) for path means, the influence-function interval for the
pooled conditional effort and the Wilson score interval for the burst probability.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import torch

from oversight_rl.common.masks import rows_with_any
from oversight_rl.physics.params import REWARD_COMPONENTS

Z90 = 1.6448536269514722  # standard normal 0.95 quantile (the spec rounds it to 1.64485)


RECORD_KEYS = (
    "objective",
    "terminal_quality",
    "volatility",
    "human_time",
    "human_effort",
    "switches",
    "incidents",
    "burst",
    "reward_components",
)


def _as_1d(x: torch.Tensor, name: str = "x") -> torch.Tensor:
    """``x`` as a non-empty 1-D float64 tensor."""
    x = torch.as_tensor(x).to(torch.float64)
    if x.ndim != 1 or x.numel() == 0:
        raise ValueError(f"{name} must be a non-empty 1-D tensor over paths, got {tuple(x.shape)}")
    return x


def _interval(mean: float, se: float, z: float) -> dict[str, float]:
    return {"mean": mean, "ci_low": mean - z * se, "ci_high": mean + z * se, "se": se}


def mean_interval(x: torch.Tensor, z: float = Z90) -> dict[str, float]:
    """Path mean with the normal interval ``mean +- z s / sqrt(n)``, ``s`` with ddof=1.

    With a single path the mean is that path's value and ``se``, ``ci_low`` and ``ci_high``
    are nan (a spread cannot be estimated from one sample).

    Args:
        x: per-path values, shape ``[n]``, ``n >= 1``.
        z: normal quantile of the interval.

    Returns:
        ``{"mean", "ci_low", "ci_high", "se"}``.

    Examples:
        >>> mean_interval(torch.tensor([1.0, 2.0, 3.0]))["mean"]
        2.0
    """
    x = _as_1d(x)
    n = x.numel()
    se = x.std(correction=1).item() / math.sqrt(n) if n > 1 else math.nan
    return _interval(x.mean().item(), se, z)


def percent_interval(x: torch.Tensor, total: float, z: float = Z90) -> dict[str, float]:
    """Interval of ``100 sum x / (n total)``, e.g. Human time ``100 sum T_H / (n T)``.

    Args:
        x: per-path amounts, shape ``[n]``.
        total: the per-path maximum (the horizon ``T`` for Human time).
        z: normal quantile of the interval.

    Returns:
        ``mean_interval`` of ``100 x / total``.
    """
    return mean_interval(100.0 * _as_1d(x) / total, z)


def ratio_interval(numer: torch.Tensor, denom: torch.Tensor, z: float = Z90) -> dict[str, float]:
    """Pooled ratio ``sum numer / sum denom`` with its influence-function interval.

    Used for the conditional effort ``e_hat = sum E_H / sum T_H``. The influence function is
    ``psi_p = (E_H,p - e_hat T_H,p) / mean(T_H)`` and ``se = std(psi) / sqrt(n)`` (ddof=1),
    the delta-method standard error of the ratio of means.

    When ``sum denom == 0`` (no Human time on any path, e.g. Pure AI) the ratio is undefined
    and every entry is nan. With a single path ``se`` and the interval are nan.

    Args:
        numer: per-path numerators ``E_H``, shape ``[n]``.
        denom: per-path denominators ``T_H``, shape ``[n]``.
        z: normal quantile of the interval.

    Returns:
        ``{"mean", "ci_low", "ci_high", "se"}``.
    """
    numer, denom = _as_1d(numer, "numer"), _as_1d(denom, "denom")
    if numer.shape != denom.shape:
        raise ValueError(f"numer {tuple(numer.shape)} and denom {tuple(denom.shape)} differ")
    if denom.sum().item() == 0.0:
        return _interval(math.nan, math.nan, z)
    ratio = (numer.sum() / denom.sum()).item()
    n = numer.numel()
    psi = (numer - ratio * denom) / denom.mean()
    se = psi.std(correction=1).item() / math.sqrt(n) if n > 1 else math.nan
    return _interval(ratio, se, z)


def wilson_interval(
    successes: torch.Tensor, scale: float = 100.0, z: float = Z90
) -> dict[str, float]:
    """Proportion of successes with its Wilson score interval.

    ``mean`` is the sample proportion (not the Wilson centre); all three numbers are
    multiplied by ``scale`` (100 for a percentage, 1 for a fraction).

    Args:
        successes: per-path booleans (or 0/1), shape ``[n]``.
        scale: multiplier of the returned numbers.
        z: normal quantile of the interval.

    Returns:
        ``{"mean", "ci_low", "ci_high"}``.

    Examples:
        >>> round(wilson_interval(torch.zeros(10, dtype=torch.bool), scale=1.0)["ci_high"], 5)
        0.21294
    """
    s = _as_1d(successes, "successes")
    n = s.numel()
    p = s.mean().item()
    z2n = z * z / n
    centre = (p + z2n / 2) / (1 + z2n)
    half = z / (1 + z2n) * math.sqrt(p * (1 - p) / n + z2n / (4 * n))
    return {
        "mean": scale * p,
        "ci_low": scale * max(centre - half, 0.0),
        "ci_high": scale * min(centre + half, 1.0),
    }


def paired_difference(x: torch.Tensor, y: torch.Tensor, z: float = Z90) -> dict[str, float]:
    """Mean of the paired path difference ``x - y`` with its normal interval.

    ``x`` and ``y`` are the same paths under two configurations (common random numbers), so
    the interval uses the spread of the differences, not of each sample.

    Args:
        x: per-path values of the first configuration, shape ``[n]``.
        y: per-path values of the second configuration, same shape.
        z: normal quantile of the interval.

    Returns:
        ``{"mean", "ci_low", "ci_high", "se"}`` of ``x - y``.

    Raises:
        ValueError: if the shapes differ.
    """
    x, y = _as_1d(x, "x"), _as_1d(y, "y")
    if x.shape != y.shape:
        raise ValueError(
            f"paired samples need the same paths: {tuple(x.shape)} vs {tuple(y.shape)}"
        )
    return mean_interval(x - y, z)


def _padded_times(
    times: torch.Tensor | Sequence[Sequence[float] | torch.Tensor],
    mask: torch.Tensor | None,
) -> torch.Tensor:
    """Incident times as a float64 ``[n, m]`` tensor with ``+inf`` in the unused slots."""
    if not isinstance(times, torch.Tensor):
        rows = [torch.as_tensor(t, dtype=torch.float64).reshape(-1) for t in times]
        padded = torch.full(
            (len(rows), max((r.numel() for r in rows), default=0)), math.inf, dtype=torch.float64
        )
        for i, r in enumerate(rows):
            padded[i, : r.numel()] = r
        return padded
    times = times.to(torch.float64)
    if times.ndim != 2:
        raise ValueError(f"times must be [n, m], got {tuple(times.shape)}")
    if mask is None:
        return times
    if mask.dtype != torch.bool:  # per-path counts: the first counts[p] slots are used
        mask = torch.arange(times.shape[1], device=times.device) < mask.reshape(-1, 1)
    return times.masked_fill(~mask, math.inf)


def burst_indicator(
    times: torch.Tensor | Sequence[Sequence[float] | torch.Tensor],
    mask: torch.Tensor | None = None,
    window: float = 1.0,
) -> torch.Tensor:
    """Whether each path has at least 3 incidents in some closed window of length ``window``.

    After sorting a path's times, a burst is ``t_{i+2} - t_i <= window`` for some ``i``
    (closed window: a spread of exactly ``window`` counts; the comparison is exact in float64).

    Args:
        times: combined (S and A) incident times, either a padded ``[n, m]`` tensor (any order
            within a row) or a list of ``n`` 1-D sequences.
        mask: for a padded tensor, a boolean ``[n, m]`` mask of the used slots or integer
            per-path counts ``[n]`` (the first ``counts[p]`` slots are used); ``None`` uses every
            slot. Ignored for a list.
        window: window length.

    Returns:
        Boolean tensor ``[n]``.

    Examples:
        >>> burst_indicator([[0.25, 1.25, 0.75], [0.0, 0.5]]).tolist()
        [True, False]
    """
    t = _padded_times(times, mask).sort(dim=1).values
    if t.shape[1] < 3:
        return torch.zeros(t.shape[0], dtype=torch.bool, device=t.device)
    return (t[:, 2:] - t[:, :-2] <= window).any(dim=1)  # inf - x and inf - inf never pass


TIME_TOLERANCE = 1e-6  # float32 incident times may step back by rounding across intervals


class BurstTracker:
    """Streaming :func:`burst_indicator` for an evaluator that sees incidents interval by interval.

    Keeps per path the last two incident times and the burst flag. Each ``update`` takes the
    incidents of the next interval; their order within a call is free, but no incident may be
    earlier than one already seen on the same path.

    Examples:
        >>> tracker = BurstTracker(n_paths=1)
        >>> tracker.update(torch.tensor([[0.75, 0.25]]), torch.tensor([[True, True]]))
        >>> tracker.update(torch.tensor([[1.25]]), torch.tensor([[True]]))
        >>> tracker.burst.tolist()
        [True]
    """

    def __init__(self, n_paths: int, window: float = 1.0, device: torch.device | str = "cpu"):
        self.window = window
        self.last_two = torch.full((n_paths, 2), -math.inf, dtype=torch.float64, device=device)
        self.burst = torch.zeros(n_paths, dtype=torch.bool, device=device)

    def update(self, times: torch.Tensor, mask: torch.Tensor) -> None:
        """Add one interval's incidents.

        Args:
            times: incident times ``[n, m]`` (unsorted within a row is fine).
            mask: boolean ``[n, m]`` of the used slots.

        Raises:
            ValueError: if a used time is earlier than the last time already seen on its path.
        """
        rows = rows_with_any(mask)  # most paths see no incident in a call
        if rows.numel() == 0:
            return
        mask, last_two = mask[rows], self.last_two[rows]
        new = times[rows].to(torch.float64).masked_fill(~mask, math.inf).sort(dim=1).values
        if (new[:, :1] < last_two[:, 1:] - TIME_TOLERANCE).any():
            raise ValueError("incident times must not go back in time across updates")
        t = torch.cat([last_two, new], dim=1)  # sorted: -inf placeholders, old, new, +inf
        self.burst[rows] |= (t[:, 2:] - t[:, :-2] <= self.window).any(dim=1)
        used = 2 + mask.sum(dim=1, keepdim=True)
        self.last_two[rows] = t.gather(1, torch.cat([used - 2, used - 1], dim=1))


def summarise(
    records: dict[str, torch.Tensor],
    horizon: float,
    valid_mask: torch.Tensor | None = None,
) -> dict:
    """Reported statistics of one configuration and start from its per-path records.

    Invalid paths are excluded from every statistic, counted in ``"invalid_paths"`` and
    announced by a warning. A path is valid if ``valid_mask`` is True (when given) and
    ``records["invalid"]`` is False (when present).

    Args:
        records: per-path tensors ``[n]``: ``objective``, ``terminal_quality``, ``volatility``,
            ``human_time`` (``T_H``), ``human_effort`` (``E_H``), ``switches``, ``incidents``,
            ``burst`` (bool), optionally ``invalid`` (bool), and ``reward_components``
            ``[n, 8]`` in the order of :data:`REWARD_COMPONENTS`.
        horizon: the horizon ``T``.
        valid_mask: optional boolean ``[n]``.

    Returns:
        ``{"objective", "terminal_quality", "volatility", "human_time_pct",
        "conditional_effort", "switches", "incidents", "burst_pct", "reward_components",
        "invalid_paths", "n_paths"}``; each statistic is an interval dict, ``reward_components``
        maps each name to an interval dict, the two counts are ints.

    Raises:
        KeyError: if a record is missing.
        ValueError: if shapes disagree or every path is invalid.
    """
    missing = [k for k in RECORD_KEYS if k not in records]
    if missing:
        raise KeyError(f"records lack {missing}")
    n = records["objective"].shape[0]
    for key in RECORD_KEYS + ("invalid",):
        if key in records and records[key].shape[0] != n:
            raise ValueError(f"records[{key!r}] has {records[key].shape[0]} paths, expected {n}")
    components = records["reward_components"]
    if tuple(components.shape) != (n, len(REWARD_COMPONENTS)):
        raise ValueError(
            f"reward_components must be [{n}, {len(REWARD_COMPONENTS)}], "
            f"got {tuple(components.shape)}"
        )
    valid = torch.ones(n, dtype=torch.bool, device=records["objective"].device)
    if valid_mask is not None:
        if tuple(valid_mask.shape) != (n,):
            raise ValueError(f"valid_mask must be [{n}], got {tuple(valid_mask.shape)}")
        valid &= valid_mask.to(device=valid.device, dtype=torch.bool)
    if "invalid" in records:
        valid &= ~records["invalid"].to(device=valid.device, dtype=torch.bool)

    n_valid = int(valid.sum().item())
    if n_valid == 0:
        raise ValueError(f"all {n} paths are invalid; nothing to summarise")
    if n_valid < n:
        warnings.warn(
            f"{n - n_valid} of {n} paths are invalid and excluded from the statistics",
            RuntimeWarning,
            stacklevel=2,
        )

    r = {k: records[k][valid] for k in RECORD_KEYS}
    out: dict = {
        "objective": mean_interval(r["objective"]),
        "terminal_quality": mean_interval(r["terminal_quality"]),
        "volatility": mean_interval(r["volatility"]),
        "human_time_pct": percent_interval(r["human_time"], horizon),
        "conditional_effort": ratio_interval(r["human_effort"], r["human_time"]),
        "switches": mean_interval(r["switches"]),
        "incidents": mean_interval(r["incidents"]),
        "burst_pct": wilson_interval(r["burst"], scale=100.0),
        "reward_components": {
            name: mean_interval(r["reward_components"][:, j])
            for j, name in enumerate(REWARD_COMPONENTS)
        },
    }
    out["invalid_paths"] = n - n_valid
    out["n_paths"] = n_valid
    return out


TABLE_COLUMNS = (
    ("objective", "objective"),
    ("terminal_quality", "X_T"),
    ("volatility", "volatility"),
    ("human_time_pct", "Human time %"),
    ("conditional_effort", "cond. effort"),
    ("switches", "switches"),
    ("incidents", "incidents"),
    ("burst_pct", "burst %"),
)


def format_cell(stat: dict[str, float] | None, digits: int = 3) -> str:
    """``mean [ci_low, ci_high]``; ``n/a`` for a missing statistic or nan (None in JSON)."""
    if stat is None:
        return "n/a"

    def num(v: float) -> str:
        return "n/a" if v is None or math.isnan(v) else f"{v:.{digits}f}"

    return f"{num(stat['mean'])} [{num(stat['ci_low'])}, {num(stat['ci_high'])}]"


def format_table(summaries: dict[str, dict], markdown: bool = False, digits: int = 3) -> str:
    """Table of summaries, one row per method or start, each cell ``mean [lo, hi]``.

    Args:
        summaries: ``{row_label: summarise(...) output}``.
        markdown: a markdown table instead of a fixed-width one.
        digits: decimals of every number; nan is shown as ``n/a``.

    Returns:
        The table, rows separated by newlines.
    """
    header = ["", *(title for _, title in TABLE_COLUMNS), "invalid"]
    rows = [
        [label, *(format_cell(s[key], digits) for key, _ in TABLE_COLUMNS), str(s["invalid_paths"])]
        for label, s in summaries.items()
    ]
    if markdown:
        lines = [header, ["---"] * len(header), *rows]
        return "\n".join("| " + " | ".join(line) + " |" for line in lines)
    widths = [max(len(line[j]) for line in [header, *rows]) for j in range(len(header))]
    return "\n".join(
        "  ".join(
            c.ljust(w) if j == 0 else c.rjust(w) for j, (c, w) in enumerate(zip(line, widths))
        )
        for line in [header, *rows]
    )


def summarise_network(records: dict[str, torch.Tensor], horizon: float, supervisors: int) -> dict:
    """Statistics of a network of agents from its per-path, per-agent records ``[n, N]``.

    A path with an invalid agent is invalid as a whole: excluded from every statistic and
    counted. ``"network"``: the total objective ``sum_i J^i``, the per-agent mean
    ``sum_i J^i / N``, the supervisors' utilisation ``100 sum_i T_H^i / (m T)``, the refused
    take-overs, switches and incidents summed over the agents; ``"agents"``: each agent's
    :func:`summarise` (its ``human_time_pct`` is its Human time) plus its ``"refused"``.

    Args:
        records: as for :func:`summarise`, each ``[n, N]`` (``reward_components``
            ``[n, N, 8]``), plus ``refused`` and ``invalid``.
        horizon: the horizon ``T``.
        supervisors: ``m``.

    Returns:
        ``{"network": {...}, "agents": {"agent_0": {...}, ...}, "invalid_paths", "n_paths"}``.
    """
    objective = records["objective"]
    if objective.ndim != 2:
        raise ValueError(f"network records are [n, N], got {tuple(objective.shape)}")
    n, agents = objective.shape
    valid = ~records["invalid"].to(torch.bool).any(-1)
    n_valid = int(valid.sum().item())
    if n_valid == 0:
        raise ValueError(f"all {n} paths are invalid; nothing to summarise")
    if n_valid < n:
        warnings.warn(f"{n - n_valid} of {n} paths have an invalid agent and are excluded from "
                      "the statistics", RuntimeWarning, stacklevel=2)

    def total(key: str) -> torch.Tensor:
        return records[key][valid].sum(-1)

    network = {
        "objective": mean_interval(total("objective")),
        "per_agent_objective": mean_interval(total("objective") / agents),
        "supervisor_utilisation_pct": percent_interval(total("human_time"),
                                                       supervisors * horizon),
        "refused": mean_interval(total("refused")),
        "switches": mean_interval(total("switches")),
        "incidents": mean_interval(total("incidents")),
    }
    per_agent = {}
    with warnings.catch_warnings():  # the invalid paths are announced once, above
        warnings.simplefilter("ignore", RuntimeWarning)
        for i in range(agents):
            agent = {k: v[:, i] for k, v in records.items() if k != "invalid"}
            per_agent[f"agent_{i}"] = {**summarise(agent, horizon, valid_mask=valid),
                                       "refused": mean_interval(records["refused"][valid, i])}
    return {"network": network, "agents": per_agent, "invalid_paths": n - n_valid,
            "n_paths": n_valid}


def headline(stats: dict) -> dict:
    """The statistics a run selects and reports by: a single agent's as they are; a network's
    (:func:`summarise_network`) its total objective, switches and incidents, with the
    supervisors' utilisation as its ``human_time_pct``.

    Examples:
        >>> s = {"network": {"objective": 1, "supervisor_utilisation_pct": 40},
        ...      "agents": {}, "invalid_paths": 0, "n_paths": 8}
        >>> headline(s)["human_time_pct"], headline(s)["invalid_paths"]
        (40, 0)
    """
    if "network" not in stats:
        return stats
    network = stats["network"]
    return {**network, "human_time_pct": network["supervisor_utilisation_pct"],
            "invalid_paths": stats["invalid_paths"], "n_paths": stats["n_paths"]}


NETWORK_COLUMNS = (
    ("objective", "objective (total)"),
    ("per_agent_objective", "objective per agent"),
    ("supervisor_utilisation_pct", "supervisor utilisation %"),
    ("refused", "refused take-overs"),
    ("switches", "switches"),
    ("incidents", "incidents"),
)


def format_network_table(summaries: dict[str, dict], digits: int = 3) -> str:
    """Markdown tables of network summaries (:func:`summarise_network`, one row per label):
    the network's statistics, then every agent's (:func:`format_table`, with its refused
    take-overs)."""
    header = ["", *(title for _, title in NETWORK_COLUMNS), "invalid"]
    rows = [[label, *(format_cell(s["network"][k], digits) for k, _ in NETWORK_COLUMNS),
             str(s["invalid_paths"])] for label, s in summaries.items()]
    lines = [header, ["---"] * len(header), *rows]
    network = "\n".join("| " + " | ".join(line) + " |" for line in lines)
    agents = {f"{label} / {name}": {**stats, "invalid_paths": s["invalid_paths"]}
              for label, s in summaries.items() for name, stats in s["agents"].items()}
    refused = "\n".join(f"* {label}: {format_cell(stats['refused'], digits)}"
                        for label, stats in agents.items())
    return "\n\n".join([network, "Per agent:", format_table(agents, markdown=True, digits=digits),
                        "Refused take-overs per agent:", refused])
