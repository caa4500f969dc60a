"""Command line: the method comparison (docs/model.md section 8) from finished run folders.

    python -m oversight_rl.compare outputs/reports/hawkes_ppo outputs/reports/ppo \\
        outputs/reports/oracle outputs/reports/pure_human --out outputs/reports/comparison

Each folder contributes its ``summary.json`` under the method name of its ``run_info.json``
(a training run also contributes the benchmarks of its ``benchmarks.json``, e.g. Pure AI). The
output folder receives ``table.md`` (objective of every method from both starts with 90%
intervals, then all statistics, then the checkpoint selection of each trained method) and
``method_comparison.png``, with ``development_curves.png`` when a folder is a training run.
For a comparison on common noise the runs must share the evaluation seed (2024 by default
everywhere) and the number of paths; the command checks the path counts. A folder given twice,
a calibration run, or a file of a run folder that is not what its run writes is refused,
naming it.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from oversight_rl.analysis import report
from oversight_rl.evaluation.summary import check_statistics, read_json_object, read_summary
from oversight_rl.runs.cli import entry_point
from oversight_rl.runs.folder import claim
from oversight_rl.runs.record import RunRecord

log = logging.getLogger(__name__)


TRAINING_FIELDS = ("transitions", "best_transitions", "best_dev_value", "dev_history")


def _distinct(labelled: list[tuple[str, Path, dict, bool]]) -> list[str | None]:
    """The label of each ``(label, folder, value, shared)``: a label that two entries share
    (two runs of one method) becomes ``label (folder)`` for each, so that no run silently
    replaces another; a ``shared`` entry (a benchmark of a training run) that repeats an equal
    one (the same benchmark from several training runs) gets None (kept once)."""
    distinct: dict[str, list] = {}
    for label, _, value, shared in labelled:
        if not shared or all(value != v for v in distinct.get(label, [])):
            distinct.setdefault(label, []).append(value)
    out, kept = [], set()
    for label, folder, _, shared in labelled:
        name = label if len(distinct[label]) == 1 else f"{label} ({folder})"
        out.append(None if shared and name in kept else name)
        kept.add(name)
    return out


def collect(folders: list[Path]) -> tuple[dict[str, dict], set[int], dict[str, dict]]:
    """``{method: summary}`` of the folders, the path counts their summaries were run on, and
    ``{method: training fields of run_info.json}`` of the folders that are training runs. Two
    runs of the same method are both kept, each labelled with its folder."""
    results, paths, trained = [], set(), []
    seen: dict[Path, Path] = {}
    for folder in folders:
        if folder.resolve() in seen:
            raise ValueError(f"compare: {folder} is given twice (as {seen[folder.resolve()]}); "
                             "allowed: each run folder once")
        seen[folder.resolve()] = folder
        record = RunRecord.read(folder, "compare")
        info = record.fields if record is not None else {}
        summary = read_summary(folder, "compare")
        method = record.method if record is not None else folder.name
        results.append((method, folder, summary, False))
        if info.get("dev_history"):
            trained.append((method, folder, _training_fields(folder, info)))
        benchmarks = folder / "benchmarks.json"
        if benchmarks.exists():
            for name, value in read_json_object(benchmarks, "compare").items():
                check_statistics(benchmarks, value if isinstance(value, dict) else {name: value},
                                 "compare")
                results.append((name, folder, value, True))
        paths |= {s["n_paths"] + s["invalid_paths"] for s in summary.values()}
    labels = _distinct(results)
    label_of = {(m, f): lab for (m, f, _, _), lab in zip(results, labels, strict=True)}
    summaries = {lab: v for (_, _, v, _), lab in zip(results, labels, strict=True) if lab}
    return summaries, paths, {label_of[m, f]: value for m, f, value in trained}


def _training_fields(folder: Path, info: dict) -> dict:
    """The training fields of a training run's record, or ``ValueError`` naming the file."""
    missing = [key for key in TRAINING_FIELDS if key not in info]
    if missing or not isinstance(info["dev_history"], list):
        what = (f"lacks {', '.join(missing)}" if missing
                else f"has a {type(info['dev_history']).__name__} for dev_history")
        raise ValueError(f"compare: {folder / 'run_info.json'} {what}; allowed: the record a "
                         "training run writes (dev_history a list of evaluations)")
    return {key: info[key] for key in TRAINING_FIELDS}


@entry_point
def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+", type=Path, help="run folders with summary.json")
    parser.add_argument("--out", type=Path, default=Path("outputs/comparison"),
                        help="output folder (default: outputs/comparison)")
    args = parser.parse_args(argv)
    if args.out.exists() and not args.out.is_dir():
        raise ValueError(f"--out {args.out} is a file; allowed: a folder (new or a comparison's)")
    claim(args.out, "another --out")
    results, paths, trained = collect(args.folders)
    if len(paths) > 1:
        raise ValueError(f"compare: the runs were evaluated on different numbers of paths "
                         f"{sorted(paths)}; allowed: runs on the same common-noise paths")
    log.info("compare: writing to %s", args.out)
    args.out.mkdir(parents=True, exist_ok=True)
    table = "\n".join([
        "# Method comparison", "",
        f"Sources: {', '.join(str(f) for f in args.folders)}", "",
        "## Objective (90% intervals)", "", report.method_table(results), "",
        "## All statistics", "", report.detail_table(results), "",
        *(["## Checkpoint selection (development objective)", "",
           report.selection_table(trained), ""] if trained else []),
    ])
    (args.out / "table.md").write_text(table)
    report.plot_method_comparison(results, args.out / "method_comparison.png")
    if trained:
        report.plot_development_curves(trained, args.out / "development_curves.png")
    log.info("%s", table)
    log.info("wrote %s and its figures", args.out / "table.md")


if __name__ == "__main__":
    main()
