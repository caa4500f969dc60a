"""Figures of the delegation maps (:mod:`oversight_rl.analysis.maps`) and of the shortfall
against the oracle (:mod:`oversight_rl.analysis.shortfall`), readable without the docs: axes in
the model's units, the regime and the time in each panel's title, one colour scale for the
panels a figure compares and what the maps hold fixed written under them.

* :func:`plot_map`: one control in one regime, a row per time, a column per map and, for two
  maps, their difference; on the switching-intensity panels a black line marks
  ``nu = ln 2 / switch_horizon`` (the take-back rule's threshold);
* :func:`plot_thresholds`: take-back (or hand-back) thresholds against ``X``, one line per map
  (for instance one per sensitivity configuration), a row per group, a column per time;
* :func:`plot_shortfall`: the paired objective difference binned by the largest load at which
  the policies disagree on a path, and the share of decisions on which they disagree, by load;
* :func:`plot_network_maps`: a network policy's take-over intensity for agent 0 under the AI
  over its own load and its neighbours' load, a column per map, a row per time.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib
import matplotlib.collections

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from oversight_rl.analysis.maps import CONTROLS, NONE, REGIMES, DelegationMap
from oversight_rl.analysis.network_maps import NetworkMap
from oversight_rl.analysis.report import START_LABELS, _save
from oversight_rl.analysis.shortfall import Shortfall
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.regimes import AI

CONTROL_LABELS = {
    "action": "Human action a",
    "effort": "monitoring effort e",
    "switch_rate": "switching intensity nu (switches per time unit)",
}
LOAD_AXIS = "k: incidents of each type in (t - 1, t]"
SHIFT = 0.07  # vertical spacing of the threshold lines of one panel (in k)
RULE_LABELS = {"take_back": "take-back threshold: smallest k at which the AI-mode policy "
                            "takes back control",
               "hand_back": "hand-back threshold: largest k at which the Human-mode policy "
                            "hands back"}


def held_fixed(dmap: DelegationMap, rule_line: bool = True) -> str:
    """What the maps hold fixed, for the figures' footnote (and what the black line is)."""
    c, levels = dmap.config, dmap.loads.total_intensity.tolist()
    line = (f".\nBlack line: encloses the cells where nu > ln 2 / {c.switch_horizon:g} = "
            f"{c.threshold:.3f} (a switch within {c.switch_horizon:g} time unit(s) more likely "
            "than not)." if rule_line else ".")
    return (
        f"Histories: k incidents of each type at ages (i + 1/2) {c.window:g} / k, none earlier; "
        f"counts N^S = N^A = k; error R at its mean given the history "
        f"(R = -E[M^A] sum e^(-theta0 age));\nfilters from the HawkesFilterBank recursion; "
        f"AI-mode intensity L = lambda^S + lambda^A at k = 0..{len(levels) - 1}: "
        + ", ".join(f"{v:.2f}" for v in levels) + line
    )


def _edges(values: Sequence[float]) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def _likely_boundary(ax, x_edges: np.ndarray, k_edges: np.ndarray, likely: np.ndarray) -> None:
    """Draw the cell edges between the cells where a switch is likely and the others."""
    segments = []
    for i in range(likely.shape[0]):
        for j in range(likely.shape[1]):
            if i + 1 < likely.shape[0] and likely[i, j] != likely[i + 1, j]:
                segments.append([(x_edges[j], k_edges[i + 1]), (x_edges[j + 1], k_edges[i + 1])])
            if j + 1 < likely.shape[1] and likely[i, j] != likely[i, j + 1]:
                segments.append([(x_edges[j + 1], k_edges[i]), (x_edges[j + 1], k_edges[i + 1])])
    ax.add_collection(matplotlib.collections.LineCollection(segments, colors="black",
                                                            linewidths=2.0))


