"""The input probe (``probe.py``): its classification rule on outcomes of each class, a fast
subset of its cases with the tests, and each full case list behind the ``slow`` marker:

    python -m pytest -m slow tests/input_probe      # both lists, about half an hour on 2 cores
"""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import probe
import pytest

ROOT = Path(__file__).resolve().parents[2]
# (case id, the class it must get): a few of each command line, script and library surface
FAST = {
    "ev01": "clear", "ev29": "clear", "co09": "clear", "li01": "clear", "li22": "clear",
    "li05": "ok", "ck06": "clear", "lg05": "clear", "lg36": "ok", "lg40": "clear",
    "sb03": "clear", "sb01": "clear", "sb08": "ok", "ty01": "clear", "ty26": "clear",
    "ty21": "clear", "hy01": "clear", "cr01": "clear", "cr03": "clear", "pp08": "ok",
}


def _run_probe(tmp_path: Path, cases: str, only: list[str] | None = None) -> dict[str, dict]:
    command = [sys.executable, str(Path(probe.__file__)), "--root", str(ROOT), "--out",
               str(tmp_path / "out"), "--cases", cases]
    if only:
        command += ["--only", ",".join(only)]
    subprocess.run(command, check=True, cwd=ROOT, capture_output=True)
    with open(tmp_path / "out" / "results.csv", newline="") as f:
        return {row["id"]: row for row in csv.DictReader(f)}


def test_a_fast_subset_of_the_cases_gets_its_class(tmp_path):
    rows = _run_probe(tmp_path, "all", list(FAST))
    got = {case: rows[case]["class"] for case in FAST}
    assert got == FAST, {c: rows[c]["message"] for c in FAST if got[c] != FAST[c]}


@pytest.mark.slow
@pytest.mark.parametrize("cases", ["issue22", "issue32"])
def test_the_full_probe_finds_nothing_silent_lost_or_traceback(tmp_path, cases):
    rows = _run_probe(tmp_path, cases)
    bad = {i: (r["class"], r["message"]) for i, r in rows.items()
           if r["class"] in ("silent", "traceback", "lost_or_mixed", "hang")}
    assert not bad


# ------------------------------------------------------------------ the classification rule
def _cli(text: str, rc: int | None = 2, **case) -> tuple[str, str]:
    c = probe.Case("x", "cli", case.pop("names", ["eval.paths"]), argv=["evaluate"], **case)
    r = {"rc": rc, "timeout": rc is None, "text": text}
    return probe.classify_cli(c, r, case.pop("verdict", None))


def test_command_line_outcomes_get_their_classes():
    line = "error: eval.paths=-1 is out of range; allowed: integers in [2, inf)\n"
    assert _cli(line)[0] == "clear"
    assert _cli("error: something is wrong\n") == ("unclear", "does not name the setting")
    assert _cli(line + line) == ("unclear", "2 error: lines")
    assert _cli("Error executing job with overrides: []\neval.paths\n")[0] == "unclear"
    assert _cli("Traceback (most recent call last):\n  File x\nKeyError: 'eval.paths'\n",
                1)[0] == "traceback"
    assert _cli("", -9)[0] == "traceback"
    assert _cli("done\n", 0) == ("silent", "exit 0")
    assert _cli("done\n", 0, valid=True) == ("ok", "")
    assert _cli("", None)[0] == "hang"
    lost = ("lost_or_mixed", "1 file(s) of the existing run changed")
    assert probe.classify_cli(probe.Case("x", "cli", []), {"rc": 0, "timeout": False,
                                                           "text": ""}, lost) == lost


def test_a_broken_pipe_and_an_error_on_a_progress_bar_are_unclear():
    pipe = "usage: train\nException ignored in: <_io.TextIOWrapper name='<stdout>'>\n"
    assert _cli(pipe, 0, valid=True) == ("unclear", "a broken-pipe error line")
    bar = "\revaluate:  25%|##   | 40/160 [00:01<00:03, 40.0decision/s]error: eval.paths=1 bad\n"
    assert _cli(bar)[0] == "unclear"
    cleared = "\revaluate:  25%|##   | 40/160 [00:01<00:03]\nerror: eval.paths=1 bad\n"
    assert _cli(cleared)[0] == "clear"


def test_library_outcomes_get_their_classes():
    case = probe.Case("x", "lib", ["paths"])

    def lib(exc_type, msg="", mro=(), wrong=()):
        r = {"rc": 0, "timeout": False, "exc_type": exc_type, "exc_msg": msg,
             "exc_mro": [exc_type, *mro], "wrong": list(wrong)}
        return probe.classify_lib(case, r)[0]

    assert lib("ValueError", "paths=1 is out of range; allowed: integers in [2, inf)") == "clear"
    assert lib("ValueError", "bad value") == "unclear"
    assert lib("ValueError", "paths=1\nis out of range") == "unclear"
    assert lib("AttributeError", "'str' object has no attribute 'params'") == "traceback"
    assert lib(None) == "silent"
    assert lib(None, wrong=["nu=9 accepted"]) == "silent"
    assert probe.classify_lib(case, {"rc": 1, "timeout": False})[0] == "traceback"
