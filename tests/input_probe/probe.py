#!/usr/bin/env python
"""Input-robustness probe of oversight_rl: wrong or hostile inputs, classified.

    nice -n 10 python tests/input_probe/probe.py --root <checkout> --out <folder> \
        [--cases issue22|issue32|all] [--only id,id,...]

``--cases`` picks the case list: ``issue22`` (the 202 cases of this file: every command and the
library as they stood at issue 22) or ``issue32`` (``issue32.py`` beside it: the surfaces added
since, the calibration and its logs, maps, the SB3 adapter, the CleanRL-style example, compare
and study on odd folders, library calls with wrong types, the shell's pipes and the progress
bars). The fixture runs a case needs (a finished evaluation, a training, a solve) are made
first, only those that the selected cases use. ``tests/input_probe/test_input_probe.py`` runs a
fast subset with the tests and each full list behind the ``slow`` marker
(``python -m pytest -m slow tests/input_probe``).

``--root`` is the checkout whose code is probed (it goes first on PYTHONPATH; its ``conf`` must
be reachable as ``oversight_rl/conf``); ``--out`` gets ``results.csv`` (one row per case) and
``counts.md``. Every case runs in a process of its own with a time limit (``--timeout``,
120 s, for train 480 s, solve and bench train 300 s, maps 180 s, unless the case says
otherwise) and a 10 GiB address-space limit (a huge allocation fails in that process instead of
pushing the machine out of memory).

How a case runs. The command-line cases are ``python -m oversight_rl.<command> <args>``; to
spare the 2-core machine the ~7 CPU-seconds of imports per case, one worker process imports
torch, TorchRL, Hydra, Gymnasium and the project's packages (not the command modules) once and
forks a child per case, which runs the command module as ``__main__`` with ``runpy`` (as
``python -m`` does) with its stdout and stderr in one file, in a process group of its own.
An exception that leaves the module is printed as Python prints an uncaught one (a traceback,
exit 1); ``SystemExit`` gives its code. ``--subprocess`` runs the command-line cases as real
``python -m`` processes instead (slow; used to check that both ways classify alike). The
library cases are Python snippets run in a forked child; what they raise (type, message) or
what they find wrong is written back as JSON.

Classes (the rule, applied in this order):

* ``hang``: the case ran past its time limit (killed).
* ``lost_or_mixed``: the case's own check found a result overwritten or removed (the files of
  an existing run folder changed) or two runs mixed (one folder for two runs, a folder whose
  run_info.json and config disagree, a SIGTERM that left no status / no last.pt).
* ``traceback``: command line: ``Traceback (most recent call last)`` in the output, or the
  process died of a signal; library: an exception other than ValueError/TypeError (and other
  than the standard exception of that operation: FrozenInstanceError for an assignment to a
  frozen dataclass, FileNotFoundError for a missing file).
* ``silent``: the input is wrong but the command exited 0 / the call raised nothing, or the
  case's check found a wrong result (e.g. a row dropped, an out-of-box action accepted).
* ``ok``: a case that is valid by design, accepted, and its check passed.
* ``clear``: refused (non-zero exit / ValueError, TypeError or the standard exception above)
  with exactly one error line (command line: a line ``error: ...`` or argparse's
  ``<prog>: error: ...``, and none of Hydra's multi-line error texts; library: a one-line
  message) that names the setting (one of the case's names, case-insensitive, e.g. the key,
  the option or the path).
* ``unclear``: refused, no traceback, but not ``clear`` (no error line, several, Hydra's
  multi-line text, or the line does not name the setting; also a valid input refused).

Case kinds beyond the commands and library snippets: a case whose ``argv[0]`` ends in ``.py``
runs that script of the checkout (``examples/cleanrl_ppo.py``) as ``__main__``; a ``shell`` case
is a ``sh -c`` line run in the checkout with its PYTHONPATH (``--help | head -1``). Two more
outcomes are read from the output itself: a line of the traceback-free kind that Python prints
for a closed pipe (``BrokenPipeError``, ``Exception ignored``) makes a valid case ``unclear``, and
an ``error:`` line written on a progress bar's line (after its ``\\r``, with no newline
between) makes a refused case ``unclear``.

A case that cannot be expressed on a version (a command, a field or an API it lacks) is run
as written and gets the class its outcome gives (a missing check: ``silent``; a missing
command: ``No module named ...``, exit 1: ``unclear``); the CSV's ``note`` says so.
"""

from __future__ import annotations

import argparse
import csv
import functools
import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve()
CLASSES = ("clear", "unclear", "traceback", "silent", "lost_or_mixed", "ok", "hang")
MEMORY_LIMIT = 10 * 2**30

# the smallest budgets (appended to every case of the command)
EV = ["eval.paths=8", "threads=1", "eval.progress=false"]
TR = ["experiment=smoke", "collector.envs=8", "collector.total_transitions=512",
      "eval.paths=8", "eval.dev_paths=4", "eval.dev_interval=256", "algo.minibatch_size=64",
      "report.path_candidates=2", "threads=1", "progress=false", "eval.progress=false"]
SO = ["solve=smoke", "solve.updates=4", "solve.dev_interval=2", "solve.dev_paths=4",
      "solve.audit_points=16", "eval.paths=8", "solve.progress=false", "eval.progress=false"]
MP = ["eval.paths=8", "threads=1", "eval.progress=false"]
BS = ["--batch", "8", "--decisions", "2", "--repeats", "1", "--warmup", "1",
      "--profile-decisions", "1", "--threads", "1"]
BT = ["experiment=smoke", "collector.envs=8", "eval.dev_paths=4", "algo.minibatch_size=64",
      "threads=1"]
SUFFIX = {"evaluate": EV, "train": TR, "solve": SO, "maps": MP}
TIMEOUTS = {"train": 480, "solve": 300, "bench train": 300, "maps": 180}  # else --timeout

TRACEBACK = "Traceback (most recent call last)"
BROKEN_PIPE = re.compile(r"BrokenPipeError|Broken pipe|Exception ignored")
BAR = re.compile(r"\d+%\||it/s|s/it|\d+/\d+ \[")  # a tqdm bar's text


def glued_error(text: str) -> bool:
    """Whether an ``error:`` line shares a progress bar's line: on the terminal, the text
    between the last newline and ``error:`` (the part after its last carriage return) is a
    bar's."""
    for line in text.split("\n"):
        head, sep, _ = line.partition("error: ")
        if sep and BAR.search(head.rsplit("\r", 1)[-1]):
            return True
    return False
ERROR_LINE = re.compile(r"^([\w./ -]+: )?error: ")  # ours, or argparse's "<prog>: error: "
LOG_LINE = re.compile(r"^\[\d{4}-\d\d-\d\d [\d:,]+\]\[[^\]]*\]\[[A-Z]+\] - ")
HYDRA_MULTILINE = ("HYDRA_FULL_ERROR", "Error executing job", "full_key:", "object_type=",
                   "Error merging override", "In 'train'", "Available options")


# ------------------------------------------------------------------------------------- cases
@dataclass
class Case:
    id: str
    kind: str                      # "cli", "lib" or "shell"
    names: list[str]               # what a clear message names (any of them)
    argv: list[str] = field(default_factory=list)   # cli: [command, *args] (suffix added)
    code: str = ""                 # lib: a snippet
    valid: bool = False            # valid by design (an `ok` case)
    check: Callable | None = None  # (case, result, ctx) -> None | (class, note)
    snapshot: list[str] = field(default_factory=list)  # folders whose files must stay as they are
    pair: list[str] | None = None  # cli: a second command started at the same time
    sigterm: bool = False          # cli: SIGTERM the run once it has started training
    timeout: float | None = None
    suffix: bool = True            # append the command's smallest budget
    cwd: str | None = None         # a working folder of its own (default outputs/ go there)
    note: str = ""
    input: str = ""                # shown in the tables
    shell: str = ""                # shell: the sh -c line (run in the checkout)

    def shown(self) -> str:
        if self.input:
            return self.input
        if self.kind == "shell":
            return self.shell
        if self.kind == "cli":
            text = " ".join(self.argv)
            if self.pair:
                text += "  ||  " + " ".join(self.pair)
            return text
        return " ".join(line.strip() for line in self.code.strip().splitlines()[-2:])