def plot_map(maps: Sequence[DelegationMap], regime: int, control: str, params: ModelParams,
             path: Path) -> Path:
    """Heat maps of ``control`` in ``regime`` over ``(X, k)``: a row per time, a column per map
    (one colour scale, the control's box) and, for two maps, ``first - second`` (a symmetric
    scale of its own). On ``nu`` panels a black line encloses the cells where a switch is
    likely."""
    column = CONTROLS.index(control)
    config = maps[0].config
    high = {"action": params.action_max, "effort": params.effort_max,
            "switch_rate": params.switch_rate_max}[control]
    x_edges = _edges(config.qualities)
    k_edges = _edges(np.arange(maps[0].controls.shape[2]))
    values = [m.controls[:, regime, :, :, column].numpy() for m in maps]
    diff = values[0] - values[1] if len(maps) == 2 else None
    spread = float(np.abs(diff).max()) if diff is not None else 0.0
    spread = spread if spread > 0 else high
    rows = len(config.times)
    ratios = [1.0] * len(maps) + [0.06] + ([0.25, 1.0, 0.06] if diff is not None else [])
    height = 3.0 * rows + 1.4
    fig = plt.figure(figsize=(max(9.5, 4.0 * len(maps) + (4.6 if diff is not None else 0) + 1.3),
                              height))
    grid = fig.add_gridspec(rows, len(ratios), width_ratios=ratios, left=0.07, right=0.92,
                            top=1 - 0.6 / height, bottom=1.15 / height, hspace=0.35, wspace=0.12)
    mesh = diff_mesh = None
    panels = []
    for i, t in enumerate(config.times):
        for j, m in enumerate(maps):
            ax = fig.add_subplot(grid[i, j])
            panels.append(ax)
            mesh = ax.pcolormesh(x_edges, k_edges, values[j][i], vmin=0.0, vmax=high,
                                 cmap="viridis", shading="flat")
            if control == "switch_rate":
                _likely_boundary(ax, x_edges, k_edges, values[j][i] > config.threshold)
            ax.set_title(f"{m.name}, {REGIMES[regime]} mode, t = {t:g}", fontsize=10)
            if j == 0:
                ax.set_ylabel(LOAD_AXIS, fontsize=8)
            else:
                ax.tick_params(labelleft=False)
        if diff is not None:
            ax = fig.add_subplot(grid[i, len(maps) + 2])
            panels.append(ax)
            diff_mesh = ax.pcolormesh(x_edges, k_edges, diff[i], vmin=-spread, vmax=spread,
                                      cmap="RdBu_r", shading="flat")
            ax.set_title(f"{maps[0].name} - {maps[1].name}, {REGIMES[regime]} mode, t = {t:g}",
                         fontsize=10)
    for ax in panels:
        ax.set_yticks(range(maps[0].controls.shape[2]))
        ax.tick_params(labelsize=8)
        if ax in panels[-(len(maps) + (diff is not None)):]:
            ax.set_xlabel("project quality X")
    label = CONTROL_LABELS[control]
    fig.colorbar(mesh, cax=fig.add_subplot(grid[:, len(maps)]), label=label)
    if diff_mesh is not None:
        fig.colorbar(diff_mesh, cax=fig.add_subplot(grid[:, -1]),
                     label=f"difference ({maps[0].name} - {maps[1].name})")
    fig.suptitle(f"{label[0].upper()}{label[1:]} in {REGIMES[regime]} mode", fontsize=12)
    fig.text(0.01, 0.01, held_fixed(maps[0], control == "switch_rate"), fontsize=7.5,
             va="bottom")
    return _save(fig, path)


