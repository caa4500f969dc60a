"""Every path's objective of an evaluation (``paths.csv``), and the paired contrast of two runs
on the same common-noise paths (docs/model.md section 11.7).

``eval.save_paths=true`` writes the file into the run folder: one row per start and path, with
the columns ``seed, start, path, invalid, objective`` (on a network the network total) and, on
a network, ``agent_0 ... agent_{N-1}`` (each agent's objective). Two runs of the same seed and
number of paths drew path ``p`` of a start from the same streams, so their difference is taken
path by path (:func:`paired_runs`, the evaluator's
:func:`~oversight_rl.evaluation.evaluator.paired_contrast` of the two files), on the paths
valid in both.
"""

from __future__ import annotations

import csv
from pathlib import Path

import torch

from oversight_rl.evaluation.evaluator import paired_contrast

PATHS_FILE = "paths.csv"


def write_paths(folder: Path | str, records: dict[str, dict], seed: int) -> Path:
    """Write ``paths.csv`` of the evaluator's records (``{start: records}``, objectives ``[n]``
    or per agent ``[n, N]``) into ``folder``; returns its path."""
    rows = []
    for start, rec in records.items():
        objective = rec["objective"].double()
        agents = objective if objective.dim() == 2 else None
        total = objective.sum(-1) if agents is not None else objective
        invalid = rec["invalid"].bool()
        invalid = invalid.any(-1) if invalid.dim() == 2 else invalid  # a path, all its agents
        for p in range(len(total)):
            row = {"seed": seed, "start": start, "path": p, "invalid": int(invalid[p]),
                   "objective": repr(float(total[p]))}
            if agents is not None:
                row.update({f"agent_{i}": repr(float(v)) for i, v in enumerate(agents[p])})
            rows.append(row)
    path = Path(folder) / PATHS_FILE
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path


def read_paths(folder: Path | str) -> dict:
    """``{"seed": int, start: {"objective": [n], "invalid": [n] bool, "agents": [n, N] or
    None}}`` of a run folder's ``paths.csv``.

    Raises:
        ValueError: if there is none (the run was not made with ``eval.save_paths=true``) or
            it is not the file an evaluation writes.
    """
    path = Path(folder) / PATHS_FILE
    if not path.is_file():
        raise ValueError(f"{path} does not exist; allowed: a run folder evaluated with "
                         "eval.save_paths=true")
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    columns = ("seed", "start", "path", "invalid", "objective")
    if not rows or any(c not in rows[0] for c in columns):
        raise ValueError(f"{path} lacks the columns {list(columns)}; allowed: the paths.csv an "
                         "evaluation writes")
    seeds = {row["seed"] for row in rows}
    if len(seeds) != 1:
        raise ValueError(f"{path} holds the seeds {sorted(seeds)}; allowed: one run's paths")
    agents = sorted((c for c in rows[0] if c.startswith("agent_")), key=lambda c: int(c[6:]))
    out: dict = {"seed": int(seeds.pop())}
    for start in dict.fromkeys(row["start"] for row in rows):
        mine = [row for row in rows if row["start"] == start]
        if [int(row["path"]) for row in mine] != list(range(len(mine))):
            raise ValueError(f"{path}: the paths of {start} are not 0, 1, ..., n - 1; allowed: "
                             "the paths.csv an evaluation writes")
        out[start] = {
            "objective": torch.tensor([float(row["objective"]) for row in mine],
                                      dtype=torch.float64),
            "invalid": torch.tensor([row["invalid"] == "1" for row in mine]),
            "agents": torch.tensor([[float(row[c]) for c in agents] for row in mine],
                                   dtype=torch.float64) if agents else None,
        }
    return out


def paired_runs(x: Path | str, y: Path | str, start: str, agent: int | None = None
                ) -> dict[str, float]:
    """The mean of ``x - y`` over the common-noise paths of ``start`` valid in both runs, with
    its 90% interval from the paired differences (``{"mean", "ci_low", "ci_high", "se"}``).

    Args:
        x, y: run folders with a ``paths.csv`` each.
        start: ``"ai_start"`` or ``"human_start"``.
        agent: one agent's objective (a network run); None: the objective (network total).

    Raises:
        ValueError: if the runs were made on other seeds or numbers of paths, one lacks the
            start or the agent, or no path is valid in both.
    """
    a, b = read_paths(x), read_paths(y)
    if a["seed"] != b["seed"]:
        raise ValueError(f"{x} was evaluated on eval.seed={a['seed']}, {y} on {b['seed']}; "
                         "allowed: two runs on the same common-noise paths (the same seed)")
    for folder, run in ((x, a), (y, b)):
        if start not in run:
            raise ValueError(f"{folder} has no {start}; allowed: a start both runs evaluated")
    a, b = a[start], b[start]
    if len(a["objective"]) != len(b["objective"]):
        raise ValueError(f"{x} has {len(a['objective'])} paths of {start}, {y} "
                         f"{len(b['objective'])}; allowed: the same eval.paths")

    def values(run: dict, folder) -> torch.Tensor:
        if agent is None:
            return run["objective"]
        if run["agents"] is None:
            raise ValueError(f"agent={agent}: {folder} is a single-agent run; allowed: "
                             "agent=None")
        if not 0 <= agent < run["agents"].shape[1]:
            raise ValueError(f"agent={agent} is not an agent of {folder}; allowed: 0 to "
                             f"{run['agents'].shape[1] - 1}")
        return run["agents"][:, agent]

    if not bool((~(a["invalid"] | b["invalid"])).any()):
        raise ValueError(f"no path of {start} is valid in both {x} and {y}")
    first = {start: {"objective": values(a, x), "invalid": a["invalid"]}}
    second = {start: {"objective": values(b, y), "invalid": b["invalid"]}}
    return paired_contrast(first, second)[start]
