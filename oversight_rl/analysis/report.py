"""Tables and figures of docs/model.md section 8 from evaluation summaries and simulated paths.

* :func:`method_table`: Table 1, the objective of every method from both starts with 90%
  intervals (markdown);
* :func:`detail_table`: every reported statistic, one row per method and start (markdown);
* :func:`plot_method_comparison`: Figure 1, objective, mean path volatility and mean ``X_T``
  with 90% error bars, AI start and Human start separately;
* :func:`selection_table` and :func:`plot_development_curves`: for trained methods, the
  development curve (equal-weight mean objective and each start, per evaluation) and the
  transition count of the selected checkpoint;
* :func:`trace_paths` and :func:`plot_path`: Figure 2, one illustrative path of a policy with
  dashed lines at the switches: X, net running reward and terminal reward, the two intensities,
  QV, regime, switching intensity, action (human or AI) and effort.

A summary is the per-start output of :meth:`oversight_rl.evaluation.evaluator.Evaluator.summarise`
(``{start: stats}``); the functions take ``{method label: summary}``. Figures use matplotlib's
Agg backend (no display needed).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import matplotlib.lines

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch

from oversight_rl.envs.factory import EnvSpec, make_env
from oversight_rl.envs.policy import Policy
from oversight_rl.evaluation.stats import format_cell, format_table
from oversight_rl.physics.regimes import STARTS

START_LABELS = {"ai_start": "AI start", "human_start": "Human start"}
COMPARISON = (
    ("objective", "objective"),
    ("volatility", "mean path volatility"),
    ("terminal_quality", "mean $X_T$"),
)
NETWORK_COMPARISON = (  # a network's headline statistics (evaluation.stats.headline)
    ("objective", "network objective (total)"),
    ("per_agent_objective", "objective per agent"),
    ("human_time_pct", "supervisor utilisation %"),
)


def method_table(results: dict[str, dict[str, dict]], digits: int = 3) -> str:
    """Markdown table of the objective (mean and 90% interval) of each method from each start.

    Examples:
        >>> s = {"objective": {"mean": 1.0, "ci_low": 0.5, "ci_high": 1.5}}
        >>> print(method_table({"Pure AI": {"ai_start": s}}))
        | method | AI start | Human start |
        | --- | --- | --- |
        | Pure AI | 1.000 [0.500, 1.500] | n/a |
    """
    lines = ["| method | AI start | Human start |", "| --- | --- | --- |"]
    for method, summary in results.items():
        cells = [format_cell(summary.get(s, {}).get("objective"), digits) for s in STARTS]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def detail_table(results: dict[str, dict[str, dict]], digits: int = 3) -> str:
    """Markdown table of every statistic, one row per method and start."""
    rows = {
        f"{method} / {START_LABELS[s]}": summary[s]
        for method, summary in results.items()
        for s in STARTS
        if s in summary
    }
    return format_table(rows, markdown=True, digits=digits)


def plot_method_comparison(results: dict[str, dict[str, dict]], path: Path,
                           panels: tuple[tuple[str, str], ...] = COMPARISON) -> Path:
    """Figure 1: objective, mean path volatility and mean ``X_T`` per method (or other
    ``panels``: statistic and title), 90% error bars, AI start and Human start side by side."""
    methods = list(results)
    x = np.arange(len(methods))
    width = max(4.2, 0.5 * len(methods) + 0.8)  # panels widen with the number of methods
    fig, axes = plt.subplots(1, len(panels), figsize=(width * len(panels), 3.6))
    starts = list(STARTS)
    for ax, (key, title) in zip(axes, panels):
        for j, start in enumerate(starts):
            rows = [
                (i, results[m][start][key]) for i, m in enumerate(methods) if start in results[m]
            ]
            if not rows:
                continue
            # side by side when a method has both starts; centred on its tick when it has one
            idx = np.array([
                i + ((j - 0.5) * 0.28 if all(s in results[methods[i]] for s in starts) else 0.0)
                for i, _ in rows
            ])
            mean = np.array([s["mean"] for _, s in rows], dtype=float)
            low = np.array(
                [s["ci_low"] if s["ci_low"] is not None else np.nan for _, s in rows], dtype=float
            )
            high = np.array(
                [s["ci_high"] if s["ci_high"] is not None else np.nan for _, s in rows], dtype=float
            )
            err = np.nan_to_num(np.vstack([mean - low, high - mean]))
            ax.errorbar(idx, mean, yerr=err, fmt="o", capsize=4, label=START_LABELS[start])
        ax.set_xticks(x, methods, rotation=20 if len(methods) <= 6 else 45, ha="right")
        ax.set_title(title)
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle("Method comparison (90% intervals)")
    fig.tight_layout()
    return _save(fig, path)


def selection_table(runs: dict[str, dict]) -> str:
    """Markdown table of checkpoint selection, one row per trained method.

    ``runs`` maps a method label to its ``run_info.json`` fields ``transitions``,
    ``best_transitions``, ``best_dev_value`` and ``dev_history`` (a list of
    ``{"transitions", "value", "ai_start", "human_start"}``).
    """
    lines = [
        "| method | trained | selected at | selected dev value | first dev | peak dev | last dev |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for method, run in runs.items():
        history = run["dev_history"]
        peak = max(history, key=lambda h: h["value"])
        lines.append(
            f"| {method} | {run['transitions']:,} | {run['best_transitions']:,} | "
            f"{run['best_dev_value']:.3f} | {history[0]['value']:.3f} | "
            f"{peak['value']:.3f} ({peak['transitions']:,}) | {history[-1]['value']:.3f} |"
        )
    return "\n".join(lines)


def plot_development_curves(runs: dict[str, dict], path: Path) -> Path:
    """Development value against transitions for each trained method (same input as
    :func:`selection_table`): the equal-weight mean that selects the checkpoint, then each start;
    a ring marks the selected checkpoint."""
    panels = (("value", "equal-weight mean (selection)"), *(
        (start, START_LABELS[start]) for start in STARTS))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 4.0), sharey=True)
    for method, run in runs.items():
        history = run["dev_history"]
        steps = np.array([h["transitions"] for h in history], dtype=float) / 1e6
        chosen = [i for i, h in enumerate(history) if h["transitions"] == run["best_transitions"]]
        for ax, (key, _) in zip(axes, panels):
            values = np.array([h[key] for h in history], dtype=float)
            (line,) = ax.plot(steps, values, marker=".", label=method)
            ax.plot(steps[chosen], values[chosen], "o", mfc="none", ms=10, color=line.get_color())
    for ax, (_, title) in zip(axes, panels):
        ax.set_title(title)
        ax.set_xlabel("transitions (millions)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("development objective")
    handles, labels = axes[0].get_legend_handles_labels()
    rows = -(-len(labels) // 6)  # at most 6 methods per legend row, below the panels
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 6), fontsize=9,
               frameon=False)
    fig.suptitle("Development curves (ring: selected checkpoint)")
    fig.tight_layout(rect=(0, 0.06 * rows + 0.02, 1, 1))
    return _save(fig, path)


def trace_paths(
    policy: Policy,
    spec: EnvSpec,
    start: str,
    paths: int,
    seed: int,
    *,
    filters: bool = True,
) -> dict[str, np.ndarray]:
    """Per-decision records of ``policy`` on ``paths`` common-noise paths from ``start``.

    The paths are those of the evaluator with the same ``seed`` (path ids ``0..paths-1``).

    Returns:
        Arrays ``[paths, K + 1]`` at the epochs ``t_0..t_K`` (``t``, ``quality``, ``qv``,
        ``intensity_state``, ``intensity_action``, ``cum_running_reward``, ``regime_epoch``)
        and ``[paths, K]``
        per interval (``regime`` at its start, ``switches`` in it, the committed ``switch_rate``,
        the effective ``action`` -- the human action in Human mode, the implemented AI action
        ``clip(a_raw, 0, 1)`` at the interval's start in AI mode -- the effective ``effort``
        and the ``terminal_reward`` ``g(X_T)`` on the last interval).
    """
    params = spec.params
    env = make_env(spec, paths, STARTS[start], filters=filters, path_ids=torch.arange(paths),
                   seed=seed)
    env.set_seed(seed)
    td = env.reset()
    rec: dict[str, list] = {
        k: []
        for k in (
            "t",
            "quality",
            "qv",
            "intensity_state",
            "intensity_action",
            "cum_running_reward",
            "regime_epoch",
            "regime",
            "switches",
            "switch_rate",
            "action",
            "effort",
            "terminal_reward",
        )
    }

    def epoch(td, running):
        info = td.get("info")
        rec["t"].append(td.get("t").squeeze(-1))
        rec["quality"].append(td.get("quality").squeeze(-1))
        rec["qv"].append(info.get("qv").squeeze(-1))
        rec["intensity_state"].append(info.get("intensity")[:, 0])
        rec["intensity_action"].append(info.get("intensity")[:, 1])
        rec["cum_running_reward"].append(running.clone())
        rec["regime_epoch"].append(td.get("regime").squeeze(-1))

    running = torch.zeros(paths, dtype=torch.float64)
    epoch(td, running)
    terminal_index = 1  # position of "terminal_benefit" in the reward components
    with torch.no_grad():
        for _ in range(params.decisions_per_episode):
            td = policy(td)
            human = td.get("regime").squeeze(-1) == 0
            action = td.get("action")
            implemented = td.get("recommendation").squeeze(-1).clamp(0.0, params.action_max)
            rec["regime"].append(td.get("regime").squeeze(-1))
            rec["switch_rate"].append(action[:, 2])
            rec["action"].append(torch.where(human, action[:, 0], implemented))
            rec["effort"].append(torch.where(human, action[:, 1], params.ai_effort))
            td = env.step(td)
            nxt = td.get("next")
            components = nxt.get(("info", "reward_components")).double()
            terminal = components[:, terminal_index]
            running = running + components.sum(-1) - terminal
            rec["terminal_reward"].append(terminal)
            rec["switches"].append(nxt.get(("info", "switches")).squeeze(-1))
            epoch(nxt, running)
            td = env.step_mdp(td)
    return {k: torch.stack([v.double() for v in vals], dim=1).numpy() for k, vals in rec.items()}


def pick_path(traces: dict[str, np.ndarray]) -> int:
    """The first path with at least one switch (0 if none switches)."""
    switched = np.nonzero(traces["switches"].sum(1) > 0)[0]
    return int(switched[0]) if switched.size else 0


def plot_path(traces: dict[str, np.ndarray], index: int, path: Path, title: str) -> Path:
    """Figure 2: path ``index`` of :func:`trace_paths`, dashed lines at the switches."""
    tr = {k: v[index] for k, v in traces.items()}
    t = tr["t"]
    t_int = t[:-1]  # interval starts
    switch_times = t[1:][tr["switches"] > 0]  # a switch takes effect within that interval
    # the terminal reward g(X_T) is paid once, at t = T: a marker at the last epoch
    terminal = float(tr["terminal_reward"][-1])
    panels = [
        ("project quality $X_t$", [(t, tr["quality"], "$X_t$", "plot")]),
        (
            "rewards",
            [
                (t, tr["cum_running_reward"], "cumulative net running reward", "plot"),
                (t[-1:], np.array([terminal]),
                 f"terminal reward $g(X_T)$ = {terminal:.3g} at $t = T$", "marker"),
            ],
        ),
        (
            "incident intensities",
            [
                (t, tr["intensity_state"], r"$\lambda^S$ (state)", "plot"),
                (t, tr["intensity_action"], r"$\lambda^A$ (action)", "plot"),
            ],
        ),
        ("quadratic variation $[X]_t$", [(t, tr["qv"], "$[X]_t$", "plot")]),
        ("regime $I_t$ (0 Human, 1 AI)", [(t, tr["regime_epoch"], "$I_t$", "step")]),
        (r"switching intensity $\nu$", [(t_int, tr["switch_rate"], r"$\nu$", "step")]),
        ("action (human $a$ or implemented AI action)",
         [(t_int, tr["action"], "action", "step")]),
        ("effort (human $e$, AI-mode safeguard)", [(t_int, tr["effort"], "effort", "step")]),
    ]
    fig, axes = plt.subplots(4, 2, figsize=(11, 10), sharex=True)
    for ax, (name, curves) in zip(axes.flat, panels):
        for x, y, label, kind in curves:
            if kind == "step":
                ax.step(x, y, where="post", label=label)
            elif kind == "marker":
                ax.plot(x, y, "*", markersize=12, color="C3", label=label)
            else:
                ax.plot(x, y, label=label)
        for s in switch_times:
            ax.axvline(s, color="k", linestyle="--", linewidth=0.8, alpha=0.6)
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
        if len(curves) > 1:
            ax.legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("$t$")
    switch = matplotlib.lines.Line2D([], [], color="k", linestyle="--", linewidth=0.8, alpha=0.6)
    label = f"switch of regime ({len(switch_times)} on this path)"
    fig.legend([switch], [label], loc="upper right", fontsize=9, frameon=False)
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
