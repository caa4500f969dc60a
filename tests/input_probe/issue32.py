"""The input probe's cases of issue 32: the surfaces added since issue 22's probe.

    nice -n 10 python tests/input_probe/probe.py --root <checkout> --out <folder> --cases issue32

The calibration command and its incident logs (encodings, binary files, wrong columns, NaN,
negative or unsorted times, empty files), ``maps`` (its grid, oracle and shortfall table), the
SB3 adapter (the number of envs, seeds, actions), the CleanRL-style example (every flag, with
and without ``--smoke``), ``compare`` and ``study`` on odd folders (a calibration run, broken
``run_info.json`` / ``summary.json`` / ``benchmarks.json``), library calls with arguments of the
wrong type (a file name for a log, a name for an ``EnvSpec``, a policy class for an instance),
Hydra values with non-ASCII characters, ``--help | head -1`` on every command, an error raised
while an evaluation's progress bar is drawn, and what ``train`` prints in its first seconds.

The classification rule is ``probe.py``'s (its docstring), applied in the same order, with the
checks of this file:

* a valid case whose output is wrong but exits 0 is ``silent`` (a flag that the script
  overwrote, a table row that is missing);
* a valid case that prints ``nan`` where a table means "no data", or whose first output comes
  later than ``FIRST_OUTPUT_S`` seconds after the command started, is ``unclear`` (what a user
  sees does not say what happens);
* the calibration's own refusals (a ``calibration.microstep`` that does not divide the decision
  interval, NOT CONVERGED fits that still write the parameter file, logs that do not identify a
  parameter) are classified like any case; their note says ``calibration-internal``.

The fixture runs (in ``$T/fx32``): an evaluation (``eval8``), a calibration of a log simulated
by the model (``calib``) and an oracle solve (``solve``); every other fixture is a file written
by :func:`make_files`.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

from probe import Case, check_compare_rows

FIRST_OUTPUT_S = 5.0  # a command says what it does within this time of its start
PY = sys.executable
CLEANRL = "examples/cleanrl_ppo.py"
# the smallest CleanRL run (a bad value that is not refused runs to its end in seconds)
CR = ["--total-timesteps", "1024", "--num-envs", "16", "--num-steps", "32",
      "--minibatch-size", "256", "--eval-paths", "8", "--horizon", "0.5"]
EV = ["eval.paths=8", "threads=1", "eval.progress=false"]
MP = ["eval.paths=8", "threads=1", "eval.progress=false", "maps.loads=2", "maps.times=[1.0]"]
KB = ["threads=1", "calibration.profile=[]", "calibration.max_iterations=50"]
SUFFIX = {"evaluate": EV, "maps": MP, "calibrate": KB}
DERIVED = {"eval8": ["multi_eval", "cut_info", "list_info", "list_summary", "empty_summary",
                     "missing_keys", "number_summary", "bad_benchmarks", "list_benchmarks",
                     "dir_summary", "zero_summary", "binary_summary", "string_history",
                     "multi_list_info", "multi_list_summary"],
           "calib": ["multi_calib"],
           "model_log.csv": ["one_type.csv", "model_crlf.csv", "model_bom.csv"]}
NOTE_CAL = "calibration-internal (not fixed here)"


LOG = """stream,record,time,type,mark,regime,effort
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


def _sub(old: str, new: str) -> str:
    assert old in LOG, old
    return LOG.replace(old, new, 1)


LOG_FILES = {  # name: text (str) or bytes
    "bom.csv": "\ufeff" + LOG,
    "binary.csv": bytes(range(256)) * 8,
    "gzip.csv": b"\x1f\x8b\x08\x00" + bytes(range(200)),
    "utf16.csv": LOG.encode("utf-16"),
    "latin1.csv": _sub("p1,", "proj\xe9t,").replace("p1,", "proj\xe9t,").encode("latin-1"),
    "nul.csv": LOG.replace("p2,incident,1.2", "p2,incident,1\x002"),
    "no_effort.csv": "\n".join(",".join(line.split(",")[:6]) for line in LOG.splitlines()) + "\n",
    "extra_column.csv": "\n".join(line + ",x" for line in LOG.splitlines()) + "\n",
    "capital_header.csv": LOG.replace("stream,record,time", "Stream,Record,Time", 1),
    "duplicate_column.csv": LOG.replace("regime,effort", "regime,regime", 1),
    "semicolon.csv": LOG.replace(",", ";"),
    "tab.csv": LOG.replace(",", "\t"),
    "time_nan.csv": _sub("p1,incident,3.1", "p1,incident,nan"),
    "time_inf.csv": _sub("p2,end,8", "p2,end,inf"),
    "time_huge.csv": _sub("p2,end,8", "p2,end,1e400"),
    "time_hex.csv": _sub("p1,incident,0.7", "p1,incident,0x1"),
    "mark_nan.csv": _sub("3.4,S,0.3", "3.4,S,nan"),
    "effort_nan.csv": _sub("human,0.5", "human,nan"),
    "negative_time.csv": _sub("p1,incident,0.7", "p1,incident,-0.7"),
    "negative_end.csv": _sub("p2,end,8", "p2,end,-8"),
    "zero_end.csv": (_sub("p2,end,8", "p2,end,0")),
    "unsorted.csv": _sub("p1,incident,3.4", "p1,incident,1.4"),
    "empty.csv": "",
    "header_only.csv": LOG.splitlines()[0] + "\n",
    "blank.csv": "\n\n   \n",
    "lower_type.csv": _sub("0.7,S", "0.7,s"),
    "capital_regime.csv": _sub("human,0.5", "Human,0.5"),
    "record_typo.csv": _sub("p1,incident,0.7", "p1,incidents,0.7"),
    "split_stream.csv": LOG.replace("p2,end,8,,,,\n", "p2,end,8,,,,\np1,incident,7,S,,,\n"),
    "no_supervision.csv": _sub("p1,supervision,0,,,human,0.5\n", ""),
    "late_supervision.csv": _sub("p1,supervision,0,", "p1,supervision,1,"),
    "after_end.csv": _sub("p1,end,8,,,,\n", "p1,end,8,,,,\np1,incident,9,S,,,\n"),
    "short_row.csv": _sub("p1,incident,0.7,S,0.2,,", "p1,incident,0.7,S"),
    "ai_effort.csv": _sub("p2,supervision,0,,,ai,", "p2,supervision,0,,,ai,0.3"),
    "long_field.csv": _sub("p1,incident,0.7,S,0.2", "p1,incident,0.7,S,0.2" + "0" * 200_000),
    "crlf.csv": LOG.replace("\n", "\r\n"),
    "quoted.csv": LOG.replace("p1,", '"p1",'),
    "trailing_blank.csv": LOG + "\n\n",
}


