"""Command line: table 2 of the sensitivity study (and the across-seed variability) from a
multirun folder.

    python -m oversight_rl.train --multirun experiment=sensitivity      # the 11 configurations
    python -m oversight_rl.study outputs/multirun/train/<date> [--out DIR]

Writes ``table.md``, ``table.csv``, ``contrasts.csv``, ``figures/sensitivity.png`` and, when a
configuration ran with several training seeds (``experiment=seeds``), ``seeds.md`` and
``seeds.csv`` into ``--out`` (default: ``<folder>/study``); see
:mod:`oversight_rl.analysis.study`. A failed job, an invalid run, an unpaired run or a missing
configuration is named in the tables and on the console, and the command then exits 1 with an
``error:`` line that counts them (the tables are written all the same).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from oversight_rl.analysis.study import load_study
from oversight_rl.analysis.study_report import write_study
from oversight_rl.evaluation.summary import InvalidRunError
from oversight_rl.runs.cli import entry_point
from oversight_rl.runs.folder import claim

log = logging.getLogger(__name__)


@entry_point
def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="the multirun folder (hydra.sweep.dir)")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder (default: <folder>/study)")
    parser.add_argument("--expect", choices=("auto", "all", "found"), default="auto",
                        help="configurations that must be present: all 11, those found, or "
                        "(auto, the default) all 11 when the folder is a sensitivity study")
    parser.add_argument("--no-figures", dest="figures", action="store_false",
                        help="tables only")
    args = parser.parse_args(argv)
    out = args.out if args.out is not None else args.folder / "study"
    claim(out, "another --out")
    study = load_study(args.folder, expect=args.expect)
    written = write_study(study, out, figures=args.figures)
    log.info("%s", written["table.md"].read_text())
    if "seeds.md" in written:
        log.info("%s", written["seeds.md"].read_text())
    log.info("wrote %s", ", ".join(str(p) for p in written.values()))
    if study.problems:
        log.warning("%d problem(s):\n%s", len(study.problems),
                    "\n".join(f"  {p}" for p in study.problems))
        raise InvalidRunError(f"study: {len(study.problems)} problem(s) in {args.folder} (listed "
                              f"above and in the tables, written all the same), the first: "
                              f"{study.problems[0]}")


if __name__ == "__main__":
    main()
