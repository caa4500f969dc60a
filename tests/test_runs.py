"""A run's life (oversight_rl.runs): results are never lost or mixed.

Two runs never share a folder, a folder that holds a run is never overwritten without
``resume``, SIGTERM stops a training run as Ctrl-C does (a consistent ``last.pt``, a status, a
resume line) and ``resume=auto`` finishes it, reports never overwrite a run's files, and every
run says what ran and how it was started.
"""

from __future__ import annotations

import json
import logging
import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_module
from hydra.core.hydra_config import HydraConfig
from omegaconf import open_dict
from tqdm import tqdm

from oversight_rl import compare, study
from oversight_rl.app.store import register_configs
from oversight_rl.evaluate import evaluate
from oversight_rl.runs.cli import entry_point
from oversight_rl.runs.folder import announce, unique_folder
from oversight_rl.runs.stop import exit_code, signal_of, terminate_like_interrupt
from oversight_rl.training.checkpoint import load_checkpoint
from oversight_rl.training.run import train

register_configs()
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}
ENV.pop("HYDRA_FULL_ERROR", None)
FEW = ["policy=pure_ai", "eval.paths=16", "eval.progress=false"]


def _compose(name: str, overrides: list[str]):
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        return compose(config_name=name, overrides=overrides)


def compose_hydra(name: str, overrides: list[str] = ()):
    """The composed config with its ``hydra`` node, as a Hydra job of ``name`` has it."""
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        return compose(config_name=name, overrides=list(overrides), return_hydra_config=True)


def _command(args: list[str]) -> list[str]:
    return [sys.executable, "-m", *args]


def _run(args: list[str], cwd: Path, timeout: int = 300) -> subprocess.CompletedProcess:
    return subprocess.run(_command(args), cwd=cwd, env=ENV, capture_output=True, text=True,
                          timeout=timeout, check=False)


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A finished evaluation's run folder."""
    run = tmp_path_factory.mktemp("finished") / "run"
    evaluate(_compose("evaluate", FEW), run)
    return run


# ------------------------------------------------------------------- one folder per run
def test_a_fresh_folder_is_unique_even_within_one_second(tmp_path):
    path = str(tmp_path / "outputs" / "2026-01-01_00-00-00")
    assert [unique_folder(path) for _ in range(3)] == [path, f"{path}_2", f"{path}_3"]
    assert all(Path(p).is_dir() for p in (path, f"{path}_2", f"{path}_3"))