# a log of the model itself (the fit converges on it), written by a process of its own (torch's
# threads started in the probe's worker would hang the cases it forks)
SIMULATE = """import sys
from oversight_rl.calibration import write_log
from oversight_rl.calibration.simulate import Schedule, simulate_log
from oversight_rl.physics import ModelParams
write_log(sys.argv[1], simulate_log(ModelParams(), Schedule(), streams=64, seed=3)[0])
"""


def make_files(t: Path) -> None:
    fx = t / "fx32"
    fx.mkdir(parents=True, exist_ok=True)
    for name, text in LOG_FILES.items():
        path = fx / name
        if isinstance(text, bytes):
            path.write_bytes(text)
        else:
            path.write_text(text, newline="")
    (fx / "folder.csv").mkdir(exist_ok=True)
    (fx / "a_file").write_text("not a folder\n")


def fixture_cases(t: Path) -> list[Case]:
    fx = t / "fx32"
    model = fx / "model_log.csv"
    return [
        Case("fx_model_log.csv", "shell", [], shell=f"{PY} -c '{SIMULATE}' {model}",
             input=str(model)),
        Case("fx_eval8", "cli", [], argv=["evaluate", "policy=pure_ai", *EV,
                                          f"hydra.run.dir={fx / 'eval8'}"], suffix=False),
        Case("fx_calib", "cli", [], argv=["calibrate", f"data={fx / 'model_log.csv'}", *KB,
                                          f"hydra.run.dir={fx / 'calib'}"], suffix=False,
             timeout=600),
        Case("fx_solve", "cli", [], argv=[
            "solve", "benchmark=oracle", "solve=smoke", "solve.updates=4", "solve.dev_interval=2",
            "solve.dev_paths=4", "solve.audit_points=16", "eval.paths=8", "solve.progress=false",
            "eval.progress=false", f"hydra.run.dir={fx / 'solve'}"], suffix=False, timeout=600),
    ]


def derive_fixtures(t: Path) -> None:
    """Broken copies of the evaluation run and multirun folders around the fixture runs."""
    fx = t / "fx32"
    ev = fx / "eval8"
    if ev.is_dir():
        def broken(name: str, file: str, text: str | bytes | None) -> None:
            dst = fx / name
            shutil.rmtree(dst, ignore_errors=True)  # a kept temp folder's copy (--tmp) too
            shutil.copytree(ev, dst)
            target = dst / file
            if text is None:  # a folder in the file's place
                target.unlink(missing_ok=True)
                target.mkdir(exist_ok=True)
            elif isinstance(text, bytes):
                target.write_bytes(text)
            else:
                target.write_text(text)
        summary = json.loads((ev / "summary.json").read_text())
        broken("cut_info", "run_info.json", (ev / "run_info.json").read_text()[:40])
        broken("list_info", "run_info.json", "[1, 2]")
        broken("list_summary", "summary.json", "[]")
        broken("empty_summary", "summary.json", "{}")
        broken("missing_keys", "summary.json", json.dumps({s: {} for s in summary}))
        broken("number_summary", "summary.json", json.dumps({s: 5 for s in summary}))
        broken("bad_benchmarks", "benchmarks.json", "{not json")
        broken("list_benchmarks", "benchmarks.json", "[]")
        broken("dir_summary", "summary.json", None)
        broken("zero_summary", "summary.json", "")
        broken("binary_summary", "summary.json", bytes(range(256)))
        info = json.loads((ev / "run_info.json").read_text())
        broken("string_history", "run_info.json",
               json.dumps({**info, "dev_history": "not a list"}))
        shutil.copytree(ev, fx / "multi_eval" / "0_seed=0", dirs_exist_ok=True)
        for name in ("list_info", "list_summary"):
            shutil.copytree(fx / name, fx / f"multi_{name}" / "0_seed=0", dirs_exist_ok=True)
    model = fx / "model_log.csv"
    if model.is_file():  # one incident type only: the A rows dropped
        lines = model.read_text().splitlines(keepends=True)
        (fx / "one_type.csv").write_text("".join(ln for ln in lines if ",A," not in ln))
        # the model's log as a spreadsheet exports it: CRLF line ends, a byte-order mark
        (fx / "model_crlf.csv").write_bytes("".join(lines).replace("\n", "\r\n").encode())
        (fx / "model_bom.csv").write_bytes(("\ufeff" + "".join(lines)).encode())
    if (fx / "calib").is_dir():
        shutil.copytree(fx / "calib", fx / "multi_calib" / "0_seed=0", dirs_exist_ok=True)


