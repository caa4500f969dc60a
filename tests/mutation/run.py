"""The mutation check (issue 33): each mutant of :mod:`mutants` applied alone to a temporary
copy of the checkout, its relevant tests run against it (``pytest -x -q``, niced, one at a
time), the survivors then against their larger set; writes ``RESULTS.md`` (mutant -> the
first test that fails) beside this file.

Usage, from the checkout's root::

    python tests/mutation/run.py            # every mutant
    python tests/mutation/run.py NAME ...   # the named ones
    python tests/mutation/run.py --check    # only that each mutant applies to the code

A tool, not a test: nothing runs on import (pytest's ``--doctest-modules`` leaves it alone, and
``conftest.py`` here keeps the folder out of the collection).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
COPIED = ("oversight_rl", "tests", "conf", "pyproject.toml")  # what a mutant may change or read
LINKED = ("outputs", "docs", "examples", "README.md")  # read-only, shared with the checkout
FAILED = re.compile(r"^(?:FAILED|ERROR) (\S+)", re.MULTILINE)


def _mutants():
    sys.path.insert(0, str(HERE))
    from mutants import MUTANTS

    return MUTANTS


def check(mutants) -> list[str]:
    """The problems of the mutant list: an ``old`` that does not occur exactly once."""
    problems = []
    for m in mutants:
        count = (ROOT / m.path).read_text().count(m.old)
        if count != 1:
            problems.append(f"{m.name}: its old text occurs {count} times in {m.path}")
    names = [m.name for m in mutants]
    problems += [f"{n}: named twice" for n in set(names) if names.count(n) > 1]
    return problems


def copy_checkout() -> Path:
    work = Path(tempfile.mkdtemp(prefix="mutation-"))
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache")
    for name in COPIED:
        source = ROOT / name
        if source.is_dir():
            shutil.copytree(source, work / name, ignore=ignore)
        elif source.exists():
            shutil.copy2(source, work / name)
    for name in LINKED:
        if (ROOT / name).exists():
            (work / name).symlink_to(ROOT / name)
    return work


def pytest(work: Path, args, timeout: int) -> tuple[int, str, float]:
    """``(exit code, output, seconds)`` of ``pytest -x -q args`` in ``work``."""
    env = {**os.environ, "PYTHONPATH": str(work), "PYTHONDONTWRITEBYTECODE": "1",
           "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "WANDB_MODE": "offline"}
    env.pop("HYDRA_FULL_ERROR", None)
    command = ["nice", "-n", "10", sys.executable, "-m", "pytest", "-x", "-q",
               "-p", "no:cacheprovider", "--no-header", "-W", "ignore", *args]
    start = time.perf_counter()
    try:
        done = subprocess.run(command, cwd=work, env=env, capture_output=True, text=True,
                              timeout=timeout, check=False)
        return done.returncode, done.stdout + done.stderr, time.perf_counter() - start
    except subprocess.TimeoutExpired as err:
        out = (err.stdout or b"").decode() if isinstance(err.stdout, bytes) else (err.stdout or "")
        return -1, out + "\nTIMEOUT", time.perf_counter() - start


def verdict(code: int, output: str) -> tuple[str, str]:
    """``(killed | survived | broken, the first failing test)``."""
    if code == 0:
        return "survived", ""
    found = FAILED.search(output)
    if code in (1, 2) and found:
        return "killed", found.group(1)
    return "broken", output.strip().splitlines()[-1] if output.strip() else f"exit {code}"


def run(mutants, timeout: int) -> list[dict]:
    work = copy_checkout()
    results = []
    try:
        first = list(dict.fromkeys(t for m in mutants for t in m.tests))
        code, output, seconds = pytest(work, first, 4 * timeout)
        if code != 0:  # else a failure would be taken for a kill
            raise SystemExit(f"the unmutated copy fails its tests:\n{output[-3000:]}")
        print(f"unmutated: {len(first)} test sets pass ({seconds:.0f} s)", flush=True)
        for m in mutants:
            target = work / m.path
            original = target.read_text()
            target.write_text(original.replace(m.old, m.new, 1))
            try:
                code, output, seconds = pytest(work, m.tests, timeout)
                state, caught = verdict(code, output)
                wide = False
                if state == "survived":
                    code, output, more = pytest(work, m.wide, 4 * timeout)
                    seconds += more
                    state, caught = verdict(code, output)
                    wide = True
            finally:
                target.write_text(original)
            row = {"name": m.name, "path": m.path, "what": m.what, "state": state,
                   "caught": caught, "wide": wide, "seconds": seconds}
            results.append(row)
            print(f"{m.name}: {state} {caught} ({seconds:.0f} s{', wide set' if wide else ''})",
                  flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return results


def write_results(results: list[dict], path: Path) -> None:
    killed = sum(r["state"] == "killed" for r in results)
    lines = ["# Mutation check (issue 33)", "",
             (f"{len(results)} mutants, {killed} killed; command: `python tests/mutation/run.py` "
             "(each mutant alone on a temporary copy, its relevant tests with `pytest -x -q`, "
             "survivors then against their larger set). A mutant is *killed* when a test fails "
             "(the first failing test is named), *broken* when the run errs otherwise."), "",
             "| mutant | module | the bug | result | first failing test | s |",
             "|---|---|---|---|---|---|"]
    for r in results:
        module = r["path"].removeprefix("oversight_rl/")
        where = r["caught"].replace("|", "\\|") + (" (larger set)" if r["wide"] else "")
        lines.append(f"| {r['name']} | {module} | {r['what']} | {r['state']} | {where} | "
                     f"{r['seconds']:.0f} |")
    path.write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="mutants to run (default: all)")
    parser.add_argument("--check", action="store_true", help="only check that each applies")
    parser.add_argument("--timeout", type=int, default=600, help="seconds per test run")
    parser.add_argument("--out", type=Path, default=HERE / "RESULTS.md")
    args = parser.parse_args(argv)
    mutants = _mutants()
    if args.names:
        unknown = set(args.names) - {m.name for m in mutants}
        if unknown:
            parser.error(f"unknown mutants: {', '.join(sorted(unknown))}")
        mutants = [m for m in mutants if m.name in args.names]
    problems = check(mutants)
    if problems or args.check:
        print("\n".join(problems) or f"{len(mutants)} mutants apply")
        return 1 if problems else 0
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # the copy goes on a kill too
    results = run(mutants, args.timeout)
    write_results(results, args.out)
    return 0 if all(r["state"] == "killed" for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