def plot_thresholds(groups: Mapping[str, Sequence[tuple[str, DelegationMap, Mapping]]],
                    rule: str, path: Path) -> Path:
    """``rule`` (``"take_back"`` or ``"hand_back"``) against ``X``: a row per group, a column
    per time, one line per ``(label, map, line keywords)`` (``NONE`` drawn one step beyond
    the grid: above it for the take-back, below it for the hand-back; the lines of a panel
    a little apart)."""
    first = next(iter(groups.values()))[0][1]
    config, loads = first.config, first.controls.shape[2] - 1
    beyond = loads + 1 if rule == "take_back" else -1
    ticks = list(range(min(beyond, 0), max(beyond, loads) + 1))
    rows, cols = len(groups), len(config.times)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 2.9 * rows + 1.0), squeeze=False,
                             sharex=True, sharey=True)
    for r, (group, entries) in enumerate(groups.items()):
        for i, t in enumerate(config.times):
            ax = axes[r, i]
            for n, (label, dmap, style) in enumerate(entries):
                k = dmap.rule()[rule][i].numpy().astype(float)
                k[k == NONE] = beyond
                shift = (n - (len(entries) - 1) / 2) * SHIFT  # equal thresholds stay visible
                ax.step(config.qualities, k + shift, where="mid", label=label, **style)
            ax.set_title(f"{group}, t = {t:g}", fontsize=10)
            ax.set_yticks(ticks)
            ax.set_yticklabels([str(v) if v != beyond else "none" for v in ticks])
            ax.grid(alpha=0.3)
        axes[r, -1].legend(fontsize=8, loc="best")
        axes[r, 0].set_ylabel("k (incidents of each type in the last time unit)", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("project quality X")
    fig.suptitle(RULE_LABELS[rule] + f" (nu > {config.threshold:.3f}); the lines are "
                 f"shifted by up to {SHIFT * (max(map(len, groups.values())) - 1) / 2:.2f} so "
                 "that equal thresholds stay visible", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_shortfall(shortfalls: Mapping[str, Shortfall], names: tuple[str, str], path: Path) -> Path:
    """Top: the mean paired objective difference ``names[0] - names[1]`` of the paths whose
    largest disagreement load is each ``k`` (90% intervals; path counts on the bars). Bottom: the
    share of the policy's decisions at each load on which the two disagree, by regime."""
    starts = list(shortfalls)
    fig, axes = plt.subplots(2, len(starts), figsize=(6.2 * len(starts), 7.2), squeeze=False)
    for c, start in enumerate(starts):
        s = shortfalls[start]
        seen = int(max(s.decisions.sum(0).nonzero().max(), s.worst_load.max()))  # bins shown
        every, *rows = s.rows()[:seen + 3]
        labels = [f"{r['disagreement_k']}\n({r['paths']})" for r in rows]
        means = np.array([r["mean_difference"] for r in rows])
        low = np.array([r["ci_low"] for r in rows])
        high = np.array([r["ci_high"] for r in rows])
        pos = np.arange(len(rows))
        ax = axes[0, c]
        err = np.vstack([means - low, high - means])
        ax.bar(pos, np.nan_to_num(means), yerr=np.nan_to_num(err), capsize=3, color="tab:red")
        ax.axhline(0.0, color="black", linewidth=0.8)
        ax.set_xticks(pos, labels, fontsize=8)
        ax.set_xlabel("largest load k at which they disagree on the path (paths)", fontsize=9)
        ax.set_ylabel(f"objective {names[0]} - {names[1]} (mean, 90% CI)", fontsize=9)
        ax.set_title(f"{START_LABELS.get(start, start)}: {every['paths']} paired paths, mean "
                     f"{every['mean_difference']:+.3f} [{every['ci_low']:+.3f}, "
                     f"{every['ci_high']:+.3f}]", fontsize=10)
        ax = axes[1, c]
        width = 0.4
        k = np.arange(seen + 1)
        for offset, (regime, label) in zip((-width / 2, width / 2), REGIMES.items()):
            d = s.decisions[regime, :seen + 1].numpy()
            share = s.disagreements[regime, :seen + 1].numpy() / np.maximum(d, 1)
            ax.bar(k + offset, np.nan_to_num(share), width, label=f"{label} mode")
            for kk, dd in zip(k, d):
                ax.annotate(f"{dd}", (kk + offset, 0), textcoords="offset points",
                            xytext=(0, 3), ha="center", fontsize=6, rotation=90)
        ax.set_xticks(k)
        ax.set_xlabel("load k of the decision (nearest canonical history by AI-mode "
                      "intensity)", fontsize=9)
        ax.set_ylabel("share of decisions that disagree", fontsize=9)
        ax.set_ylim(0, 1)
        ax.legend(fontsize=8)
        ax.set_title(f"{START_LABELS.get(start, start)}: {names[0]}'s decisions "
                     "(counts on the bars)", fontsize=10)
    fig.suptitle(f"Where {names[0]} loses value against {names[1]} (common-noise paths)")
    fig.tight_layout()
    return _save(fig, path)


def plot_network_maps(maps: Sequence[NetworkMap], path: Path) -> Path:
    """Agent 0's switching intensity under the AI, supervisor free, over its own load (x) and
    its neighbours' load (y); the black line marks the rule's threshold."""
    times = maps[0].config.times
    fig, axes = plt.subplots(len(times), len(maps), figsize=(4.6 * len(maps), 3.6 * len(times)),
                             squeeze=False)
    n = maps[0].controls.shape[3]
    edges = _edges(list(range(n)))
    top = max(float(np.nanmax(m.controls[:, AI, 0, ..., 2].numpy())) for m in maps)
    for col, dmap in enumerate(maps):
        for row, time in enumerate(times):
            ax = axes[row, col]
            nu = dmap.controls[row, AI, 0, :, :, 2].numpy().T  # [neighbours, own]
            mesh = ax.pcolormesh(edges, edges, nu, vmin=0.0, vmax=top, cmap="viridis")
            _likely_boundary(ax, edges, edges, nu > dmap.config.threshold)
            ax.set_title(f"{dmap.name}\nAI, t = {time:g}, supervisor free", fontsize=9)
            ax.set(xlabel="own load k (incidents of each type in (t - 1, t])",
                   ylabel="each neighbour's load k")
            fig.colorbar(mesh, ax=ax, label="take-over intensity nu of the agent")
    fig.text(0.5, 0.005, f"N = {maps[0].agents} agents, m = {maps[0].supervisors} supervisor(s); "
             "every agent at X = x0; line: nu = ln 2 / switch_horizon", ha="center", fontsize=8)
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    return _save(fig, path)