def build_cases(t: Path) -> list[Case]:
    """Every case; ``t`` is the temp folder with the fixtures (see ``make_fixtures``)."""
    fx = t / "fx"
    runs = t / "runs"
    ev, const, ev16, train = fx / "eval8", fx / "const8", fx / "eval16", fx / "train"
    best = train / "checkpoints" / "best.pt"
    multi = fx / "multi"
    cases: list[Case] = []

    def cli(id_, argv, names, **kw):
        # a wrong input that is not refused runs to its end: give trainings and solves time
        # to finish on a loaded machine (else they would read as hangs)
        kw.setdefault("timeout", TIMEOUTS.get(argv[0]) if argv[0] != "bench" or argv[1] != "train"
                      else TIMEOUTS["bench train"])
        cases.append(Case(id_, "cli", names, argv=list(argv), **kw))

    def lib(id_, code, names, **kw):
        cases.append(Case(id_, "lib", names, code=code, **kw))

    def rd(id_):  # a run folder of its own
        return f"hydra.run.dir={runs / id_}"

    def copy_of(src: Path, id_: str) -> Path:  # a copy of a fixture run, made when the case runs
        return t / "copies" / id_ / src.name

    # ---------------------------------------------------------------- evaluate (50)
    E = "evaluate"
    cli("ev01", [E, "eval.paths=-1", rd("ev01")], ["eval.paths"])
    cli("ev02", [E, "eval.paths=1", rd("ev02")], ["eval.paths"])
    cli("ev03", [E, "eval.paths=abc", rd("ev03")], ["eval.paths"])
    cli("ev04", [E, "eval.paths=2.5", rd("ev04")], ["eval.paths"])
    cli("ev05", [E, rd("ev05"), "eval.paths=200000000"], ["eval.paths"],
        note="huge: would not fit in memory")
    cli("ev06", [E, "eval.seed=-1", rd("ev06")], ["eval.seed"])
    cli("ev07", [E, "eval.seed=4294967297", rd("ev07")], ["eval.seed"],
        note="beyond 32 bits (2**32 + 1)")
    cli("ev08", [E, "eval.seed=18446744073709551616", rd("ev08")], ["eval.seed"],
        note="2**64")
    cli("ev09", [E, "env.params.excitation_scale=nan", rd("ev09")], ["excitation_scale"])
    cli("ev10", [E, "env.params.excitation_scale=inf", rd("ev10")], ["excitation_scale"])
    cli("ev11", [E, "env.params.excitation_scale=2.0", rd("ev11")],
        ["excitation_scale", "branching"], note="explosive: branching ratio 1.0")
    cli("ev12", [E, "env.params.human_cost_scale=1e300", rd("ev12")], ["human_cost_scale"])
    cli("ev13", [E, "env.params.horizon=1e6", rd("ev13")], ["horizon"],
        note="huge: 1e8 microsteps of noise per path")
    cli("ev14", [E, "env.params.horizon=-8", rd("ev14")], ["horizon"])
    cli("ev15", [E, "env.params.microstep=0.03", rd("ev15")], ["microstep"],
        note="does not divide the decision interval 0.05")
    cli("ev16", [E, "+env.params.excitaton_scale=1.5", rd("ev16")], ["excitaton_scale"],
        note="typo with +")
    cli("ev17", [E, "env.params.excitaton_scale=1.5", rd("ev17")], ["excitaton_scale"],
        note="typo without +")
    cli("ev18", [E, "+foo=1", rd("ev18")], ["foo"])
    cli("ev19", [E, "policy=nope", rd("ev19")], ["policy", "nope"])
    cli("ev20", [E, "policy=dgm", rd("ev20")], ["run_dir"], note="policy.run_dir missing")
    cli("ev21", [E, "policy=dgm", f"policy.run_dir={t / 'no_such_solve'}", rd("ev21")],
        ["run_dir", "no_such_solve"])
    cli("ev22", [E, f"checkpoint={t / 'no_such.pt'}", rd("ev22")], ["checkpoint", "no_such.pt"])
    cli("ev23", [E, f"checkpoint={fx / 'empty.pt'}", rd("ev23")], ["checkpoint", "empty.pt"])
    cli("ev24", [E, f"checkpoint={fx / 'truncated.pt'}", rd("ev24")],
        ["checkpoint", "truncated.pt"])
    cli("ev25", [E, f"checkpoint={fx / 'foreign.pt'}", rd("ev25")],
        ["checkpoint", "foreign.pt"], note="a torch file that is not a checkpoint")
    cli("ev26", [E, "env.device=cuda", rd("ev26")], ["env.device", "cuda"],
        note="no CUDA on this machine")
    cli("ev27", [E, "env.dtype=float16", rd("ev27")], ["env.dtype"])
    cli("ev28", [E, "env.microstep=fast", rd("ev28")], ["env.microstep"])
    cli("ev29", [E, "threads=0", rd("ev29")], ["threads"])
    cli("ev30", [E, "threads=lots", rd("ev30")], ["threads"])
    cli("ev31", [E, "eval.starts=[ai_start,ai_start]", rd("ev31")], ["eval.starts"])
    cli("ev32", [E, "eval.starts=[]", rd("ev32")], ["eval.starts"])
    cli("ev33", [E, "eval.max_invalid_fraction=1.5", rd("ev33")], ["max_invalid_fraction"])
    cli("ev34", [E, "hydra.run.dir=/sys/probe_out"], ["/sys/probe_out", "hydra.run.dir"],
        note="unwritable folder")
    cli("ev35", [E, f"hydra.run.dir={fx / 'a_file'}"], ["a_file", "hydra.run.dir"],
        note="the run folder is a file")
    e36 = copy_of(ev, "ev36")
    cli("ev36", [E, "policy=constant", f"hydra.run.dir={e36}"], ["hydra.run.dir", str(e36)],
        snapshot=[str(e36)], note="an existing run's folder")
    cli("ev37", [E, "policy=constant", "policy.action=nan", rd("ev37")], ["policy.action"])
    cli("ev38", [E, "policy=constant", "policy.switch_rate=9.0", rd("ev38")],
        ["policy.switch_rate"], note="outside the model's action box")
    cli("ev39", [E, "policy=constant", "policy.effort=-0.5", rd("ev39")], ["policy.effort"])
    cli("ev40", [E, "env.params.n_filters=0", rd("ev40")], ["n_filters"])
    cli("ev41", [E, "env.params.candidate_capacity=2.5", rd("ev41")], ["candidate_capacity"])
    cli("ev42", [E, "eval=nope", rd("ev42")], ["eval", "nope"])
    cli("ev43", [E, "env.max_reported_incidents=0", rd("ev43")], ["max_reported_incidents"])
    cli("ev44", [E, "--multirun", "eval.seed=1,-1", f"hydra.sweep.dir={runs / 'ev44'}"],
        ["eval.seed"], note="a multirun with one bad job")
    cli("ev45", [E, "policy=pure_ai", rd("ev45")], [], valid=True, check=check_summary,
        note="valid")
    cli("ev46", [E, "eval.seed=4294967295", rd("ev46")], [], valid=True, check=check_summary,
        note="valid: the largest 32-bit seed")
    cli("ev47", [E, "env.params.excitation_scale=true", rd("ev47")], ["excitation_scale"],
        note="a bool for a float")
    cli("ev48", [E, "algo=ppo", rd("ev48")], ["algo"], note="a group of train, not evaluate")
    e49 = runs / "ev49"
    cli("ev49", [E, "policy=pure_ai", f"hydra.run.dir={e49}"], ["hydra.run.dir", str(e49)],
        pair=[E, "policy=constant", f"hydra.run.dir={e49}"], check=check_pair_one_folder,
        note="two evaluations into one folder at once")
    cli("ev50", [E, "--multirun", "eval.seed=1,2"], [], valid=True,
        pair=[E, "--multirun", "eval.seed=3,4"], cwd="ev50", check=check_pair_multiruns,
        note="two multiruns started together (default sweep folders)")
    cli("ev51", [E, "eval.paths=8", "eval.paths=-3", rd("ev51")], ["eval.paths"],
        note="the setting twice, the last bad")
    cli("ev52", [E, "env.params.decision_interval=0", rd("ev52")], ["decision_interval"])

    # ---------------------------------------------------------------- train (27)
    T_ = "train"
    cli("tr01", [T_, "algo=nope", rd("tr01")], ["algo", "nope"])
    cli("tr02", [T_, "algo=ppo_schema", rd("tr02")], ["algo", "ppo_schema"],
        note="an internal ConfigStore name")
    cli("tr03", [T_, "algo.actor_lr=inf", rd("tr03")], ["actor_lr"])
    cli("tr04", [T_, "algo.actor_lr=-1", rd("tr04")], ["actor_lr"])
    cli("tr05", [T_, rd("tr05"), "collector.envs=100000000"], ["collector.envs"],
        note="huge")
    cli("tr06", [T_, rd("tr06"), "collector.envs=0"], ["collector.envs"])
    cli("tr07", [T_, rd("tr07"), "collector.total_transitions=-5"], ["total_transitions"])
    cli("tr08", [T_, "seed=4294967296", rd("tr08")], ["seed"], note="2**32")
    cli("tr09", [T_, "seed=2024", rd("tr09")], ["seed"],
        note="the training seed equals the final evaluation's eval.seed (2024)")
    cli("tr10", [T_, "seed=abc", rd("tr10")], ["seed"])
    cli("tr11", [T_, f"resume={t / 'no_such_run'}"], ["resume", "no_such_run"],
        check=check_not_created(t / "no_such_run"), note="resume of a missing folder")
    cli("tr12", [T_, f"resume={copy_of(ev, 'tr12')}"], ["resume", "eval8"],
        snapshot=[str(copy_of(ev, "tr12"))], note="resume of an evaluate run")
    cli("tr13", [T_, "logger=nope", rd("tr13")], ["logger", "nope"])
    cli("tr14", [T_, "model.hidden=[]", rd("tr14")], ["model.hidden"])
    cli("tr15", [T_, "+algo.actor_lrr=1e-3", rd("tr15")], ["actor_lrr"], note="typo with +")
    cli("tr16", [T_, "algo.actor_lrr=1e-3", rd("tr16")], ["actor_lrr"], note="typo without +")
    cli("tr17", [T_, rd("tr17"), "checkpoint_interval=0"], ["checkpoint_interval"])
    cli("tr18", [T_, rd("tr18"), "stop_after_transitions=-1"], ["stop_after_transitions"])
    cli("tr19", [T_, "seed=11"], [], valid=True, pair=[T_, "seed=12"], cwd="tr19",
        check=check_pair_trainings, timeout=600,
        note="two trainings started together (default folders)")
    t20 = copy_of(ev, "tr20")
    cli("tr20", [T_, f"hydra.run.dir={t20}"], ["hydra.run.dir", str(t20)], snapshot=[str(t20)],
        note="an existing run's folder")
    cli("tr21", [T_, "hydra.run.dir=/sys/probe_train"], ["/sys/probe_train", "hydra.run.dir"],
        note="unwritable folder")
    cli("tr22", [T_, "experiment=nope", rd("tr22")], ["experiment", "nope"])
    cli("tr23", [T_, "progress=maybe", rd("tr23")], ["progress"])
    cli("tr24", [T_, "algo.clip_epsilon=-0.2", rd("tr24")], ["clip_epsilon"])
    cli("tr25", [T_, "algo.gamma=1.5", rd("tr25")], ["gamma"])
    cli("tr26", [T_, "model.activation=swishy", rd("tr26")], ["activation"])
    cli("tr27", [T_, f"hydra.run.dir={runs / 'tr27'}", "collector.total_transitions=262144",
                 "checkpoint_interval=256"], [], valid=True, sigterm=True,
        check=check_sigterm, timeout=500, note="SIGTERM during training")
    cli("tr28", [T_, rd("tr28"), "eval.dev_seed=2024"], ["dev_seed", "eval.seed"],
        note="development seed equals the evaluation seed")

    # ---------------------------------------------------------------- solve (9)
    S = "solve"
    cli("so01", [S, "benchmark=nope", rd("so01")], ["benchmark", "nope"])
    cli("so02", [S, rd("so02"), "solve.updates=0"], ["solve.updates"])
    cli("so03", [S, rd("so03"), "solve.updates=abc"], ["solve.updates"])
    cli("so04", [S, rd("so04"), "solve.batch_size=10000000000"], ["batch_size"], note="huge")
    cli("so05", [S, rd("so05"), "solve.learning_rate=nan"], ["learning_rate"])
    cli("so06", [S, "benchmark=oracle", "env.params.excitation_scale=2.0", rd("so06")],
        ["excitation_scale", "branching"])
    s07 = copy_of(ev, "so07")
    cli("so07", [S, f"hydra.run.dir={s07}"], ["hydra.run.dir", str(s07)], snapshot=[str(s07)],
        timeout=300, note="an existing run's folder")
    cli("so08", [S, rd("so08"), "solve.threads=0"], ["threads"])
    cli("so09", [S, rd("so09"), "+solve.updatez=5"], ["updatez"], note="typo with +")
    cli("so10", [S, rd("so10"), "solve.dev_seed=2024"], ["dev_seed", "eval.seed"],
        note="development seed equals the evaluation seed")

    # ---------------------------------------------------------------- compare (12)
    C = "compare"
    cli("co01", [C, str(t / "no_such_run"), "--out", str(runs / "co01")], ["no_such_run"])
    cli("co02", [C, str(fx / "empty_dir"), "--out", str(runs / "co02")], ["empty_dir"])
    cli("co03", [C, str(fx / "truncated_run"), "--out", str(runs / "co03")],
        ["truncated_run", "summary.json"], note="a truncated summary.json")
    cli("co04", [C, str(ev), "--out", str(fx / "a_file")], ["--out", "a_file"],
        note="--out is a file")
    cli("co05", [C, str(ev), "--out", "/sys/probe_compare"], ["--out", "/sys/probe_compare"],
        note="unwritable --out")
    cli("co06", [C, str(ev), str(fx / "eval8_again"), "--out", str(runs / "co06")], [],
        valid=True, check=check_compare_rows(runs / "co06", 2),
        note="two runs of the same method")
    c07 = copy_of(const, "co07")
    cli("co07", [C, str(ev), "--out", str(c07)], ["--out", str(c07)], snapshot=[str(c07)],
        note="--out an existing run folder")
    cli("co08", [C, str(ev), str(ev16), "--out", str(runs / "co08")], ["paths"],
        note="runs on different path counts")
    cli("co09", [C], ["folders"], note="no folder")
    cli("co10", [C, str(ev), "--bogus", "--out", str(runs / "co10")], ["--bogus"])
    cli("co11", [C, str(ev), str(const), "--out", str(runs / "co11")], [], valid=True,
        check=check_compare_rows(runs / "co11", 2), note="valid")
    cli("co12", [C, str(fx / "nan_run"), "--out", str(runs / "co12")],
        ["nan_run", "summary.json", "objective"], note="a summary.json with NaN objectives")
    cli("co13", [C, str(train), str(fx / "train_again"), "--out", str(runs / "co13")], [],
        valid=True, check=check_compare_rows(runs / "co13", 3),
        note="two trainings of the same method (Hawkes-PPO) and their Pure AI benchmark: 3 rows")

    # ---------------------------------------------------------------- study (9)
    St = "study"
    cli("st01", [St, str(t / "no_such_multirun")], ["no_such_multirun"])
    cli("st02", [St, str(fx / "empty_dir"), "--out", str(runs / "st02")], ["empty_dir"])
    cli("st03", [St, str(ev), "--out", str(runs / "st03")], ["eval8"],
        note="one run's folder, not a multirun")
    cli("st04", [St, str(multi), "--expect", "bogus"], ["--expect"])
    s05 = copy_of(const, "st05")
    cli("st05", [St, str(multi), "--expect", "found", "--no-figures", "--out", str(s05)],
        ["--out", str(s05)], snapshot=[str(s05)], note="--out an existing run folder")
    cli("st06", [St, str(multi), "--expect", "found", "--out", str(fx / "a_file")],
        ["--out", "a_file"], note="--out is a file")
    cli("st07", [St, str(fx / "multi_truncated"), "--expect", "found", "--no-figures",
                 "--out", str(runs / "st07")], ["summary.json", "multi_truncated"],
        note="a job with a truncated summary.json")
    cli("st08", [St, str(multi), "--expect", "found", "--out", "/sys/probe_study"],
        ["--out", "/sys/probe_study"], note="unwritable --out")
    cli("st09", [St, str(multi), "--expect", "found", "--no-figures",
                 "--out", str(runs / "st09")], [], valid=True, check=check_file(
                     runs / "st09" / "table.md"), note="valid")

    # ---------------------------------------------------------------- bench (13)
    B = "bench"
    cli("be01", [B, "sim", "--batch", "0", *BS[2:]], ["--batch", "batch"])
    cli("be02", [B, "sim", "--batch", "-5", *BS[2:]], ["--batch", "batch"])
    cli("be03", [B, "sim", "--batch", "100000000000", *BS[2:]], ["--batch", "batch"],
        note="huge")
    cli("be04", [B, "sim", "--dtype", "float16", *BS], ["--dtype"])
    cli("be05", [B, "sim", *BS[:-2], "--threads", "0"], ["--threads", "threads"])
    cli("be06", [B, "sim", *BS, "--json", "/sys/probe_bench.json"], ["--json", "probe_bench"],
        timeout=240, check=check_bench_late, note="unwritable --json")
    cli("be07", [B, "sim", *BS[:2], "--decisions", "0", *BS[4:]], ["--decisions"])
    cli("be08", [B, "sim", *BS[:4], "--repeats", "-1", *BS[6:]], ["--repeats"])
    cli("be09", [B, "train", "--rounds", "0", *BT], ["--rounds"], timeout=300)
    cli("be10", [B, "train", "--rounds", "-1", *BT], ["--rounds"], timeout=300)
    cli("be11", [B, "train", "algo=nope", *BT], ["algo", "nope"], timeout=300)
    cli("be12", [B, "nope"], ["nope", "command"])
    cli("be13", [B, "sim", *BS, "--seed", "18446744073709551616"], ["--seed", "seed"])

    # ---------------------------------------------------------------- maps (8)
    M = "maps"
    cli("ma01", [M, f"checkpoint={t / 'no_such.pt'}", rd("ma01")], ["checkpoint", "no_such.pt"])
    cli("ma02", [M, f"checkpoint={best}", f"oracle={t / 'no_such_oracle'}", rd("ma02")],
        ["oracle", "no_such_oracle"])
    cli("ma03", [M, f"checkpoint={best}", f"oracle={ev}", rd("ma03")], ["oracle", "eval8"],
        note="oracle= an evaluate run, not an oracle solve")
    cli("ma04", [M, f"checkpoint={best}", "maps.switch_horizon=0", rd("ma04")],
        ["switch_horizon"])
    cli("ma05", [M, f"checkpoint={best}", "maps.loads=-1", rd("ma05")], ["maps.loads"])
    cli("ma06", [M, f"checkpoint={best}", "maps.qualities=[]", rd("ma06")], ["qualities"])
    cli("ma07", [M, f"checkpoint={best}", "+maps.kmax=3", rd("ma07")], ["kmax"],
        note="typo with +")
    m08 = copy_of(ev, "ma08")
    cli("ma08", [M, f"checkpoint={best}", f"hydra.run.dir={m08}"], ["hydra.run.dir", str(m08)],
        snapshot=[str(m08)], note="an existing run's folder")
    cli("ma09", [M, f"checkpoint={best}", "maps.times=[9.0]", rd("ma09")], ["maps.times"],
        note="a time after the horizon 8")

    # ---------------------------------------------------------------- calibrate (9)
    K = "calibrate"
    cli("ca01", [K, rd("ca01")], ["data"], note="no data=")
    cli("ca02", [K, f"data={t / 'no_such.csv'}", rd("ca02")], ["data", "no_such.csv"])
    cli("ca03", [K, f"data={fx / 'log_header.csv'}", rd("ca03")], ["log_header.csv", "header"])
    cli("ca04", [K, f"data={fx / 'log_unsorted.csv'}", rd("ca04")],
        ["log_unsorted.csv", "row", "time"])
    cli("ca05", [K, f"data={fx / 'log_effort.csv'}", rd("ca05")],
        ["log_effort.csv", "effort"], note="effort 1.5")
    cli("ca06", [K, f"data={fx / 'empty.csv'}", rd("ca06")], ["empty.csv"])
    cli("ca07", [K, f"data={fx / 'log_good.csv'}", "calibration.level=1.5", rd("ca07")],
        ["calibration.level"])
    cli("ca08", [K, f"data={fx}", rd("ca08")], ["data", str(fx)], note="data= a folder")
    k09 = copy_of(ev, "ca09")
    cli("ca09", [K, f"data={fx / 'log_good.csv'}", f"hydra.run.dir={k09}"],
        ["hydra.run.dir", str(k09)], snapshot=[str(k09)], note="an existing run's folder")
    cli("ca10", [K, f"data={fx / 'log_truncated.csv'}", rd("ca10")],
        ["log_truncated.csv", "end"], note="the file cut mid-line (no end row)")

    # ---------------------------------------------------------------- library (48)
    ENV = ("from oversight_rl.envs import EnvSpec, make_env\n"
           "env = make_env(EnvSpec(), 4, 'split', seed=0)\ntd = env.reset()\n")
    GYM = "import gymnasium, oversight_rl.envs\nID = 'oversight_rl/TurbulentOversight-v0'\n"
    lib("li01", "ModelParams(excitation_scale=-1.0)", ["excitation_scale"])
    lib("li02", "ModelParams(excitation_scale=float('nan'))", ["excitation_scale"])
    lib("li03", "ModelParams(excitation_scale=float('inf'))", ["excitation_scale"])
    lib("li04", "ModelParams(excitation_scale=2.0)", ["excitation_scale", "branching"],
        note="explosive: branching ratio 1.0")
    lib("li05", "p = ModelParams(excitation_scale=np.float32(1.5))\n"
        "expect(abs(p.excitation_scale - 1.5) < 1e-6, 'value kept')",
        [], valid=True, note="valid: a NumPy scalar")
    lib("li06", "ModelParams(excitation_scale='1.5')", ["excitation_scale"], note="a string")
    lib("li07", "ModelParams(excitation_scale=True)", ["excitation_scale"], note="a bool")
    lib("li08", "ModelParams(n_filters=2.5)", ["n_filters"])
    lib("li09", "ModelParams(n_filters=0)", ["n_filters"])
    lib("li10", "ModelParams(microstep=0.03)", ["microstep"],
        note="does not divide the decision interval")
    lib("li11", "ModelParams(excitaton_scale=1.5)", ["excitaton_scale"], note="typo")
    lib("li12", "p = ModelParams()\np.excitation_scale = 50.0", ["excitation_scale"],
        note="assignment after construction")
    lib("li13", "import dataclasses\ndataclasses.replace(ModelParams(), excitation_scale=2.0)",
        ["excitation_scale", "branching"])
    lib("li14", "ModelParams(human_cost_scale=1e300)", ["human_cost_scale"])
    lib("li15", "ModelParams(state_mark_low=0.5, state_mark_high=0.4)",
        ["state_mark_low", "state_mark_high"])
    lib("li16", "ModelParams(kernel_beta=1.0)", ["kernel_beta"],
        note="the kernel's integral diverges")
    lib("li17", "ModelParams(horizon=-8.0)", ["horizon"])
    lib("li18", "from oversight_rl.envs import EnvSpec\nEnvSpec(ModelParams(), dtype='float16')",
        ["dtype"])
    lib("li19", "from oversight_rl.envs import EnvSpec\nEnvSpec(ModelParams(), device='cuda')",
        ["device", "cuda"], note="no CUDA here")
    lib("li20", "from oversight_rl.envs import EnvSpec\nEnvSpec({'excitation_scale': 2.0})",
        ["excitation_scale", "branching", "params"], note="explosive params as a dict")
    lib("li21", "from oversight_rl.envs import make_env\nmake_env(ModelParams(), 4, 'split')",
        ["EnvSpec", "spec"], note="a ModelParams for the EnvSpec")
    lib("li22", "from oversight_rl.envs import EnvSpec, make_env\nmake_env(EnvSpec(), 0, 'split')",
        ["batch_size"])
    lib("li23", "from oversight_rl.envs import EnvSpec, make_env\n"
        "make_env(EnvSpec(), 4, 'nope')", ["initial_regime", "nope"])
    lib("li24", "from oversight_rl.envs import EnvSpec, make_env\n"
        "make_env(EnvSpec(), 4, 'split', seed=-1)", ["seed"])
    lib("li25", "from oversight_rl.envs import EnvSpec, make_env\n"
        "make_env(EnvSpec(), 4, 'split', seed=2**32 + 2024)", ["seed"],
        note="beyond 32 bits")
    lib("li26", "from oversight_rl.envs import EnvSpec, make_env\n"
        "make_env(EnvSpec(), 4, 'split', seed='abc')", ["seed"])
    lib("li27", "from oversight_rl.envs import EnvSpec\n"
        "from oversight_rl.envs import TurbulentOversightEnv\n"
        "TurbulentOversightEnv(ModelParams(horizon=1e6), batch_size=4)", ["horizon"],
        note="huge: the noise tables of a 1e6 horizon")
    lib("li28", ENV + "td['action'] = torch.full((3, 3), 0.5)\nenv.step(td)", ["action"],
        note="a (3, 3) action on a batch of 4")
    lib("li28b", ENV + "from tensordict import TensorDict\n"
        "env.step(TensorDict({'action': torch.full((3, 3), 0.5)}, batch_size=[3]))",
        ["action", "batch"], note="a batch-3 tensordict of actions into a batch-4 env")
    lib("li29", ENV + "td.set('action', torch.full((4, 2), 0.5))\nenv.step(td)", ["action"],
        note="a (4, 2) action")
    lib("li30", ENV + "a = torch.full((4, 3), 0.5); a[1, 2] = float('nan')\n"
        "td['action'] = a\nenv.step(td)", ["action"], note="a NaN action")
    lib("li31", ENV + "td['action'] = torch.tensor([0.5, 0.5, 100.0]).expand(4, 3)\n"
        "out = env.step(td)\nexpect(False, 'nu=100 accepted (box [0, 4])')", ["action", "nu",
                                                                          "switch"],
        note="an action outside the box")
    lib("li32", ENV + "env.base_env.set_state({'foo': 1})", ["state", "foo"])
    lib("li33", "from oversight_rl.envs import EnvSpec, make_env\n"
        "big = make_env(EnvSpec(), 8, 'split', seed=0); big.reset()\n"
        "env = make_env(EnvSpec(), 4, 'split', seed=0); env.reset()\n"
        "env.base_env.set_state(big.base_env.get_state())\n"
        "env.rand_step()", ["state", "batch", "8", "4"],
        note="a batch-8 state into a batch-4 env")
    lib("li34", "from oversight_rl.envs import TurbulentOversightEnv\n"
        "TurbulentOversightEnv(batch_size=2.5)", ["batch_size"])
    lib("li35", "from oversight_rl.envs import TurbulentOversightEnv\n"
        "TurbulentOversightEnv(batch_size=4, path_ids=torch.arange(3))", ["path_ids"])
    lib("li36", ENV + "env.set_seed(2**40)", ["seed"], note="beyond 32 bits")
    lib("li37", GYM + "e = gymnasium.make(ID, params={'excitation_scale': 1.5})\n"
        "expect(abs(e.unwrapped.params.excitation_scale - 1.5) < 1e-12, 'params applied')",
        [], valid=True, note="valid: params as a dict")
    lib("li38", GYM + "gymnasium.make(ID, params={'excitaton_scale': 1.5})", ["excitaton_scale"])
    lib("li39", GYM + "gymnasium.make(ID, params=ModelParams(excitation_scale=2.0))",
        ["excitation_scale", "branching"])
    lib("li40", GYM + "e = gymnasium.make(ID)\ne.reset(seed=2**70)", ["seed"])
    lib("li41", GYM + "e = gymnasium.make(ID)\ne.reset(seed=0)\ne.step(np.array([0.5, 0.5]))",
        ["action", "shape"])
    lib("li42", GYM + "e = gymnasium.make(ID)\ne.reset(seed=0)\n"
        "e.step(np.array([np.nan, 0.5, 0.1]))", ["action"])
    lib("li43", GYM + "gymnasium.make(ID, initial_regime=7)", ["initial_regime", "7"])
    lib("li44", GYM + "gymnasium.make_vec(ID, num_envs=0, vectorization_mode="
        "'vector_entry_point')", ["num_envs"])
    EVL = "from oversight_rl.evaluation import Evaluator\nfrom oversight_rl.envs import EnvSpec\n"
    lib("li45", EVL + "Evaluator(EnvSpec(), paths=1)", ["paths"])
    lib("li46", EVL + "Evaluator(EnvSpec(), paths=8, seed=2024 << 32)", ["seed"],
        note="2024 << 32 (shares the paths of seed 2024 if folded)")
    lib("li47", EVL + "Evaluator(EnvSpec(), paths=8, seed='abc')", ["seed"])
    lib("li48", EVL + "Evaluator(EnvSpec(), paths=8, starts=['nope'])", ["starts"])
    lib("li49", EVL + "Evaluator(EnvSpec(), paths=200_000_000)", ["paths"],
        note="huge (constructed only)")
    lib("li50", EVL + "from oversight_rl.evaluation.baselines import ConstantPolicy\n"
        "e = Evaluator(EnvSpec(), paths=8, progress=False)\n"
        "e.run(ConstantPolicy(switch_rate=9.0))\nexpect(False, 'nu=9 (box [0, 4]) ran')",
        ["switch_rate"], note="a constant policy outside the box")
    lib("li51", EVL + "e = Evaluator(EnvSpec(), paths=8, seed=-1)", ["seed"])
    CAL = "from oversight_rl.calibration import read_log\n"
    lib("li52", CAL + f"read_log({str(t / 'no_such.csv')!r})", ["no_such.csv"])
    lib("li53", CAL + f"read_log({str(fx / 'log_header.csv')!r})", ["header", "log_header"])
    lib("li54", CAL + f"read_log({str(fx / 'log_unsorted.csv')!r})", ["row", "time"])
    lib("li55", CAL + f"read_log({str(fx / 'log_truncated.csv')!r})", ["end", "log_truncated"])
    lib("li56", CAL + f"read_log({str(fx / 'log_mark.csv')!r})", ["mark"],
        note="mark 'abc'")
    lib("li57", CAL + "from oversight_rl.calibration import calibrate\n"
        "from oversight_rl.calibration.fit import CalibrationConfig\n"
        "CalibrationConfig(level=1.5)", ["level"])
    return cases


