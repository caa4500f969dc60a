"""The command lines' behaviour: one-line errors, logs, interrupts, leftovers, folder names, ETA."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_module
from hydra.core.hydra_config import HydraConfig
from omegaconf import OmegaConf

from oversight_rl.app.store import register_configs
from oversight_rl.evaluation.summary import InvalidRunError
from oversight_rl.runs.cli import entry_point
from oversight_rl.training.eta import eta_seconds, final_eval_seconds, remaining_dev_evals

register_configs()
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}
ENV.pop("HYDRA_FULL_ERROR", None)


def _run(args: list[str], cwd: Path, timeout: int = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *args], cwd=cwd, env=ENV, capture_output=True,
                          text=True, timeout=timeout, check=False)


# ---------------------------------------------------------------------------------- ETA (item 7)
def test_eta_counts_training_dev_evaluations_and_the_final_evaluation():
    # 4 rollouts of 512 left, dev every 1024 transitions (and after the last rollout)
    assert remaining_dev_evals(0, 1024, 1024, 2048, 512) == 2
    assert remaining_dev_evals(2048, 3072, 1024, 2048, 512) == 0
    assert remaining_dev_evals(1536, 2048, 1024, 2048, 512) == 1
    assert remaining_dev_evals(0, 5000, 5000, 2048, 512) == 1  # only the one after the last
    # paper: 480 rollouts of 32,768, dev every 786,432 transitions = 24 rollouts -> 20 evals
    assert remaining_dev_evals(0, 786_432, 786_432, 480 * 32_768, 32_768) == 20
    # dev eval 10 s on 1,024 paths; final on 4,096 plus one benchmark at half the cost
    assert final_eval_seconds(10.0, 4096, 1024, 1) == pytest.approx(60.0)
    assert final_eval_seconds(10.0, 4096, 1024, 0) == pytest.approx(40.0)
    eta = eta_seconds(1_000_000, 1e-4, 20, 10.0, 60.0)
    assert eta == pytest.approx(100.0 + 200.0 + 60.0)
    assert eta_seconds(0, 1e-4, 0, 10.0, 60.0) == pytest.approx(60.0)


# ------------------------------------------------------------------- one-line errors (item 8)
def test_entry_point_turns_errors_into_one_line_and_exit_codes(capsys, monkeypatch):
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)

    def failing(err):
        @entry_point
        def task():
            raise err

        return task

    for err, code in ((ValueError("eval.paths=1 is out of\nrange"), 2),
                      (FileNotFoundError(2, "No such file", "missing.pt"), 2),
                      (InvalidRunError("run: INVALID RUN"), 1)):
        with pytest.raises(SystemExit) as exit_info:
            failing(err)()
        assert exit_info.value.code == code
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), lines
    monkeypatch.setenv("HYDRA_FULL_ERROR", "1")
    with pytest.raises(ValueError, match="out of"):
        failing(ValueError("out of range"))()


def test_bad_setting_prints_one_line_exits_2_and_leaves_no_folder(tmp_path):
    done = _run(["oversight_rl.evaluate", "eval.paths=1"], tmp_path)
    assert done.returncode == 2, done.stderr[-2000:]
    assert "Traceback" not in done.stderr + done.stdout
    lines = done.stderr.strip().splitlines()
    assert lines == [lines[0]] and "eval.paths=1" in lines[0], done.stderr
    assert not (tmp_path / "outputs").exists(), list(tmp_path.rglob("*"))


# ------------------------------------------------------------------ logging (items 5 and 6)
def test_evaluate_writes_its_messages_to_its_log_file(tmp_path):
    run = tmp_path / "run"
    done = _run(["oversight_rl.evaluate", "policy=pure_ai", "eval.paths=16",
                 "eval.progress=false", f"hydra.run.dir={run}"], tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    log = (run / "evaluate.log").read_text()
    assert f"writing to the run folder {run}" in log
    assert "objective" in log and "wrote " in log  # the results table and the last line
    assert "writing to the run folder" in done.stdout  # the console shows them too


# ------------------------------------------------------------------- folder names (item 10)
def test_evaluate_folder_is_named_after_the_checkpoint(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # resolving the run folder creates it (runs.folder)
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        for overrides, name in ((["checkpoint=outputs/reports/hawkes_ppo/best.pt"], "checkpoint"),
                                (["policy=constant"], "constant")):
            cfg = compose(config_name="evaluate", overrides=overrides, return_hydra_config=True)
            HydraConfig.instance().set_config(cfg)
            folder = Path(OmegaConf.select(cfg, "hydra.run.dir"))
            assert folder.parent == Path("outputs/evaluate") / name


# -------------------------------------------------------------------- interrupts (item 4)
def test_ctrl_c_during_training_prints_one_line_and_records_the_interruption(tmp_path):
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "oversight_rl.train", "experiment=smoke",
           "collector.total_transitions=512000", "eval.dev_interval=512000", "progress=false",
           f"hydra.run.dir={run}"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        out = []
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            out.append(line)
            if "development evaluation at 0 transitions" in line:  # training has begun
                break
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    text = "".join(out) + stdout + stderr
    assert proc.returncode == 130, text[-3000:]
    assert "Traceback" not in text
    lines = [line for line in text.splitlines() if "resume=" in line]
    assert len(lines) == 1 and f"python -m oversight_rl.train resume={run}" in lines[0], text
    assert "interrupted at" in lines[0]
    info = json.loads((run / "run_info.json").read_text())
    assert info["status"] == "interrupted" and info["transitions"] > 0
    if "resumable checkpoint" in lines[0]:  # stopped between rounds: last.pt is that point
        from oversight_rl.training.checkpoint import load_checkpoint

        last = load_checkpoint(run / "checkpoints" / "last.pt")
        assert last["loop"]["transitions"] == info["transitions"]


# ------------------------------------------------------------------------- resume (item 9)
def test_resume_writes_into_its_run_folder_and_leaves_no_new_folder(tmp_path):
    from oversight_rl.training.run import train

    run = tmp_path / "run"
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        cfg = compose(config_name="train", overrides=[
            "experiment=smoke", "collector.envs=16", "algo.rollout_decisions=4",
            "collector.total_transitions=256", "eval.dev_interval=128", "eval.dev_paths=8",
            "eval.paths=16", "algo.minibatch_size=32", "progress=false", "threads=1",
            "stop_after_transitions=64"])
    threads = torch.get_num_threads()
    try:
        assert train(cfg, run) is None
    finally:
        torch.set_num_threads(threads)
    done = _run(["oversight_rl.train", f"resume={run}", "stop_after_transitions=128",
                 "progress=false"], tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no outputs/ folder
    assert json.loads((run / "run_info.json").read_text())["rounds"] == 2
    assert list((run / ".hydra").glob("resume-*/overrides.yaml"))
    assert "resuming after 64 transitions (1 rounds)" in (run / "train.log").read_text()
    assert "differ from it" not in done.stdout + done.stderr  # nothing overridden that differs


def test_resume_warns_only_about_overrides_that_differ():
    from oversight_rl.training.resume import resume_conflicts

    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        saved = OmegaConf.to_container(
            compose(config_name="train", overrides=["experiment=smoke"]), resolve=True)
        overrides = ["experiment=smoke", "seed=7", "collector.envs=64", "progress=false",
                     "resume=somewhere"]
        cfg = compose(config_name="train", overrides=overrides)
    choices = {"experiment": "smoke", "algo": "hawkes_ppo"}
    assert resume_conflicts(cfg, saved, overrides, choices, dict(choices)) == ["seed=7"]
    assert resume_conflicts(cfg, saved, overrides, choices, {"experiment": "paper"}) == [
        "experiment=smoke", "seed=7"]


# ----------------------------------------------------------------- optional logger (item 11)
def test_tensorboard_logger_or_a_clear_install_message(tmp_path, monkeypatch):
    import importlib.util

    from oversight_rl.common.checks import structured
    from oversight_rl.training.loggers import LoggerConfig, MetricLogger

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "tensorboard" else real(name, *a))
    with pytest.raises(ValueError, match=r"pip install -e '\.\[tensorboard\]'"):
        structured(LoggerConfig, {"backend": "tensorboard"}, "logger")
    monkeypatch.undo()
    pytest.importorskip("tensorboard")
    logger = MetricLogger(tmp_path, LoggerConfig(backend="tensorboard"), "test", {"a": 1})
    logger.log({"train/loss": 0.5, "eval/objective": -100.0}, step=1)
    logger.close()
    assert list((tmp_path / "tensorboard").rglob("events.out.tfevents.*"))


def test_bench_train_reports_the_split_and_the_extrapolation(tmp_path):
    out = tmp_path / "train.json"
    cmd = [sys.executable, "-m", "oversight_rl.bench", "train", "--rounds", "1", "--json",
           str(out), "experiment=smoke", "threads=1"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    data = json.loads(out.read_text())
    assert set(data["per_round_s"]) >= {"simulation", "policy", "update", "total"}
    assert data["settings"]["rounds"] == 4 and data["extrapolated_s"]["total"] > 0


def test_bench_sim_compares_the_eager_and_compiled_microsteps(tmp_path):
    pytest.importorskip("numba")
    out = tmp_path / "sim.json"
    cmd = [sys.executable, "-m", "oversight_rl.bench", "sim", "--batch", "16", "--decisions",
           "2", "--repeats", "1", "--warmup", "1", "--profile-decisions", "2", "--threads", "1",
           "--microstep", "eager", "compiled", "--json", str(out)]
    done = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "USDT" not in done.stdout + done.stderr  # the profiler's backend stays quiet
    result = json.loads(out.read_text())
    rows = {(row["microstep"], row["layer"]) for row in result["results"]}
    assert rows == {(m, layer) for m in ("eager", "compiled") for layer in "abcd"}
    assert "advance_split" in result["where"]["eager"]
    assert "advance_split" not in result["where"]["compiled"]
    assert all(row["path_microsteps_per_s_best"] > 0 for row in result["results"])
    assert all(result["where"][m]["torchrl_floor_ms"] > 0 for m in ("eager", "compiled"))


LOGS_THEN_WRITES = """
import logging, sys
from pathlib import Path
from oversight_rl.runs.cli import entry_point

@entry_point
def main():
    for i in range(20000):  # far more than a pipe holds: the reader leaves while they come
        logging.getLogger("x").info("line %d", i)
    Path(sys.argv[1]).write_text("finished")

main()
"""


def test_log_lines_to_a_closed_pipe_end_in_exit_141_and_the_command_finishes(tmp_path):
    done = tmp_path / "done"
    with subprocess.Popen([sys.executable, "-c", LOGS_THEN_WRITES, str(done)], env=ENV,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE) as proc:
        assert proc.stdout.readline() == b"line 0\n"
        proc.stdout.close()  # `| head -1`
        stderr = proc.stderr.read().decode()
    assert proc.returncode == 141 and stderr == "", stderr[-2000:]
    assert done.read_text() == "finished"
