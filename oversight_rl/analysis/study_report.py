"""Tables, CSV files and the figure of a sensitivity study (:mod:`oversight_rl.analysis.study`).

:func:`write_study` writes ``table.md`` / ``table.csv`` (table 2 and the paired contrasts),
``contrasts.csv``, ``runs.csv`` (each job's wall time, also a section of ``table.md``),
``seeds.md`` / ``seeds.csv`` (across training seeds), ``figures/sensitivity.png`` and, with
several training seeds, ``figures/seeds.png`` into a folder; failed, invalid or missing
configurations keep their row, with their status.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from oversight_rl.analysis.study import (
    CONTRASTS,
    MEASURES,
    START_LABELS,
    Job,
    Study,
    contrasts,
    seed_rows,
)
from oversight_rl.evaluation.stats import format_cell
from oversight_rl.physics.regimes import STARTS


def _num(v, digits: int = 3) -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}"


def _csv_num(v) -> str:
    return "" if v is None or (isinstance(v, float) and math.isnan(v)) else repr(float(v))


def _md(header: list[str], rows: list[list[str]]) -> str:
    lines = [header, ["---"] * len(header), *rows]
    return "\n".join("| " + " | ".join(line) + " |" for line in lines)


def _status_cell(job: Job) -> str:
    return f"**{job.status.upper()}**: {job.message}"


def level_table(study: Study, digits: int = 3) -> tuple[str, list[dict]]:
    """Table 2 (markdown) and its CSV rows: every configuration x job x start, problems named."""
    header = ["configuration", "start", "seed", *(t for _, t in MEASURES), "paths", "job"]
    md_rows, csv_rows = [], []
    for configuration in study.configurations:
        jobs = sorted(
            (j for j in study.jobs if j.configuration == configuration),
            key=lambda j: (j.seed if j.seed is not None else -1, j.name),
        )
        if not jobs:
            md_rows.append([configuration, "-", "-", "**MISSING**: no job ran this configuration",
                            *[""] * (len(MEASURES) - 1), "", ""])
            csv_rows.append({"configuration": configuration, "status": "missing",
                             "message": "no job ran this configuration"})
            continue
        for job in jobs:
            if not job.ok:
                md_rows.append([configuration, "-", str(job.seed), _status_cell(job),
                                *[""] * (len(MEASURES) - 1), "", job.name])
                csv_rows.append({"configuration": configuration, "seed": job.seed,
                                 "job": job.name, "status": job.status, "message": job.message})
                continue
            for start in [s for s in STARTS if s in job.summary]:
                s = job.summary[start]
                md_rows.append([
                    configuration, START_LABELS[start], str(job.seed),
                    *(format_cell(s.get(k), digits) for k, _ in MEASURES),
                    f"{s['n_paths']} (+{s['invalid_paths']} invalid)", job.name,
                ])
                row = {"configuration": configuration, "start": start, "seed": job.seed,
                       "job": job.name, "status": "ok", "message": job.message,
                       "n_paths": s["n_paths"], "invalid_paths": s["invalid_paths"]}
                for k, _ in MEASURES:
                    stat = s.get(k) or {}
                    for part in ("mean", "ci_low", "ci_high"):
                        row[f"{k}_{part}"] = stat.get(part)
                csv_rows.append(row)
    return _md(header, md_rows), csv_rows


def contrast_table(rows: list[dict], digits: int = 3) -> tuple[str, list[dict]]:
    header = ["configuration", "start", "seed", *(f"Δ {t}" for _, t in CONTRASTS), "paths",
              "baseline job"]
    md_rows, csv_rows = [], []
    for r in rows:
        job, base = r["job"], r["base"]
        if "error" in r:
            md_rows.append([job.configuration, "-", str(job.seed), f"**NOT PAIRED**: {r['error']}",
                            *[""] * (len(CONTRASTS) - 1), "", base.name])
            csv_rows.append({"configuration": job.configuration, "seed": job.seed,
                             "job": job.name, "baseline_job": base.name, "status": "not paired",
                             "message": r["error"]})
            continue
        for start, c in r["starts"].items():
            md_rows.append([job.configuration, START_LABELS[start], str(job.seed),
                            *(format_cell(c[k], digits) for k, _ in CONTRASTS),
                            str(c["n_paths"]), base.name])
            row = {"configuration": job.configuration, "start": start, "seed": job.seed,
                   "job": job.name, "baseline_job": base.name, "status": "ok", "message": "",
                   "n_paths": c["n_paths"]}
            for k, _ in CONTRASTS:
                for part in ("mean", "ci_low", "ci_high"):
                    row[f"{k}_{part}"] = c[k][part]
            csv_rows.append(row)
    return _md(header, md_rows), csv_rows


def seeds_table(rows: list[dict], digits: int = 3) -> tuple[str, list[dict]]:
    """Per configuration: each seed's evaluation interval beside the between-seed mean, sd and
    90% t-interval (markdown), and the CSV rows (one per seed and one ``between-seed``)."""
    parts, csv_rows = [], []
    for configuration in dict.fromkeys(r["configuration"] for r in rows):
        mine = [r for r in rows if r["configuration"] == configuration]
        seeds = sorted({s for r in mine for s in r["evaluations"]})
        header = ["start", "measure", *(f"seed {s} (evaluation 90%)" for s in seeds),
                  "between-seed mean", "sd", "90% t-interval", "seeds"]
        md_rows = []
        for r in mine:
            b = r["between"]
            md_rows.append([
                START_LABELS[r["start"]], r["title"],
                *(format_cell(r["evaluations"].get(s), digits) for s in seeds),
                _num(b["mean"], digits), _num(b["sd"], digits),
                f"[{_num(b['ci_low'], digits)}, {_num(b['ci_high'], digits)}]", str(b["n"]),
            ])
            base = {"configuration": configuration, "start": r["start"], "measure": r["measure"]}
            for s, e in r["evaluations"].items():
                csv_rows.append({**base, "row": f"seed {s}", "seed": s, "mean": e["mean"],
                                 "ci_low": e["ci_low"], "ci_high": e["ci_high"],
                                 "interval": "evaluation 90% (normal)"})
            csv_rows.append({**base, "row": "between-seed", "mean": b["mean"], "sd": b["sd"],
                             "ci_low": b["ci_low"], "ci_high": b["ci_high"], "n_seeds": b["n"],
                             "interval": "between-seed 90% (t)"})
        parts += [f"## {configuration}", "", _md(header, md_rows), ""]
    return "\n".join(parts), csv_rows


def run_times_table(study: Study) -> tuple[str, list[dict]]:
    """Each job's wall time (of its last attempt: a resumed run counts from its resumption)
    and transitions, from its ``run_info.json``, and their sum."""
    header = ["job", "configuration", "seed", "status", "transitions",
              "wall time of the last attempt (s)"]
    md_rows, csv_rows = [], []
    for job in study.jobs:
        wall = "n/a" if job.wall_s is None else f"{job.wall_s:,.0f}"
        transitions = "n/a" if job.transitions is None else f"{job.transitions:,}"
        md_rows.append([job.name, job.configuration or "unknown", str(job.seed), job.status,
                        transitions, wall])
        csv_rows.append({"job": job.name, "configuration": job.configuration, "seed": job.seed,
                         "status": job.status, "transitions": job.transitions,
                         "wall_s": job.wall_s})
    walls = [j.wall_s for j in study.jobs if j.wall_s is not None]
    total = (f"Sum of the {len(walls)} recorded run times: {sum(walls):,.0f} s; mean "
             f"{sum(walls) / len(walls):,.0f} s per run." if walls else "No run time recorded.")
    return _md(header, md_rows) + "\n\n" + total, csv_rows


def _write_csv(path: Path, rows: list[dict]) -> None:
    columns = list(dict.fromkeys(k for r in rows for k in r))
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        for r in rows:
            writer.writerow({k: _csv_num(v) if isinstance(v, float) else v for k, v in r.items()})


def _pyplot():
    """matplotlib's pyplot on the file-only Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save_figure(fig, path: Path) -> Path:
    """Lay out, write (creating the folder) and close ``fig``; returns the path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_study(study: Study, contrast_rows: list[dict], path: Path) -> Path:
    """One panel per measure (and the paired objective contrast), configurations on the x axis,
    AI and Human starts side by side, 90% error bars; a failed or missing configuration keeps
    its place on the axis with its status in the tick label."""
    plt = _pyplot()
    import numpy as np

    configurations = study.configurations
    ticks = []
    for c in configurations:
        jobs = [j for j in study.jobs if j.configuration == c]
        if not jobs:
            ticks.append(f"{c} [MISSING]")
        elif not any(j.ok for j in jobs):
            ticks.append(f"{c} [{jobs[0].status.upper()}]")
        elif not all(j.ok for j in jobs):
            ticks.append(f"{c} [{sum(not j.ok for j in jobs)} job(s) failed]")
        else:
            ticks.append(c)
    panels = [(k, t) for k, t in MEASURES] + [("contrast", "objective - baseline (paired)")]
    fig, axes = plt.subplots(2, 4, figsize=(20, 9.5), sharex=True)
    x = np.arange(len(configurations))
    colors = {"ai_start": "C0", "human_start": "C3"}

    def draw(ax, points, start, offset):
        if not points:
            return False
        idx, stats = zip(*points)
        mean = np.array([s["mean"] if s["mean"] is not None else np.nan for s in stats], float)
        low = np.array([s["ci_low"] if s["ci_low"] is not None else np.nan for s in stats], float)
        high = np.array([s["ci_high"] if s["ci_high"] is not None else np.nan for s in stats],
                        float)
        err = np.nan_to_num(np.vstack([mean - low, high - mean]))
        ax.errorbar(np.array(idx) + offset, mean, yerr=err, fmt="o", capsize=3, ms=4,
                    color=colors[start], label=START_LABELS[start])
        return True

    for ax, (key, title) in zip(axes.flat, panels):
        for j, start in enumerate(STARTS):
            offset = (j - 0.5) * 0.3
            points = []
            for i, c in enumerate(configurations):
                if key == "contrast":
                    found = [r["starts"][start]["objective"] for r in contrast_rows
                             if r["job"].configuration == c and start in r.get("starts", {})]
                else:
                    found = [jb.summary[start][key] for jb in study.ok_jobs(c)
                             if start in jb.summary and jb.summary[start].get(key)]
                spread = np.linspace(-0.08, 0.08, len(found)) if len(found) > 1 else [0.0]
                points += [(i + d, s) for d, s in zip(spread, found)]
            draw(ax, points, start, offset)
        if key == "contrast":
            ax.axhline(0.0, color="k", linewidth=0.8)
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.set_xticks(x, ticks, rotation=60, ha="right", fontsize=8)
        ax.set_xlim(-0.6, len(configurations) - 0.4)
    for ax in axes.flat:
        handles, labels = ax.get_legend_handles_labels()
        if handles:
            axes.flat[0].legend(handles[:2], labels[:2], fontsize=8)
            break
    seeds = sorted({j.seed for j in study.ok_jobs() if j.seed is not None})
    fig.suptitle(
        f"Sensitivity study (90% intervals; training seed(s) {', '.join(map(str, seeds))}): "
        f"{study.root.name}"
    )
    return _save_figure(fig, path)


def plot_seeds(rows: list[dict], path: Path) -> Path:
    """Across training seeds: one panel per start and :data:`SEED_MEASURES` measure, a row per
    configuration; each seed's evaluation interval (error bar), the between-seed mean (line)
    and its 90% t-interval (band)."""
    plt = _pyplot()

    configurations = list(dict.fromkeys(r["configuration"] for r in rows))
    columns = list(dict.fromkeys((r["start"], r["measure"], r["title"]) for r in rows))
    fig, axes = plt.subplots(len(configurations), len(columns), squeeze=False,
                             figsize=(4.2 * len(columns), 3.4 * len(configurations)))
    for i, configuration in enumerate(configurations):
        for j, (start, measure, title) in enumerate(columns):
            ax = axes[i][j]
            found = [r for r in rows if r["configuration"] == configuration
                     and r["start"] == start and r["measure"] == measure]
            if not found:
                ax.set_axis_off()
                continue
            evaluations, b = found[0]["evaluations"], found[0]["between"]
            seeds = sorted(evaluations)
            for k, seed in enumerate(seeds):
                e = evaluations[seed]
                ax.errorbar([k], [e["mean"]], yerr=[[e["mean"] - e["ci_low"]],
                                                    [e["ci_high"] - e["mean"]]],
                            fmt="o", capsize=3, ms=4, color="C0")
            ax.axhspan(b["ci_low"], b["ci_high"], color="C1", alpha=0.2,
                       label="between-seed 90% t-interval")
            ax.axhline(b["mean"], color="C1", label=f"between-seed mean (sd {b['sd']:.3g})")
            ax.set_xticks(range(len(seeds)), [f"seed {s}" for s in seeds], fontsize=8)
            ax.set_title(f"{configuration}: {title}, {START_LABELS[start]}", fontsize=10)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    fig.suptitle("Across training seeds (error bars: each run's 90% evaluation interval)")
    return _save_figure(fig, path)


def write_study(study: Study, out: Path | str, figures: bool = True) -> dict[str, Path]:
    """Write the tables (and the figure) of ``study`` into ``out``; returns what was written.

    The contrasts are computed here; their problems join :attr:`Study.problems` before the
    tables are written.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    contrast_rows = contrasts(study)
    levels_md, levels_csv = level_table(study)
    contrast_md, contrast_csv = contrast_table(contrast_rows)
    ok = study.ok_jobs()
    seeds = sorted({j.eval_seed for j in ok if j.eval_seed is not None})
    paths = sorted({s["n_paths"] + s["invalid_paths"] for j in ok for s in j.summary.values()})
    lines = [
        f"# Sensitivity study: {study.root}",
        "",
        f"{len(study.jobs)} job folder(s), {len(ok)} valid; configurations: "
        f"{len({j.configuration for j in ok})} with results"
        + (f" of the {len(study.expected)} expected" if study.expected else "")
        + f". Final evaluation: {', '.join(map(str, paths)) or 'n/a'} common-noise paths per "
        f"start, eval.seed {', '.join(map(str, seeds)) or 'n/a'}. Every cell: mean "
        "[90% interval].",
        "",
    ]
    if study.problems:
        lines += ["## Problems", "", *(f"- {p}" for p in study.problems), ""]
    if study.notes:
        lines += ["## Notes", "", *(f"- {n}" for n in study.notes), ""]
    lines += ["## Table 2: comparative statics", "", levels_md, ""]
    lines += [
        "## Paired contrasts against the baseline",
        "",
        (
            "Each configuration minus the baseline on the same common-noise paths (same "
            "eval.seed and path ids; paths invalid in either run excluded); mean [90% interval] "
            "of the path differences; pp: percentage points."
        ),
        "",
        contrast_md if contrast_csv else "No contrast (no baseline, or no other configuration).",
        "",
    ]
    times_md, times_csv = run_times_table(study)
    lines += ["## Run times", "", times_md, ""]
    written = {"table.md": out / "table.md", "table.csv": out / "table.csv",
               "contrasts.csv": out / "contrasts.csv", "runs.csv": out / "runs.csv"}
    written["table.md"].write_text("\n".join(lines))
    _write_csv(written["table.csv"], levels_csv)
    _write_csv(written["contrasts.csv"], contrast_csv)
    _write_csv(written["runs.csv"], times_csv)
    rows = seed_rows(study)
    if rows:
        seeds_md, seeds_csv = seeds_table(rows)
        written["seeds.md"] = out / "seeds.md"
        written["seeds.csv"] = out / "seeds.csv"
        written["seeds.md"].write_text(
            "# Across-seed variability: " + str(study.root) + "\n\n"
            "Beside each run's evaluation interval (normal, 90%, over its common-noise paths), "
            "the mean, standard deviation (ddof=1) and 90% t-interval of the per-seed means "
            "across training seeds.\n\n" + seeds_md
        )
        _write_csv(written["seeds.csv"], seeds_csv)
    if figures and ok:
        written["figure"] = plot_study(study, contrast_rows, out / "figures" / "sensitivity.png")
        if rows:
            written["seeds figure"] = plot_seeds(rows, out / "figures" / "seeds.png")
    return written