# ------------------------------------------------------------------------------------ checks
def _sha(folder: Path) -> dict[str, str]:
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            out[str(p.relative_to(folder))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def check_summary(case, r, ctx):
    run = Path(next(a.split("=", 1)[1] for a in case.argv if a.startswith("hydra.run.dir=")))
    try:
        s = json.loads((run / "summary.json").read_text())
    except (OSError, ValueError) as err:
        return "silent", f"no readable summary.json ({err})"
    text = json.dumps(s)
    if "NaN" in text or "Infinity" in text:
        return "silent", "a non-finite statistic in summary.json"
    return None


def check_file(path: Path):
    def check(case, r, ctx):
        return None if path.is_file() else ("silent", f"{path.name} not written")
    return check


def check_not_created(path: Path):
    def check(case, r, ctx):
        if path.exists():
            r["note_extra"] = f"{path.name} was created"
    return check


def check_compare_rows(out: Path, rows: int):
    def check(case, r, ctx):
        try:
            text = (out / "table.md").read_text()
        except OSError:
            return ("silent", "no table.md") if r["rc"] == 0 else None
        section = text.split("## Objective", 1)[-1].split("##", 1)[0]
        body = [line for line in section.splitlines()
                if line.startswith("|") and not set(line) <= set("|-: ")]
        found = len(body) - 1  # the header row
        if found < rows:
            return "silent", f"table.md has {found} method row(s) for {rows} runs"
        return None
    return check


def check_bench_late(case, r, ctx):
    if "benchmark wall time" in r["text"] and r["rc"] != 0:
        r["note_extra"] = "the benchmark ran before the --json path was found unwritable"


def _run_folders(root: Path) -> list[Path]:
    return sorted({p.parent for p in root.rglob("run_info.json")}
                  | {p.parent.parent for p in root.rglob(".hydra/config.yaml")})


def check_pair_trainings(case, r, ctx):
    root = Path(r["cwd"]) / "outputs" / "train"
    folders = _run_folders(root) if root.is_dir() else []
    ok_runs = sum(rc == 0 for rc in r["rcs"])
    notes = [f"folders: {[str(f.relative_to(root)) for f in folders]}"]
    mixed = False
    if ok_runs == 2 and len(folders) < 2:
        mixed = True
    for f in folders:
        try:
            info = json.loads((f / "run_info.json").read_text())
            cfg = (f / ".hydra" / "config.yaml").read_text()
            seed_cfg = re.search(r"^seed: (\d+)", cfg, re.MULTILINE).group(1)
            seed_info = str(info.get("seed"))
            if seed_info != seed_cfg:
                mixed = True
                notes.append(f"{f.name}: run_info seed {seed_info}, config seed {seed_cfg}")
            ev = f / "eval.csv"
            if ev.is_file():
                lines = ev.read_text().splitlines()[1:]
                if len(lines) != len(set(lines)):
                    mixed = True
                    notes.append(f"{f.name}: eval.csv repeats a row")
        except (OSError, ValueError, AttributeError) as err:
            notes.append(f"{f.name}: {type(err).__name__}")
    if mixed:
        return "lost_or_mixed", "; ".join(notes)
    r["note_extra"] = "; ".join(notes)
    return None


def check_pair_one_folder(case, r, ctx):
    """Two runs told to use one folder: refused (one of them) or kept apart, never mixed."""
    run = Path(case.argv[-1].split("=", 1)[1])
    if all(rc == 0 for rc in r["rcs"]):
        return "lost_or_mixed", f"both exited 0 into {run.name}"
    return None


def check_pair_multiruns(case, r, ctx):
    root = Path(r["cwd"]) / "outputs" / "multirun" / "evaluate"
    sweeps = sorted(p for p in root.iterdir() if p.is_dir()) if root.is_dir() else []
    jobs = {s.name: len(list(s.rglob("summary.json"))) for s in sweeps}
    if all(rc == 0 for rc in r["rcs"]) and (len(sweeps) < 2 or any(n != 2 for n in jobs.values())):
        return "lost_or_mixed", f"sweep folders and their summaries: {jobs}"
    r["note_extra"] = f"sweep folders and their summaries: {jobs}"
    return None


def check_sigterm(case, r, ctx):
    run = Path(next(a.split("=", 1)[1] for a in case.argv if a.startswith("hydra.run.dir=")))
    if not r.get("signalled"):
        return "lost_or_mixed", "the run ended before it could be sent SIGTERM"
    status = None
    try:
        status = json.loads((run / "run_info.json").read_text()).get("status")
    except (OSError, ValueError):
        pass
    last = (run / "checkpoints" / "last.pt").is_file()
    note = f"exit {r['rc']}, run_info status {status!r}, last.pt {'present' if last else 'absent'}"
    r["note_extra"] = note
    if status != "terminated" or not last:
        return "lost_or_mixed", note
    return None


# ----------------------------------------------------------------------------------- fixtures
LOG_GOOD = """stream,record,time,type,mark,regime,effort
p1,supervision,0,,,human,0.5
p1,incident,0.7,S,0.2,,
p1,supervision,2,,,ai,
p1,incident,3.1,A,,,
p1,incident,3.4,S,0.3,,
p1,incident,5.0,A,0.5,,
p1,end,8,,,,
p2,supervision,0,,,ai,
p2,incident,1.2,S,0.25,,
p2,incident,1.3,A,0.6,,
p2,incident,4.4,S,0.15,,
p2,end,8,,,,
"""


def make_files(t: Path) -> None:
    fx = t / "fx"
    for sub in ("empty_dir", "copies", "runs"):
        (fx / sub if sub == "empty_dir" else t / sub).mkdir(parents=True, exist_ok=True)
    (fx / "a_file").write_text("not a folder\n")
    (fx / "empty.pt").write_bytes(b"")
    (fx / "empty.csv").write_text("")
    (fx / "log_good.csv").write_text(LOG_GOOD)
    (fx / "log_header.csv").write_text(LOG_GOOD.replace("stream,record", "stream,rec", 1))
    (fx / "log_unsorted.csv").write_text(LOG_GOOD.replace("p1,incident,3.4", "p1,incident,1.4"))
    (fx / "log_effort.csv").write_text(LOG_GOOD.replace("human,0.5", "human,1.5"))
    (fx / "log_mark.csv").write_text(LOG_GOOD.replace("3.1,A,,", "3.1,A,abc,"))
    cut = LOG_GOOD.rstrip("\n")
    (fx / "log_truncated.csv").write_text(cut[: cut.rfind("\n") + 8])


def derive_fixtures(t: Path) -> None:
    """Files made from the runs of ``make_fixtures`` (copies, truncations)."""
    fx = t / "fx"
    ev = fx / "eval8"
    if ev.is_dir():
        for name in ("eval8_again", "truncated_run", "nan_run"):
            shutil.copytree(ev, fx / name, dirs_exist_ok=True)
        s = (ev / "summary.json").read_text()
        (fx / "truncated_run" / "summary.json").write_text(s[: len(s) // 2])
        data = json.loads(s)

        def nanify(node):
            if isinstance(node, dict):
                return {k: (float("nan") if k in ("mean", "ci_low", "ci_high") else nanify(v))
                        for k, v in node.items()}
            return node
        (fx / "nan_run" / "summary.json").write_text(json.dumps(nanify(data)))
    best = fx / "train" / "checkpoints" / "best.pt"
    if best.is_file():
        b = best.read_bytes()
        (fx / "truncated.pt").write_bytes(b[: len(b) // 2])
    import pickle
    (fx / "foreign.pt").write_bytes(pickle.dumps({"weights": [0.0, 0.0, 0.0]}))
    if (fx / "train").is_dir():
        shutil.copytree(fx / "train", fx / "train_again", dirs_exist_ok=True)
        shutil.copytree(fx / "train", fx / "multi" / "0_seed=0", dirs_exist_ok=True)
        shutil.copytree(fx / "train", fx / "multi_truncated" / "0_seed=0", dirs_exist_ok=True)
        p = fx / "multi_truncated" / "0_seed=0" / "summary.json"
        if p.is_file():
            p.write_text(p.read_text()[:200])


def fixture_cases(t: Path) -> list[Case]:
    fx = t / "fx"
    return [
        Case("fx_eval8", "cli", [],
             argv=["evaluate", "policy=pure_ai", f"hydra.run.dir={fx / 'eval8'}"]),
        Case("fx_const8", "cli", [],
             argv=["evaluate", "policy=constant", f"hydra.run.dir={fx / 'const8'}"]),
        Case("fx_eval16", "cli", [],
             argv=["evaluate", "policy=pure_ai", f"hydra.run.dir={fx / 'eval16'}",
                   "eval.paths=16"]),  # the suffix goes first
        Case("fx_train", "cli", [], argv=["train", f"hydra.run.dir={fx / 'train'}"], timeout=900),
    ]


# ------------------------------------------------------------------------------------ running
class Runner:
    def __init__(self, t: Path, timeout: float, use_subprocess: bool):
        self.t, self.timeout, self.use_subprocess = t, timeout, use_subprocess

    # -- a child
    def _fork(self, target, out_file: Path, cwd: Path) -> int:
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the child
            code = 1
            try:
                os.setpgrp()
                import resource
                resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))
                fd = os.open(out_file, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
                os.dup2(fd, 1)
                os.dup2(fd, 2)
                null = os.open(os.devnull, os.O_RDONLY)
                os.dup2(null, 0)
                os.chdir(cwd)
                signal.signal(signal.SIGTERM, signal.SIG_DFL)
                signal.signal(signal.SIGINT, signal.default_int_handler)
                code = target()
            except BaseException:  # noqa: BLE001 - the child must exit
                traceback.print_exc()
                code = 1
            finally:
                try:
                    sys.stdout.flush()
                    sys.stderr.flush()
                except BaseException:  # noqa: BLE001, S110 - the case's own outcome is already recorded
                    pass
                os._exit(code if isinstance(code, int) else 1)
        return pid

    def _wait(self, pids: list[int], timeout: float, on_poll=None) -> tuple[list, bool]:
        deadline = time.monotonic() + timeout
        rcs: dict[int, int] = {}
        while len(rcs) < len(pids):
            for pid in pids:
                if pid in rcs:
                    continue
                done, status = os.waitpid(pid, os.WNOHANG)
                if done:
                    rcs[pid] = os.waitstatus_to_exitcode(status)
            if on_poll is not None:
                on_poll()
            if len(rcs) < len(pids):
                if time.monotonic() > deadline:
                    for pid in pids:
                        if pid not in rcs:
                            try:
                                os.killpg(pid, signal.SIGKILL)
                            except ProcessLookupError:
                                pass
                            _, status = os.waitpid(pid, 0)
                            rcs[pid] = None
                    return [rcs[p] for p in pids], True
                time.sleep(0.2)
        return [rcs[p] for p in pids], False

    @staticmethod
    def _cli_target(argv: list[str]):
        command, args = argv[0], argv[1:]

        def target():
            import importlib.util
            import runpy
            if command.endswith(".py"):  # a script of the checkout (python <script> <args>)
                script = Path(os.environ["PYTHONPATH"]) / command
                sys.argv = [str(script), *args]
                run = functools.partial(runpy.run_path, str(script), run_name="__main__")
            else:
                module = f"oversight_rl.{command}"
                if importlib.util.find_spec(module) is None:
                    print(f"{sys.executable}: No module named {module}", file=sys.stderr)
                    return 1
                spec = importlib.util.find_spec(module)
                sys.argv = [spec.origin, *args]
                run = functools.partial(runpy.run_module, module, run_name="__main__",
                                        alter_sys=True)
            try:
                run()
                code = 0
            except SystemExit as err:
                if err.code is None:
                    code = 0
                elif isinstance(err.code, int):
                    code = err.code
                else:
                    print(err.code, file=sys.stderr)
                    code = 1
            except KeyboardInterrupt:
                traceback.print_exc()
                code = 130
            except BaseException:  # noqa: BLE001 - as Python prints an uncaught exception
                traceback.print_exc()
                code = 1
            try:
                import atexit
                import logging
                atexit._run_exitfuncs()
                logging.shutdown()
            except BaseException:  # noqa: BLE001, S110 - the case's own outcome is already recorded
                pass
            return code
        return target

    def _spawn_subprocess(self, argv, out_file: Path, cwd: Path):
        f = open(out_file, "wb")  # noqa: SIM115 - the forked case writes it until exit
        boot = self.t / "boot"
        if not (boot / "probe_boot.py").exists():
            boot.mkdir(exist_ok=True)
            shutil.copy(HERE, boot / "probe_boot.py")
        root = os.environ["PYTHONPATH"]
        return subprocess.Popen([sys.executable, "-c", BOOT.format(boot=str(boot), root=root),
                                 f"oversight_rl.{argv[0]}", *argv[1:]],
                                stdout=f, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                cwd=cwd, start_new_session=True,
                                preexec_fn=_limit_memory)  # noqa: PLW1509 - no threads yet

    def run_cli(self, case: Case) -> dict:
        cwd = self.t / "work" / (case.cwd or "")
        cwd.mkdir(parents=True, exist_ok=True)
        argvs = [self._with_suffix(case, case.argv)]
        if case.pair:
            argvs.append(self._with_suffix(case, case.pair))
        outs = [self.t / "logs" / f"{case.id}{'' if i == 0 else '_b'}.txt"
                for i in range(len(argvs))]
        timeout = case.timeout or self.timeout
        started = time.monotonic()
        signalled = {"done": False}
        if self.use_subprocess:
            procs = [self._spawn_subprocess(a, o, cwd) for a, o in zip(argvs, outs)]
            pids = [p.pid for p in procs]
        else:
            pids = [self._fork(self._cli_target(a), o, cwd) for a, o in zip(argvs, outs)]

        def poll():
            if "first_output_s" not in signalled and outs[0].exists() and outs[0].stat().st_size:
                signalled["first_output_s"] = time.monotonic() - started
            if case.sigterm and not signalled["done"]:
                run = Path(next(a.split("=", 1)[1] for a in case.argv
                                if a.startswith("hydra.run.dir=")))
                if (run / "checkpoints" / "last.pt").exists():  # it has trained a while
                    time.sleep(2)
                    try:
                        os.kill(pids[0], signal.SIGTERM)
                        signalled["done"] = True
                    except ProcessLookupError:
                        pass
        if self.use_subprocess:
            rcs, timed_out = self._wait_procs(procs, timeout, poll)
        else:
            rcs, timed_out = self._wait(pids, timeout, poll)
        texts = [o.read_text(errors="replace") if o.exists() else "" for o in outs]
        return {"rc": rcs[0], "rcs": rcs, "timeout": timed_out, "text": texts[0],
                "texts": texts, "wall": time.monotonic() - started, "cwd": str(cwd),
                "signalled": signalled["done"], "first_output_s": signalled.get("first_output_s")}

    def run_shell(self, case: Case) -> dict:
        """A ``sh -c`` line in the checkout (its PYTHONPATH), output and errors in one file."""
        out = self.t / "logs" / f"{case.id}.txt"
        started = time.monotonic()
        with open(out, "wb") as f:
            proc = subprocess.Popen(["sh", "-c", case.shell], stdout=f, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, cwd=os.environ["PYTHONPATH"],
                                    start_new_session=True, preexec_fn=_limit_memory)  # noqa: PLW1509 - no threads
            first: dict[str, float] = {}

            def poll():
                if not first and out.stat().st_size:
                    first["s"] = time.monotonic() - started
            (rc,), timed_out = self._wait_procs([proc], case.timeout or self.timeout, poll)
        text = out.read_text(errors="replace")
        return {"rc": rc, "rcs": [rc], "timeout": timed_out, "text": text, "texts": [text],
                "wall": time.monotonic() - started, "cwd": os.environ["PYTHONPATH"],
                "first_output_s": first.get("s")}

    def _wait_procs(self, procs, timeout, poll):
        deadline = time.monotonic() + timeout
        while any(p.poll() is None for p in procs):
            poll()
            if time.monotonic() > deadline:
                for p in procs:
                    if p.poll() is None:
                        os.killpg(p.pid, signal.SIGKILL)
                        p.wait()
                return [None if p.returncode == -9 else p.returncode for p in procs], True
            time.sleep(0.2)
        return [p.returncode for p in procs], False

    @staticmethod
    def _with_suffix(case: Case, argv: list[str]) -> list[str]:
        if not case.suffix:
            return list(argv)
        flags = [a for a in argv[1:] if a == "--multirun"]  # first (Hydra's parser)
        rest = [a for a in argv[1:] if a != "--multirun"]
        return [argv[0], *flags, *SUFFIX.get(argv[0], []), *rest]  # the case's own values win

    def run_lib(self, case: Case) -> dict:
        out = self.t / "logs" / f"{case.id}.txt"
        res = self.t / "logs" / f"{case.id}.json"
        t = self.t

        def target():
            import dataclasses

            import numpy as np
            import torch

            from oversight_rl.physics import ModelParams
            wrong: list[str] = []

            def expect(cond, what):
                if not cond:
                    wrong.append(what)
            ns = {"np": np, "torch": torch, "ModelParams": ModelParams, "T": t,
                  "expect": expect, "dataclasses": dataclasses}
            result = {"exc_type": None, "exc_mro": [], "exc_msg": "", "wrong": wrong}
            try:
                exec(compile(case.code, f"<{case.id}>", "exec"), ns)  # noqa: S102 - the case
            except BaseException as err:  # noqa: BLE001 - what a library user would meet
                result.update(exc_type=type(err).__name__,
                              exc_mro=[c.__name__ for c in type(err).__mro__],
                              exc_msg=str(err))
                traceback.print_exc()
            res.write_text(json.dumps(result))
            return 0
        started = time.monotonic()
        pid = self._fork(target, out, self.t / "work")
        (rc,), timed_out = self._wait([pid], case.timeout or self.timeout)
        data = {}
        if res.exists():
            data = json.loads(res.read_text())
        return {"rc": rc, "timeout": timed_out, "text": out.read_text(errors="replace")
                if out.exists() else "", "wall": time.monotonic() - started, **data}


def _limit_memory():
    import resource
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


# ------------------------------------------------------------------------------ classification
def _mentions(line: str, names: list[str]) -> bool:
    low = line.lower()
    return any(n.lower() in low for n in names)


def message_cli(text: str, rc=None) -> str:
    """The first line of what the user is told: the error line; else (exit 0) the last line;
    else the exception line of the (last) traceback; else, of the lines that are neither log
    lines, Hydra's HYDRA_FULL_ERROR hint nor Python warnings, the first that reports a problem
    (error, FAILED, INVALID, must, invalid, not found, Could not), else the first."""
    if rc is not None and rc < 0:
        return f"(no message: killed by signal {-rc})"
    lines = [l.rstrip() for l in text.splitlines() if l.strip()]
    errors = [l for l in lines if ERROR_LINE.match(l)]
    if errors:
        return errors[0]
    if rc == 0 and lines and TRACEBACK not in text:  # accepted: what it said last
        return LOG_LINE.sub("", lines[-1]).strip()
    if TRACEBACK in text:
        tail = text[text.rindex(TRACEBACK):].splitlines()[1:]
        for l in tail:
            if l.strip() and not l.startswith((" ", "\t")):
                return l.rstrip()
    plain = [l for l in lines if not (LOG_LINE.match(l) or l.startswith("[20")
                                      or "HYDRA_FULL_ERROR" in l or "Warning:" in l
                                      or l.lstrip().startswith("warnings.warn"))]
    for l in plain:  # a line that reports a problem, if one does
        if re.search(r"error|Error|FAILED|INVALID|must|invalid|not found|Could not", l):
            return l.strip()
    if plain:
        return plain[0].strip()
    return lines[-1] if lines else ""


def classify_cli(case: Case, r: dict, verdict) -> tuple[str, str]:
    if r["timeout"]:
        return "hang", f"killed after {case.timeout or 'the limit'} s"
    if verdict and verdict[0] == "lost_or_mixed":
        return verdict
    texts = r.get("texts", [r["text"]])
    rcs = r.get("rcs", [r["rc"]])
    if any(TRACEBACK in tx for tx in texts):
        return "traceback", ""
    if any(rc is not None and rc < 0 for rc in rcs):
        return "traceback", f"died of signal {-min(rc for rc in rcs if rc is not None)}"
    if verdict and verdict[0] == "silent":
        return verdict
    if any(BROKEN_PIPE.search(tx) for tx in texts):
        return "unclear", "a broken-pipe error line"
    if any(glued_error(tx) for tx in texts):
        return "unclear", "the error line is written on a progress bar's line"
    if verdict and verdict[0] == "unclear":
        return verdict
    # the output that speaks: of a pair, the refused one
    text = r["text"]
    rc = r["rc"]
    if case.pair and rc == 0 and rcs[1] != 0:
        text, rc = texts[1], rcs[1]
    if rc == 0:
        return ("ok", "") if case.valid else ("silent", "exit 0")
    lines = [l for l in text.splitlines() if l.strip()]
    errors = [l for l in lines if ERROR_LINE.match(l)]
    others = [l for l in lines if not ERROR_LINE.match(l) and not LOG_LINE.match(l)]
    multi = any(h in l for l in others for h in HYDRA_MULTILINE)  # Hydra's own error text
    if case.sigterm and verdict is None:
        return "ok", ""  # terminated as asked, its status and checkpoint written
    if case.valid and not case.pair:
        return "unclear", "a valid input refused"
    if len(errors) == 1 and not multi and (not case.names or _mentions(errors[0], case.names)):
        return "clear", ""
    why = ("no error: line" if not errors else f"{len(errors)} error: lines" if len(errors) > 1
           else "Hydra's multi-line text" if multi else "does not name the setting")
    return "unclear", why


def classify_lib(case: Case, r: dict) -> tuple[str, str]:
    if r["timeout"]:
        return "hang", ""
    if r.get("rc") not in (0,) or "exc_type" not in r:
        return "traceback", f"the child died (exit {r.get('rc')})"
    if r["exc_type"] is None:
        if r["wrong"]:
            return "silent", "; ".join(r["wrong"])
        return ("ok", "") if case.valid else ("silent", "no exception")
    mro = r["exc_mro"]
    accepted = ("ValueError" in mro or "TypeError" in mro or "FrozenInstanceError" in mro
                or "FileNotFoundError" in mro)
    if not accepted:
        return "traceback", ""
    msg = r["exc_msg"].strip()
    if case.valid:
        return "unclear", "a valid input refused"
    if "\n" not in msg and msg and _mentions(msg, case.names):
        return "clear", ""
    return "unclear", "multi-line message" if "\n" in msg else "does not name the setting"


def message_lib(r: dict) -> str:
    if r.get("exc_type"):
        first = r["exc_msg"].strip().splitlines()[0] if r["exc_msg"].strip() else ""
        return f"{r['exc_type']}: {first}"
    if r.get("wrong"):
        return "no exception; " + "; ".join(r["wrong"])
    if "exc_type" in r:
        return "no exception"
    return (r.get("text", "").strip().splitlines() or [""])[-1]


# ---------------------------------------------------------------------------------- the worker
def isolate(root: Path) -> None:
    """Only ``root``'s code: drop an editable install's finder that maps ``oversight_rl`` to
    another checkout (setuptools' ``__editable__`` finder would otherwise supply the modules
    that ``root`` lacks from that checkout: the commands and packages a commit did not have)."""
    for finder in list(sys.meta_path):
        module = sys.modules.get(getattr(finder, "__module__", "") or "")
        mapping = getattr(module, "MAPPING", None)
        if (isinstance(mapping, dict) and "oversight_rl" in mapping
                and Path(mapping["oversight_rl"]).resolve() != root / "oversight_rl"):
            sys.meta_path.remove(finder)
    if not (root / "oversight_rl" / "conf").exists() and "oversight_rl" not in {
            k for f in sys.meta_path
            for k in (getattr(sys.modules.get(getattr(f, "__module__", "") or ""), "MAPPING",
                              None) or {})}:
        raise SystemExit(f"{root}/oversight_rl/conf is missing: ln -s ../conf "
                         f"{root}/oversight_rl/conf")


BOOT = """import sys, runpy, pathlib, importlib.util
sys.path.insert(0, {boot!r}); import probe_boot; sys.path.pop(0)
probe_boot.isolate(pathlib.Path({root!r}))
m = sys.argv[1]
if importlib.util.find_spec(m) is None:
    sys.exit(f"{{sys.executable}}: No module named {{m}}")
sys.argv = [m] + sys.argv[2:]
runpy.run_module(m, run_name="__main__", alter_sys=True)
"""  # --subprocess: python -c BOOT <module> <args>, as python -m but with only root's code


def preload() -> None:
    import oversight_rl  # noqa: F401  (first: sets OMP_WAIT_POLICY before torch)
    for name in ("torch", "numpy", "omegaconf", "hydra", "hydra.core.config_store",
                 "tensordict", "torchrl", "torchrl.envs", "gymnasium", "matplotlib",
                 "matplotlib.pyplot", "oversight_rl.app.store", "oversight_rl.runs.cli",
                 "oversight_rl.physics", "oversight_rl.envs", "oversight_rl.analysis",
                 "oversight_rl.training", "oversight_rl.dgm", "oversight_rl.algorithms",
                 "oversight_rl.runs", "oversight_rl.calibration", "oversight_rl.evaluation",
                 "oversight_rl.common"):
        try:
            __import__(name)
        except Exception:  # noqa: BLE001, S110 - absent in this version
            pass


DERIVED = {"eval8": ["eval8_again", "truncated_run", "nan_run"],
           "train": ["train_again", "multi", "multi_truncated", "truncated.pt"]}
CASE_SETS = ("issue22", "issue32")


def case_set(name: str):
    """The module of a case list: ``make_files``, ``fixture_cases``, ``derive_fixtures``,
    ``build_cases`` and ``DERIVED`` (the fixture files made from each fixture run)."""
    if name == "issue22":
        return sys.modules[__name__]
    sys.modules.setdefault("probe", sys.modules[__name__])  # issue32 imports this module
    sys.path.insert(0, str(HERE.parent))
    import issue32
    return issue32


def needed_fixtures(fixtures: list[Case], cases: list[Case], derived: dict) -> list[Case]:
    """The fixture runs that ``cases`` use (a path ending in the fixture's name or a file
    derived from it)."""
    text = "\n".join(" ".join([*c.argv, *(c.pair or []), *c.snapshot, c.code, c.shell])
                     for c in cases)
    return [fc for fc in fixtures
            if any(re.search(rf"/{re.escape(n)}(?![\w.])", text)
                   for n in (fc.id[3:], *derived.get(fc.id[3:], [])))]


def worker(args) -> None:
    root = Path(args.root).resolve()
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if args.tmp:  # reuse a kept temp folder: its fixtures are not made again
        t = Path(args.tmp).resolve()
        for scratch in ("runs", "runs32", "work", "copies"):  # the cases' own folders
            shutil.rmtree(t / scratch, ignore_errors=True)
    else:
        t = Path(tempfile.mkdtemp(prefix="input_probe_"))
    (t / "logs").mkdir(exist_ok=True)
    (t / "work").mkdir(exist_ok=True)
    os.environ.pop("HYDRA_FULL_ERROR", None)
    os.environ["PYTHONPATH"] = str(root)
    isolate(root)
    preload()
    import oversight_rl
    assert Path(oversight_rl.__file__).resolve().is_relative_to(root), oversight_rl.__file__
    foreign = [name for name, mod in list(sys.modules.items())
               if name.startswith("oversight_rl") and getattr(mod, "__file__", None)
               and not Path(mod.__file__).resolve().is_relative_to(root)]
    assert not foreign, f"modules from another checkout: {foreign}"
    commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                            check=False, text=True).stdout.strip()
    print(f"probing {root} (commit {commit}); temp {t}", flush=True)
    runner = Runner(t, args.timeout, args.subprocess)
    sets = [case_set(name) for name in (CASE_SETS if args.cases == "all" else [args.cases])]
    for cs in sets:
        cs.make_files(t)
    cases = [c for cs in sets for c in cs.build_cases(t)]
    ids = [c.id for c in cases]
    assert len(ids) == len(set(ids)), "duplicate case ids"
    if args.only:
        wanted = set(args.only.split(","))
        assert wanted <= set(ids), f"no such case: {sorted(wanted - set(ids))}"
        cases = [c for c in cases if c.id in wanted]
    if args.subprocess:
        cases = [c for c in cases if c.kind == "cli"]
    derived = {k: v for cs in sets for k, v in cs.DERIVED.items()}
    for fc in needed_fixtures([f for cs in sets for f in cs.fixture_cases(t)], cases, derived):
        if fc.kind == "shell":  # a file written by a command line (fc.input)
            if not Path(fc.input).is_file():
                r = runner.run_shell(fc)
                print(f"fixture {fc.id}: exit {r['rc']} ({r['wall']:.0f} s)", flush=True)
            continue
        folder = next(a.split("=", 1)[1] for a in fc.argv if a.startswith("hydra.run.dir="))
        if (Path(folder) / "summary.json").is_file():
            continue
        r = runner.run_cli(fc)
        print(f"fixture {fc.id}: exit {r['rc']} ({r['wall']:.0f} s)", flush=True)
    for cs in sets:
        cs.derive_fixtures(t)
    rows = []
    for case in cases:
        for folder in case.snapshot:  # a fresh copy of the fixture run it must leave alone
            dst = Path(folder)
            src = next((d / dst.name for d in (t / "fx", t / "fx32") if (d / dst.name).is_dir()),
                       None)
            if src is not None:
                shutil.copytree(src, dst, dirs_exist_ok=True)
        before = {f: _sha(Path(f)) for f in case.snapshot}
        run = {"cli": runner.run_cli, "lib": runner.run_lib, "shell": runner.run_shell}
        r = run[case.kind](case)
        verdict = None
        for f, files in before.items():
            now = _sha(Path(f)) if Path(f).is_dir() else {}
            changed = [k for k, v in files.items() if now.get(k) != v]
            if changed:
                verdict = ("lost_or_mixed", (f"{len(changed)} file(s) of the existing run "
                                             f"changed or removed: {', '.join(changed[:4])}"))
        if verdict is None and case.check is not None and not r["timeout"]:
            try:
                verdict = case.check(case, r, t)
            except Exception as err:  # noqa: BLE001
                verdict = None
                r["note_extra"] = f"check failed: {type(err).__name__}: {err}"
        if case.kind in ("cli", "shell"):
            cls, why = classify_cli(case, r, verdict)
            if verdict and cls == verdict[0]:
                why = verdict[1]
            which = -1 if (case.pair and r["rc"] == 0) else 0
            message = message_cli(r["texts"][which] if case.pair else r["text"],
                                  r["rcs"][which] if case.pair else r["rc"])
            if verdict and verdict[0] == cls and not message:
                message = verdict[1]
            rc = r["rc"] if not case.pair else "/".join(str(x) for x in r["rcs"])
        else:
            cls, why = classify_lib(case, r)
            message = message_lib(r)
            rc = "" if r.get("exc_type") is None else "raised"
        if ("No module named oversight_rl." in r.get("text", "")
                or "No module named 'oversight_rl." in r.get("text", "")):
            why = (why + "; " if why else "") + "absent in this version"
        extra = r.get("note_extra", "")
        note = "; ".join(x for x in (case.note, why, extra if extra != why else "") if x)
        rows.append({"id": case.id, "kind": case.kind,
                     "command": {"cli": (case.argv or [""])[0], "shell": "shell"}.get(
                         case.kind, "library"),
                     "input": case.shown(), "exit": rc, "message": message[:400],
                     "class": cls, "note": note, "wall_s": f"{r['wall']:.1f}"})
        print(f"{case.id:5s} {cls:13s} {rc!s:6s} {message[:110]}", flush=True)
        write_outputs(out, rows, commit, root, t)
    write_outputs(out, rows, commit, root, t)
    if not args.keep and not args.tmp:
        shutil.rmtree(t, ignore_errors=True)
    else:
        print(f"kept {t}")


def write_outputs(out: Path, rows: list[dict], commit: str, root: Path, t: Path) -> None:
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["id"])
        w.writeheader()
        for row in rows:  # the temp folder written $T
            w.writerow({k: v.replace(str(t), "$T") if isinstance(v, str) else v
                        for k, v in row.items()})
    counts = {k: {c: 0 for c in CLASSES} for k in ("cli", "lib", "all")}
    for row in rows:
        counts["lib" if row["kind"] == "lib" else "cli"][row["class"]] += 1
        counts["all"][row["class"]] += 1
    lines = [f"# Input probe of {root} (commit {commit})", "",
             "| class | command line | library | all |", "|---|---:|---:|---:|"]
    for c in CLASSES:
        lines.append(f"| {c} | {counts['cli'][c]} | {counts['lib'][c]} | {counts['all'][c]} |")
    lines.append(f"| **cases** | {sum(counts['cli'].values())} | "
                 f"{sum(counts['lib'].values())} | {len(rows)} |")
    (out / "counts.md").write_text("\n".join(lines) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", required=True, help="the checkout to probe")
    parser.add_argument("--out", required=True, help="folder for results.csv and counts.md")
    parser.add_argument("--timeout", type=float, default=120.0, help="seconds per case")
    parser.add_argument("--only", default=None, help="comma-separated case ids")
    parser.add_argument("--cases", default="issue22", choices=[*CASE_SETS, "all"],
                        help="the case list (default issue22)")
    parser.add_argument("--subprocess", action="store_true",
                        help="command-line cases as real python -m processes (slow)")
    parser.add_argument("--keep", action="store_true", help="keep the temp folder")
    parser.add_argument("--tmp", default=None, help="reuse this (kept) temp folder")
    args = parser.parse_args()
    root = Path(args.root).resolve()
    if os.environ.get("INPUT_PROBE_WORKER") != str(root):
        env = dict(os.environ, PYTHONPATH=str(root), INPUT_PROBE_WORKER=str(root))
        env.pop("HYDRA_FULL_ERROR", None)
        raise SystemExit(subprocess.call([sys.executable, str(HERE), *sys.argv[1:]], env=env,
                                         cwd=root))
    worker(args)


if __name__ == "__main__":
    main()