# ---------------------------------------------------------------------------------- checks
def check_text(wanted: str):
    """A valid case whose output must hold ``wanted`` (else the input was not applied)."""
    def check(case, r, ctx):
        if r["rc"] == 0 and wanted not in r["text"]:
            return "silent", f"exit 0 without {wanted!r} in the output"
        return None
    return check


def check_written(path: Path):
    """A valid case that exits 0 must have written ``path``."""
    def check(case, r, ctx):
        if r["rc"] == 0 and not path.is_file():
            return "silent", f"exit 0 without {path.name}"
        return None
    return check


def check_no_nan_table(path: Path):
    """A table without ``nan`` (an empty bin must say so, not print NaNs)."""
    def check(case, r, ctx):
        if r["rc"] != 0:
            return None
        try:
            text = path.read_text()
        except OSError:
            return "silent", f"{path.name} not written"
        if "nan" in text.lower():
            line = next(ln for ln in text.splitlines() if "nan" in ln.lower())
            return "unclear", f"{path.name} prints nan: {line.strip()[:120]}"
        return None
    return check


def check_first_output(case, r, ctx):
    first = r.get("first_output_s")
    if first is None or first > FIRST_OUTPUT_S:
        when = "nothing" if first is None else f"{first:.0f} s"
        return "unclear", f"first output after {when} (allowed: {FIRST_OUTPUT_S:g} s)"
    r["note_extra"] = f"first output after {first:.1f} s"
    return None