def test_two_runs_started_together_are_never_mixed(tmp_path):
    procs = [subprocess.Popen(_command(["oversight_rl.evaluate", *FEW, f"eval.seed={seed}"]),
                              cwd=tmp_path, env=ENV, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for seed in (11, 12)]
    for proc in procs:
        _, stderr = proc.communicate(timeout=300)
        assert proc.returncode == 0, stderr[-3000:]
    runs = sorted((tmp_path / "outputs" / "evaluate" / "pure_ai").iterdir())
    assert len(runs) == 2
    seeds = set()
    for run in runs:  # each folder is one run: its record, its config and its summary agree
        info = json.loads((run / "run_info.json").read_text())
        assert f"eval.seed={info['seed']}" in (run / ".hydra" / "overrides.yaml").read_text()
        assert info["command"].startswith(shlex.join(_command(["oversight_rl.evaluate"])))
        assert info["command"].endswith(f"eval.seed={info['seed']}")
        assert (run / "evaluate.log").read_text().count("writing to the run folder") == 1
        seeds.add(info["seed"])
    assert seeds == {11, 12}


def test_a_folder_that_holds_a_run_is_refused_and_left_as_it_was(tmp_path, finished):
    before = _files(finished)
    done = _run(["oversight_rl.evaluate", "policy=constant", "eval.paths=16",
                 "eval.progress=false", f"hydra.run.dir={finished}"], tmp_path)
    assert done.returncode == 2, done.stderr[-3000:]
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "already holds a run" in lines[0]
    assert _files(finished) == before and not (finished / ".hydra").exists()
    with pytest.raises(ValueError, match="already holds a run"):  # the library refuses too
        evaluate(_compose("evaluate", FEW), finished)
    with pytest.raises(ValueError, match=r"already holds a run .* or continue it with resume="):
        train(_compose("train", ["experiment=smoke"]), finished)
    assert _files(finished) == before


def test_a_refused_start_leaves_another_runs_hydra_files_alone(tmp_path):
    first = _run(["oversight_rl.evaluate", *FEW, f"hydra.run.dir={tmp_path / 'run'}"], tmp_path)
    assert first.returncode == 0, first.stderr[-3000:]
    before = _files(tmp_path / "run")
    second = _run(["oversight_rl.evaluate", *FEW, "eval.seed=7",
                   f"hydra.run.dir={tmp_path / 'run'}"], tmp_path)
    assert second.returncode == 2 and "already holds a run" in second.stderr, second.stderr
    assert _files(tmp_path / "run") == before  # .hydra/config.yaml still says eval.seed 2024
    assert sorted(p.name for p in (tmp_path / "run" / ".hydra").iterdir()) == [
        "config.yaml", "hydra.yaml", "overrides.yaml"]


def _popen(args: list[str], cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(_command(args), cwd=cwd, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_two_multiruns_named_in_the_same_second_get_their_own_folders(tmp_path):
    for command in ("train", "evaluate", "solve"):  # the default name is made unique
        cfg = compose_hydra(command)
        assert cfg.hydra.sweep._get_node("dir")._value().startswith(
            "${oversight_rl.unique_folder:outputs/multirun/"), command
    sweep = tmp_path / "sweep"
    # the default <date> name, as two multiruns started in the same second compute it
    named = [*FEW, "eval.seed=1,2", f"hydra.sweep.dir=${{oversight_rl.unique_folder:{sweep}}}"]
    first = _run(["oversight_rl.evaluate", "--multirun", *named], tmp_path)
    assert first.returncode == 0, first.stderr[-3000:]
    before = _files(sweep)
    second = _popen(["oversight_rl.evaluate", "--multirun", *named], tmp_path)
    given = _popen(["oversight_rl.evaluate", "--multirun", *FEW, "eval.seed=1,3",
                    f"hydra.sweep.dir={sweep}"], tmp_path)  # a folder given explicitly
    _, stderr = second.communicate(timeout=300)
    assert second.returncode == 0, stderr[-3000:]
    _, stderr = given.communicate(timeout=300)
    assert given.returncode == 2, stderr[-3000:]
    refusal = (f"error: hydra.sweep.dir={sweep} already holds a multirun (multirun.yaml); its "
               "files are not overwritten: choose another hydra.sweep.dir")
    assert stderr.strip().splitlines() == [refusal]
    assert _files(sweep) == before  # its multirun.yaml too
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep", "sweep_2"]
    for folder in (sweep, tmp_path / "sweep_2"):  # each multirun's two jobs in its own folder
        jobs = sorted(p for p in folder.iterdir() if p.is_dir())
        assert [p.name[:2] for p in jobs] == ["0_", "1_"]
        seeds = [json.loads((job / "run_info.json").read_text())["seed"] for job in jobs]
        assert seeds == [1, 2] and (folder / "multirun.yaml").is_file()


def test_reports_never_overwrite_a_run(tmp_path, finished, capsys):
    before = _files(finished)
    for main, args in ((compare.main, [str(finished)]), (study.main, [str(tmp_path)])):
        with pytest.raises(SystemExit) as exit_info:
            main([*args, "--out", str(finished)])
        assert exit_info.value.code == 2
        assert "already holds a run" in capsys.readouterr().err
    assert _files(finished) == before


# ------------------------------------------------------------------- what a run records
def test_a_summary_says_what_ran(finished):
    summary = json.loads((finished / "summary.json").read_text())
    assert list(summary)[:4] == ["status", "method", "configuration", "commit"]
    assert summary["method"] == "PureAIPolicy()" and summary["configuration"] == "baseline"
    info = json.loads((finished / "run_info.json").read_text())
    assert info["status"] == "finished" and info["run_status"]["valid"]
    assert info["commit"] == summary["commit"]


def test_an_evaluated_checkpoint_records_its_method(tmp_path):
    run = tmp_path / "run"
    best = Path(__file__).resolve().parents[1] / "outputs" / "reports" / "hawkes_ppo" / "best.pt"
    evaluate(_compose("evaluate", [*FEW, f"checkpoint={best}", "eval.paths=8"]), run)
    assert json.loads((run / "run_info.json").read_text())["method"] == "Hawkes-PPO"
    assert list(compare.collect([run])[0]) == ["Hawkes-PPO"]


def test_a_failure_after_the_start_marks_the_run_failed(tmp_path, capsys):
    @entry_point
    def task():
        announce(tmp_path, "test")
        raise ValueError("broken after the start")

    with pytest.raises(SystemExit):
        task()
    info = json.loads((tmp_path / "run_info.json").read_text())
    assert info["status"] == "failed" and "broken after the start" in info["error"]
    assert "error: broken after the start" in capsys.readouterr().err


def test_log_lines_are_written_above_the_progress_bar(capsys):
    console = logging.StreamHandler(sys.stderr)  # a terminal's console handler

    @entry_point
    def task():
        with tqdm(total=2, file=sys.stderr, desc="a bar") as bar:
            bar.update(1)
            logging.getLogger("oversight_rl.test").warning("a log line")
            bar.update(1)

    logging.getLogger().addHandler(console)
    try:
        task()
    finally:
        logging.getLogger().removeHandler(console)
    assert "a log line" in re.split(r"[\r\n]", capsys.readouterr().err)  # not glued to the bar


def test_sigterm_outside_training_stops_like_ctrl_c():
    with pytest.raises(KeyboardInterrupt) as stop, terminate_like_interrupt():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)
    assert signal_of(stop.value) == signal.SIGTERM and exit_code(signal.SIGTERM) == 143
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # restored


def test_resume_of_a_missing_folder_is_an_error_and_creates_nothing(tmp_path):
    done = _run(["oversight_rl.train", f"resume={tmp_path / 'missing'}"], tmp_path)
    assert done.returncode == 2, done.stderr[-3000:]
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "does not exist" in lines[0], done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # neither missing/ nor outputs/


# ------------------------------------------------------------------------------- SIGTERM
SMOKE = ["experiment=smoke", "progress=false", "threads=1", "checkpoint_interval=2048"]


def test_sigterm_stops_training_resumably_and_resume_auto_finishes_it(tmp_path):
    run = tmp_path / "run"
    proc = subprocess.Popen(_command(["oversight_rl.train", *SMOKE, f"hydra.run.dir={run}"]),
                            cwd=tmp_path, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        while not (run / "checkpoints" / "last.pt").exists() and time.monotonic() < deadline:
            time.sleep(0.1)  # the first round's checkpoint: more rounds are to come
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    text = stdout + stderr
    assert proc.returncode == 143, text[-3000:]
    assert "Traceback" not in text
    (line,) = [ln for ln in text.splitlines() if "resume=" in ln]
    assert line.startswith("terminated at ") and "saved a resumable checkpoint" in line
    assert line.endswith(shlex.join([sys.executable, "-m", "oversight_rl.train",
                                     f"resume={run}"]))
    info = json.loads((run / "run_info.json").read_text())
    assert info["status"] == "terminated" and 0 < info["transitions"] < 8192
    last = load_checkpoint(run / "checkpoints" / "last.pt")
    assert last["loop"]["transitions"] == info["transitions"] == info["resume_from_transitions"]
    assert not (run / "summary.json").exists()

    done = _run(["oversight_rl.train", "resume=auto", "progress=false", f"hydra.run.dir={run}"],
                tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    for unit in ("transition/s", "decision/s"):  # progress=false: no bar, the final ones neither
        assert unit not in done.stdout + done.stderr
    info = json.loads((run / "run_info.json").read_text())
    assert info["status"] == "finished" and info["transitions"] == 8192
    assert f"resuming after {last['loop']['transitions']:,} transitions" in (
        run / "train.log").read_text()

    threads = torch.get_num_threads()  # the same run, never stopped: the same results
    try:
        train(_compose("train", SMOKE), tmp_path / "whole")
    finally:
        torch.set_num_threads(threads)
    for name in ("summary.json", "benchmarks.json"):
        resumed = json.loads((run / name).read_text())
        whole = json.loads((tmp_path / "whole" / name).read_text())
        resumed.pop("commit", None), whole.pop("commit", None)
        assert resumed == whole, name


def test_a_library_call_after_a_hydra_job_never_takes_its_settings(tmp_path, recwarn):
    run = tmp_path / "run"
    threads = torch.get_num_threads()
    ended = compose_hydra("evaluate", ["policy=constant"])  # what a Hydra job leaves behind
    with open_dict(ended):
        ended.hydra.runtime.output_dir = str(run)  # a job that wrote this folder
        ended.hydra.output_subdir = ".hydra"
    kept = HydraConfig.instance().cfg
    try:
        assert train(_compose("train", [*SMOKE, "stop_after_transitions=2048"]), run) is None
        HydraConfig.instance().set_config(ended)
        train(_compose("train", [*SMOKE, f"resume={run}"]), run)
        assert not [str(w.message) for w in recwarn if "differ from it" in str(w.message)]
        assert json.loads((run / "run_info.json").read_text())["transitions"] == 8192
        with pytest.raises(ValueError, match="already holds a run"):  # the job's folder: no pass
            evaluate(_compose("evaluate", FEW), run)
    finally:
        HydraConfig.instance().cfg = kept
        torch.set_num_threads(threads)