# ------------------------------------------------------------------------------------ cases
def build_cases(t: Path) -> list[Case]:
    fx = t / "fx32"
    runs = t / "runs32"
    ev, calib, solve = fx / "eval8", fx / "calib", fx / "solve"
    cases: list[Case] = []

    def cli(id_, argv, names, **kw):
        if argv[0] in SUFFIX and kw.get("suffix", True):
            flags = [a for a in argv[1:] if a == "--multirun"]
            argv = [argv[0], *flags, *SUFFIX[argv[0]], *[a for a in argv[1:] if a != "--multirun"]]
        kw["suffix"] = False
        kw.setdefault("timeout", 300)
        cases.append(Case(id_, "cli", names, argv=list(argv), **kw))

    def lib(id_, code, names, **kw):
        cases.append(Case(id_, "lib", names, code=code, **kw))

    def sh(id_, line, names, **kw):
        kw.setdefault("timeout", 300)
        cases.append(Case(id_, "shell", names, shell=line, **kw))

    def rd(id_):
        return f"hydra.run.dir={runs / id_}"

    def copy_of(src: Path, id_: str) -> Path:
        return t / "copies" / id_ / src.name

    # ------------------------------------------------------------ calibrate settings (31)
    K = "calibrate"
    good = f"data={fx / 'model_log.csv'}"
    cli("ck01", [K, rd("ck01")], ["data"], note="no data=")
    cli("ck02", [K, f"data={t / 'no_such.csv'}", rd("ck02")], ["data", "no_such.csv"])
    cli("ck03", [K, f"data={fx / 'folder.csv'}", rd("ck03")], ["data", "folder.csv"],
        note="data= a folder")
    cli("ck04", [K, "data=", rd("ck04")], ["data"], note="data= empty")
    cli("ck05", [K, "data=null", rd("ck05")], ["data"])
    for i, (key, value) in enumerate([
            ("level", "0"), ("level", "1"), ("level", "nan"), ("level", "abc"),
            ("max_iterations", "0"), ("max_iterations", "-5"), ("max_iterations", "2.5"),
            ("bootstrap", "-1"), ("bootstrap", "1.5"), ("bootstrap_seed", "-1"),
            ("bootstrap_seed", "4294967296"), ("profile", "[nope]"), ("profile", "abc"),
            ("microstep", "-0.01"), ("microstep", "0")], start=6):
        cli(f"ck{i:02d}", [K, good, f"calibration.{key}={value}", rd(f"ck{i:02d}")],
            [f"calibration.{key}"])
    cli("ck21", [K, good, "calibration.microstep=0.03", rd("ck21")], ["microstep"],
        note=f"does not divide the decision interval; {NOTE_CAL}")
    cli("ck22", [K, good, "+calibration.levle=0.9", rd("ck22")], ["levle"], note="typo with +")
    cli("ck23", [K, good, "calibration.levle=0.9", rd("ck23")], ["levle"], note="typo without +")
    cli("ck24", [K, good, "threads=0", rd("ck24")], ["threads"])
    cli("ck25", [K, good, "threads=lots", rd("ck25")], ["threads"])
    cli("ck26", [K, good, "env.params.ai_effort=2.0", rd("ck26")], ["ai_effort"])
    cli("ck27", [K, good, "env.params.ai_effort=nan", rd("ck27")], ["ai_effort"])
    cli("ck28", [K, good, "env=nope", rd("ck28")], ["env", "nope"])
    cli("ck29", [K, good, "calibration=nope", rd("ck29")], ["calibration", "nope"])
    cli("ck30", [K, good, "hydra.run.dir=/sys/probe_calibrate"],
        ["hydra.run.dir", "/sys/probe_calibrate"], note="unwritable folder")
    k31 = copy_of(fx / "eval8", "ck31")
    cli("ck31", [K, good, f"hydra.run.dir={k31}"], ["hydra.run.dir", str(k31)],
        snapshot=[str(k31)], note="an existing run's folder")
    cli("ck32", [K, good, rd("ck32")], [], valid=True, check=check_written(
        runs / "ck32" / "table.md"), note="valid: a log of the model")
    cli("ck33", [K, f"data={fx / 'one_type.csv'}", rd("ck33")], ["A", "action", "identif"],
        note=f"one incident type only: unidentifiable; {NOTE_CAL}")
    cli("ck34", [K, f"data={fx / 'model_crlf.csv'}", rd("ck34")], [], valid=True,
        check=check_written(runs / "ck34" / "conf" / "env" / "calibrated.yaml"),
        note="valid: CRLF line ends (the model's log)")

    # ------------------------------------------------------------ incident logs (35)
    refused = {
        "binary.csv": ["binary.csv"], "gzip.csv": ["gzip.csv"], "utf16.csv": ["utf16.csv"],
        "latin1.csv": ["latin1.csv"], "nul.csv": ["nul.csv"], "no_effort.csv": ["effort"],
        "extra_column.csv": ["header", "column"], "capital_header.csv": ["header", "Stream"],
        "duplicate_column.csv": ["header", "regime", "effort"],
        "semicolon.csv": ["header", "semicolon.csv"], "tab.csv": ["header", "tab.csv"],
        "time_nan.csv": ["time"], "time_inf.csv": ["time"], "time_huge.csv": ["time"],
        "time_hex.csv": ["time"], "mark_nan.csv": ["mark"], "effort_nan.csv": ["effort"],
        "negative_time.csv": ["time"], "negative_end.csv": ["time", "horizon"],
        "zero_end.csv": ["time", "horizon"], "unsorted.csv": ["time", "sorted"],
        "empty.csv": ["empty.csv"], "header_only.csv": ["header_only.csv"],
        "blank.csv": ["blank.csv"], "lower_type.csv": ["type"], "capital_regime.csv": ["regime"],
        "record_typo.csv": ["record"], "split_stream.csv": ["stream"],
        "no_supervision.csv": ["supervision", "record"], "late_supervision.csv": ["time"],
        "after_end.csv": ["time", "end"], "short_row.csv": ["row", "fields"],
        "ai_effort.csv": ["effort"], "long_field.csv": ["long_field.csv", "row", "mark"],
    }
    for i, (name, names) in enumerate(refused.items(), start=1):
        cli(f"lg{i:02d}", [K, f"data={fx / name}", rd(f"lg{i:02d}")], names,
            note=name.removesuffix(".csv").replace("_", " "))
    cli("lg35", [K, f"data={fx / 'model_bom.csv'}", rd("lg35")], [], valid=True,
        check=check_written(runs / "lg35" / "conf" / "env" / "calibrated.yaml"),
        note="valid: a UTF-8 byte-order mark (spreadsheet export; the model's log)")
    RL = "from oversight_rl.calibration import read_log\n"
    for i, name in enumerate(("bom.csv", "crlf.csv", "quoted.csv", "trailing_blank.csv"), 36):
        lib(f"lg{i}", RL + f"log = read_log({str(fx / name)!r})\n"
            "expect(len(log.streams) == 2 and log.counts().tolist() == [4, 3], "
            "f'read {log.describe()}')", [], valid=True, note=f"valid: {name}")
    lib("lg40", RL + f"read_log({str(fx / 'binary.csv')!r})", ["binary.csv"])
    lib("lg41", RL + f"read_log({str(fx / 'nul.csv')!r})", ["nul.csv", "NUL"])
    lib("lg42", RL + f"read_log({str(fx / 'long_field.csv')!r})", ["long_field.csv"])
    lib("lg43", RL + f"read_log({str(fx / 'folder.csv')!r})", ["folder.csv"])

    # ------------------------------------------------------------ maps (27)
    M = "maps"
    const = ["policy=constant"]
    for i, (setting, names) in enumerate([
            ("maps.loads=0", ["maps.loads"]), ("maps.loads=100", ["maps.loads"]),
            ("maps.loads=2.5", ["maps.loads"]), ("maps.times=[]", ["maps.times"]),
            ("maps.times=[4.0,1.0]", ["maps.times"]), ("maps.times=[-1.0]", ["maps.times"]),
            ("maps.times=[1.03]", ["maps.times"]), ("maps.times=[8.0]", ["maps.times"]),
            ("maps.qualities=[nan]", ["maps.qualities"]),
            ("maps.qualities=[0.5,0.5]", ["maps.qualities"]), ("maps.window=0", ["maps.window"]),
            ("maps.window=100", ["maps.window"]), ("maps.switch_horizon=-1", ["switch_horizon"]),
            ("maps.switch_horizon=inf", ["switch_horizon"]), ("eval.paths=1", ["eval.paths"]),
            ("maps=nope", ["maps", "nope"]), ("+maps.foo=1", ["maps.foo"]),
            ("kernel_threads=0", ["kernel_threads"]), ("threads=0", ["threads"]),
            ("policy.switch_rate=9.0", ["switch_rate"]), ("policy=nope", ["policy", "nope"]),
            ("policy=dgm", ["run_dir"])], start=1):
        policy = [] if setting.startswith("policy=") else const
        cli(f"mp{i:02d}", [M, *policy, setting, rd(f"mp{i:02d}")], names)
    cli("mp23", [M, *const, f"oracle={ev}", rd("mp23")], ["oracle", "eval8"],
        note="oracle= an evaluate run")
    cli("mp24", [M, *const, f"oracle={t / 'no_such_solve'}", rd("mp24")],
        ["oracle", "no_such_solve"])
    cli("mp25", [M, *const, f"oracle={fx / 'a_file'}", rd("mp25")], ["oracle", "a_file"])
    cli("mp26", [M, f"checkpoint={calib}", rd("mp26")], ["checkpoint", "calib"],
        note="checkpoint= a calibration run")
    cli("mp27", [M, f"checkpoint={fx / 'bom.csv'}", rd("mp27")], ["checkpoint", "bom.csv"],
        note="checkpoint= a CSV file")
    cli("mp28", [M, *const, f"oracle={solve}", "env.params.excitation_scale=1.2", rd("mp28")],
        ["oracle", "excitation_scale"], note="an oracle of other parameters")
    m29 = copy_of(ev, "mp29")
    cli("mp29", [M, *const, f"hydra.run.dir={m29}"], ["hydra.run.dir", str(m29)],
        snapshot=[str(m29)], note="an existing run's folder")
    cli("mp30", [M, *const, f"oracle={solve}", "maps.loads=2", rd("mp30")], [], valid=True,
        check=check_no_nan_table(runs / "mp30" / "table.md"),
        note="valid: the shortfall table against the oracle (loads without paths)")

    # ------------------------------------------------------------ the SB3 adapter (26)
    SB = ("from oversight_rl.envs.sb3 import TurbulentOversightSB3VecEnv as V, SB3Policy\n"
          "P = ModelParams(horizon=0.5)\n")
    ENV = SB + "env = V(4, P)\n"
    for i, (arg, names, note) in enumerate([
            ("2.5", ["num_envs"], "a float number of envs"), ("4.0", ["num_envs"], "4.0"),
            ("0", ["num_envs"], ""), ("-3", ["num_envs"], ""), ("'4'", ["num_envs"], "a string"),
            ("True", ["num_envs"], "a bool"), ("None", ["num_envs"], "None")], start=1):
        lib(f"sb{i:02d}", SB + f"V({arg}, P)", names, note=note)
    lib("sb08", SB + "e = V(np.int64(4), P)\nexpect(e.num_envs == 4, 'num_envs kept')", [],
        valid=True, note="valid: a NumPy integer")
    lib("sb09", SB + "V(4, P, initial_regime='nope')", ["initial_regime"])
    lib("sb10", SB + "V(4, P, initial_regime=[0, 1])", ["initial_regime"],
        note="two regimes for 4 paths")
    lib("sb11", SB + "V(4, P, dtype='float16')", ["dtype"])
    lib("sb12", SB + "V(4, {'excitation_scale': 2.0})", ["excitation_scale", "branching"])
    lib("sb13", SB + "V(4, P, device='cuda')", ["device", "cuda"])
    lib("sb14", SB + "V(4, P, microstep='fast')", ["microstep"])
    for i, (arg, note) in enumerate([("-1", ""), ("2**40", "beyond 32 bits"), ("'abc'", ""),
                                     ("1.5", "a float"), ("True", "a bool")], start=15):
        lib(f"sb{i}", ENV + f"env.seed({arg})", ["seed"], note=note)
    lib("sb20", ENV + "expect(env.seed(np.uint32(5)) == [5] * 4, 'seed kept')", [], valid=True,
        note="valid: a NumPy seed")
    lib("sb21", ENV + "env.reset()\nenv.step(np.zeros((3, 3), dtype=np.float32))",
        ["actions", "shape"])
    lib("sb22", ENV + "env.reset()\nenv.step(np.full((4, 3), 2.0, dtype=np.float32))",
        ["action"], note="outside [-1, 1]")
    lib("sb23", ENV + "env.reset()\na = np.zeros((4, 3), dtype=np.float32); a[0, 0] = np.nan\n"
        "env.step(a)", ["action"])
    lib("sb24", ENV + "env.set_attr('params', P, indices=[0])", ["indices"])
    lib("sb25", ENV + "env.set_options({'initial_regime': 'nope'})\nenv.reset()",
        ["initial_regime"])
    lib("sb26", ENV + "env.set_options({'foo': 1})\nenv.reset()", ["initial_regime", "foo"])
    lib("sb27", SB + "import gymnasium, oversight_rl.envs\n"
        "SB3Policy(None, gymnasium.make_vec('oversight_rl/TurbulentOversight-v0', num_envs=2, "
        "vectorization_mode='vector_entry_point'))", ["env"], note="not an SB3 VecEnv")
    lib("sb28", SB + "SB3Policy(None, V)", ["env"], note="the adapter class, not an instance")

    # ------------------------------------------------------------ the CleanRL example (36)
    for i, (flag, value, names) in enumerate([
            ("--num-envs", "0", ["--num-envs"]), ("--num-envs", "-4", ["--num-envs"]),
            ("--num-envs", "2.5", ["--num-envs"]), ("--minibatch-size", "0", ["--minibatch-size"]),
            ("--minibatch-size", "-1", ["--minibatch-size"]),
            ("--minibatch-size", "100000", ["--minibatch-size"]),
            ("--learning-rate", "nan", ["--learning-rate"]),
            ("--learning-rate", "-1", ["--learning-rate"]),
            ("--learning-rate", "inf", ["--learning-rate"]),
            ("--total-timesteps", "0", ["--total-timesteps"]),
            ("--total-timesteps", "100", ["--total-timesteps"]),
            ("--total-timesteps", "-5", ["--total-timesteps"]),
            ("--num-steps", "0", ["--num-steps"]), ("--update-epochs", "0", ["--update-epochs"]),
            ("--gamma", "1.5", ["--gamma"]), ("--gae-lambda", "-0.1", ["--gae-lambda"]),
            ("--clip-coef", "-0.2", ["--clip-coef"]), ("--ent-coef", "nan", ["--ent-coef"]),
            ("--vf-coef", "-1", ["--vf-coef"]), ("--max-grad-norm", "0", ["--max-grad-norm"]),
            ("--clip", "0", ["--clip"]), ("--seed", "-1", ["--seed"]),
            ("--seed", "1099511627776", ["--seed"]), ("--eval-paths", "1", ["--eval-paths"]),
            ("--eval-paths", "0", ["--eval-paths"]), ("--eval-seed", "-1", ["--eval-seed"]),
            ("--horizon", "0", ["--horizon"]), ("--horizon", "-1", ["--horizon"]),
            ("--horizon", "nan", ["--horizon"]), ("--horizon", "0.51", ["--horizon"])],
            start=1):
        cli(f"cr{i:02d}", [CLEANRL, *CR, flag, value], names, timeout=300)
    cli("cr31", [CLEANRL, "--smoke", "--num-envs", "0"], ["--num-envs"],
        note="--smoke overwrote the user's flags")
    cli("cr32", [CLEANRL, "--smoke", "--eval-paths", "1"], ["--eval-paths"])
    cli("cr33", [CLEANRL, *CR, "--bogus"], ["--bogus"])
    cli("cr34", [CLEANRL, "--smoke"], [], valid=True, check=check_text("objective on"),
        note="valid")
    cli("cr35", [CLEANRL, "--smoke", "--eval-paths", "16"], [], valid=True,
        check=check_text("on 16 common-noise paths"), note="valid: --smoke keeps --eval-paths")
    cli("cr36", [CLEANRL, *CR], [], valid=True, check=check_text("objective on 8 "),
        note="valid: the smallest run")

    # ------------------------------------------------------------ compare and study (27)
    C, St = "compare", "study"
    for i, (src, names, note) in enumerate([
            ([calib], ["calib", "calibration"], "a calibration run"),
            ([ev, calib], ["calib", "calibration"], "an evaluation and a calibration run"),
            ([ev, ev], ["eval8", "twice"], "the same folder twice"),
            ([ev / "summary.json"], ["summary.json"], "a file, not a folder"),
            ([fx / "cut_info"], ["run_info.json", "cut_info"], "run_info.json cut short"),
            ([fx / "list_info"], ["run_info.json", "list_info"], "run_info.json a list"),
            ([fx / "list_summary"], ["summary.json", "list_summary"], "summary.json a list"),
            ([fx / "empty_summary"], ["summary.json", "empty_summary"], "summary.json {}"),
            ([fx / "missing_keys"], ["summary.json", "missing_keys"],
             "summary.json without statistics"),
            ([fx / "number_summary"], ["summary.json", "number_summary"],
             "summary.json numbers for starts"),
            ([fx / "bad_benchmarks"], ["benchmarks.json", "bad_benchmarks"],
             "benchmarks.json not JSON"),
            ([fx / "list_benchmarks"], ["benchmarks.json", "list_benchmarks"],
             "benchmarks.json a list"),
            ([fx / "dir_summary"], ["summary.json", "dir_summary"], "summary.json a folder"),
            ([fx / "zero_summary"], ["summary.json", "zero_summary"], "summary.json empty"),
            ([fx / "binary_summary"], ["summary.json", "binary_summary"],
             "summary.json binary"),
            ([fx / "string_history"], ["dev_history", "run_info.json", "string_history"],
             "run_info.json dev_history a string"),
            ([fx / "multi_eval"], ["multi_eval", "summary.json"], "a multirun folder")],
            start=1):
        cli(f"cp{i:02d}", [C, *map(str, src), "--out", str(runs / f"cp{i:02d}")], names,
            note=note)
    cli("cp18", [C, str(solve), "--out", str(runs / "cp18")], [], valid=True,
        check=check_compare_rows(runs / "cp18", 1), note="valid: a solve run")
    c19 = copy_of(ev, "cp19")
    cli("cp19", [C, str(c19), "--out", str(c19)], ["--out", str(c19)], snapshot=[str(c19)],
        note="--out is the compared run's folder")
    cli("sd01", [St, str(calib), "--out", str(runs / "sd01")], ["calib"],
        note="a calibration run")
    cli("sd02", [St, str(fx / "multi_calib"), "--expect", "found", "--no-figures",
                 "--out", str(runs / "sd02")], ["calibration", "multi_calib", "0_seed=0"],
        note="a multirun of calibrations")
    cli("sd03", [St, str(fx / "multi_eval"), "--expect", "found", "--no-figures",
                 "--out", str(runs / "sd03")], [], valid=True, check=check_text("| 0_seed=0 |"),
        note="valid: a multirun of evaluations (the README's evaluate --multirun over the "
        "multipliers: comparative statics of one policy)")
    cli("sd04", [St, str(fx / "multi_list_info"), "--expect", "found", "--no-figures",
                 "--out", str(runs / "sd04")], ["run_info.json"], note="run_info.json a list")
    cli("sd05", [St, str(fx / "multi_list_summary"), "--expect", "found", "--no-figures",
                 "--out", str(runs / "sd05")], ["summary.json"], note="summary.json a list")
    cli("sd06", [St, str(ev / "summary.json")], ["summary.json"], note="a file")
    s07 = copy_of(ev, "sd07")
    cli("sd07", [St, str(fx / "multi_eval"), "--expect", "found", "--no-figures",
                 "--out", str(s07)], ["--out", str(s07)], snapshot=[str(s07)],
        note="--out an existing run folder")
    cli("sd08", [St, str(fx / "a_file")], ["a_file"], note="a file")

    # ------------------------------------------------------------ library, wrong types (34)
    CAL = ("from oversight_rl.calibration import calibrate, read_log, CalibrationConfig\n"
           f"LOG = {str(fx / 'crlf.csv')!r}\n")
    FAST = "CalibrationConfig(profile=[], max_iterations=5)"
    for i, (call, names, note) in enumerate([
            ("calibrate(LOG)", ["log="], "a file name for the log"),
            ("from pathlib import Path\ncalibrate(Path(LOG))", ["log="], "a Path"),
            ("calibrate(None)", ["log="], ""),
            ("calibrate([])", ["log="], "a list"),
            (f"calibrate(read_log(LOG), base={{'ai_effort': 0.1}}, config={FAST})",
             ["base="], "a dict for base"),
            ("calibrate(read_log(LOG), config={'level': 0.9})", ["config="],
             "a dict for config"),
            ("calibrate(read_log(LOG), config=0.9)", ["config="], ""),
            ("calibrate(read_log(LOG), ModelParams(), 'fast')", ["config="], ""),
            ("read_log(None)", ["path="], ""), ("read_log(123)", ["path="], ""),
            ("read_log(read_log(LOG))", ["path="], "a log for a path"),
            ("CalibrationConfig(level='0.9')", ["level"], ""),
            ("CalibrationConfig(max_iterations=0)", ["max_iterations"], ""),
            ("CalibrationConfig(bootstrap=-1)", ["bootstrap"], ""),
            ("CalibrationConfig(profile='kernel_rho')", ["profile"], "a string for a list"),
            (("from oversight_rl.calibration import write_log\n"
             f"write_log({str(t / 'w.csv')!r}, 'not a log')"), ["log="], ""),
            (("from oversight_rl.calibration.simulate import Schedule, simulate_log\n"
             "simulate_log(ModelParams(), Schedule(), streams=0, seed=0)"), ["streams"], ""),
            (("from oversight_rl.calibration.simulate import Schedule, simulate_log\n"
             "simulate_log(ModelParams(), Schedule(), streams=2.5, seed=0)"), ["streams"], ""),
            (("from oversight_rl.calibration.simulate import Schedule, simulate_log\n"
             "simulate_log('baseline', Schedule(), streams=4, seed=0)"), ["params"], ""),
            ], start=1):
        lib(f"ty{i:02d}", CAL + call, names, note=note)
    EVL = ("from oversight_rl.evaluation import Evaluator, PureAIPolicy\n"
           "from oversight_rl.evaluation.baselines import ConstantPolicy\n"
           "from oversight_rl.envs import EnvSpec\n")
    E = EVL + "e = Evaluator(EnvSpec(ModelParams(horizon=0.5)), paths=8, progress=False)\n"
    for i, (call, names, note) in enumerate([
            (EVL + "Evaluator('baseline')", ["spec="], "a name for the EnvSpec"),
            (EVL + "Evaluator(ModelParams())", ["spec="], "ModelParams for EnvSpec"),
            (EVL + "Evaluator(None)", ["spec="], ""),
            (EVL + "Evaluator(EnvSpec(), paths='8')", ["paths"], ""),
            (EVL + "Evaluator(EnvSpec(), paths=8.0)", ["paths"], ""),
            (EVL + "Evaluator(EnvSpec(), starts='ai_start')", ["starts"], "a string for a list"),
            (E + "e.run(PureAIPolicy)", ["instance"],
             "a policy class, not an instance"),
            (E + "e.run(ConstantPolicy)", ["instance"],
             "a policy class, not an instance"),
            (E + "e.run('pure_ai')", ["policy="], "a name for the policy"),
            (E + "e.run(None)", ["policy="], ""),
            (E + "e.run(PureAIPolicy(), starts='ai_start')", ["starts"], "a string for a list"),
            (E + "e.run(lambda td: td)", ["action"], "a policy that sets no action"),
            (E + "e.run(lambda td: None)", ["policy="],
             "a policy that returns None"),
            (E + "e.summarise('records')", ["records"], ""),
            ("from oversight_rl.envs import EnvSpec\nEnvSpec('baseline')", ["params"], ""),
            ("from oversight_rl.envs import make_env\nmake_env('baseline', 4, 'split')",
             ["spec="], ""),
            ("from oversight_rl.training.checkpoint import load_policy\nload_policy(123)",
             ["checkpoint", "path", "123"], ""),
            ("from oversight_rl.analysis.maps import MapConfig\nMapConfig(loads='8')",
             ["maps.loads"], ""),
            (("from oversight_rl.analysis.maps import MapConfig, delegation_map\n"
             "from oversight_rl.evaluation import PureAIPolicy\n"
             "from oversight_rl.envs import EnvSpec\n"
             "delegation_map(PureAIPolicy, EnvSpec(), MapConfig(loads=2, times=[1.0]))"),
             ["instance"], "a policy class, not an instance"),
            ], start=20):
        lib(f"ty{i:02d}", call, names, note=note)

    # ------------------------------------------------------------ Hydra values (9)
    cli("hy01", ["evaluate", f"hydra.run.dir={runs / 'résultats'}"], ["quote"],
        note="a non-ASCII value without quotes")
    cli("hy02", [K, f"data={fx / 'données.csv'}", rd("hy02")], ["quote"],
        note="a non-ASCII value without quotes")
    cli("hy03", ["evaluate", "eval.paths=８", rd("hy03")], ["quote"],
        note="a full-width digit")
    cli("hy04", ["maps", *const, "policy.action=0，5", rd("hy04")], ["quote"],
        note="a full-width comma")
    cli("hy05", ["evaluate", "env.params.excitation_scale=1,5", rd("hy05")],
        ["excitation_scale"], note="a decimal comma (a sweep without --multirun)")
    cli("hy06", ["evaluate", "eval.paths", "=", "8", rd("hy06")], ["eval.paths"],
        note="spaces around =")
    cli("hy07", [K, f"data={fx}/my", "log.csv", rd("hy07")], ["log.csv"],
        note="a path with a space, unquoted")
    cli("hy08", ["evaluate", f"hydra.run.dir='{runs / 'rés'}'"], [], valid=True,
        check=check_written(runs / "rés" / "summary.json"), note="valid: quoted non-ASCII")
    cli("hy09", ["evaluate", "eval.paths=—1", rd("hy09")], ["quote"],
        note="an em dash for the minus")

    # ------------------------------------------------------------ pipes (11)
    for i, command in enumerate(("train", "evaluate", "solve", "maps", "calibrate", "compare",
                                 "study", "bench"), start=1):
        sh(f"pp{i:02d}", f"{PY} -m oversight_rl.{command} --help | head -1", [], valid=True,
           note="--help | head -1")
    sh("pp09", f"{PY} {CLEANRL} --help | head -1", [], valid=True, note="--help | head -1")
    sh("pp10", f"{PY} -m oversight_rl.evaluate --cfg job | head -1", [], valid=True,
       note="--cfg job | head -1")
    sh("pp11", f"{PY} -m oversight_rl.compare {ev} --out {runs / 'pp11'} | head -1", [],
       valid=True, note="a comparison | head -1")

    # ------------------------------------------------------------ progress bars, start (3)
    cli("pg01", ["evaluate", "policy._target_=probe_policies.FailingPolicy",
                 "eval.progress=true", "eval.paths=8", rd("pg01")], ["FailingPolicy"],
        suffix=False, note="an error raised during the evaluation (progress bar on)")
    cli("pg02", ["evaluate", "policy._target_=probe_policies.FailingPolicy",
                 "eval.progress=false", "eval.paths=8", rd("pg02")], ["FailingPolicy"],
        suffix=False, note="the same without the bar")
    train = (f"{PY} -m oversight_rl.train experiment=smoke collector.total_transitions=512 "
             f"collector.envs=8 eval.paths=8 eval.dev_paths=4 eval.dev_interval=256 "
             f"algo.minibatch_size=64 report.path_candidates=2 threads=1 {rd('ts01')}")
    sh("ts01", f"script -qfec '{train}' /dev/null", [], valid=True, check=check_first_output,
       timeout=600, note="what train prints in its first seconds, on a terminal (script)")
    return cases
