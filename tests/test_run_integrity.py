"""No silent wrong results: invalid runs, explosive parameters, corrupted checkpoints and
settings that would otherwise be changed behind the user's back fail loudly."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import torch
from hydra import compose, initialize_config_module

from oversight_rl.app.store import register_configs
from oversight_rl.common.sealed import CheckpointError, load_sealed, save_sealed
from oversight_rl.evaluate import evaluate
from oversight_rl.evaluation.summary import InvalidRunError, read_summary
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.threads import usable_cores
from oversight_rl.solve import solve
from oversight_rl.train import train

register_configs()

FEW = ["policy=pure_ai", "eval.paths=64", "eval.progress=false"]
# a cell with 4 incident candidates breaks the capacity: about 40% of the paths
BROKEN = "env.params.candidate_capacity=3"


def _compose(name, overrides):
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        return compose(config_name=name, overrides=overrides)


def test_branching_ratio_is_half_at_baseline_and_an_explosive_process_is_refused(tmp_path):
    assert ModelParams().branching_ratio == pytest.approx(0.5, rel=1e-12)
    assert ModelParams(excitation_scale=1.5).branching_ratio == pytest.approx(0.75, rel=1e-12)
    with pytest.raises(ValueError, match=r"branching ratio is 50 >= 1"):
        evaluate(_compose("evaluate", [*FEW, "env.params.excitation_scale=100"]), tmp_path / "r")
    assert not (tmp_path / "r").exists()  # refused before anything was simulated or written


def test_a_run_with_invalid_paths_is_marked_invalid_and_fails(tmp_path):
    with pytest.raises(InvalidRunError, match="INVALID RUN"):
        evaluate(_compose("evaluate", [*FEW, BROKEN]), tmp_path / "bad")
    data = json.loads((tmp_path / "bad" / "summary.json").read_text())
    assert next(iter(data)) == "status" and data["status"]["valid"] is False
    assert data["status"]["invalid_paths"] > 0
    assert (tmp_path / "bad" / "table.md").read_text().startswith("INVALID RUN")
    with pytest.raises(ValueError, match="is an invalid run"):
        read_summary(tmp_path / "bad")
    # the user may allow a stated fraction: then the run is valid and says how many were lost
    allowed = evaluate(_compose("evaluate", [*FEW, BROKEN, "eval.max_invalid_fraction=1.0"]),
                       tmp_path / "ok")
    kept = read_summary(tmp_path / "ok")["ai_start"]
    assert kept["objective"] == allowed["ai_start"]["objective"]
    assert kept["invalid_paths"] == data["status"]["invalid_paths"]


def test_the_command_line_exits_non_zero_on_an_invalid_run(tmp_path):
    cmd = [sys.executable, "-m", "oversight_rl.evaluate", *FEW, BROKEN,
           f"hydra.run.dir={tmp_path}"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode != 0
    assert "INVALID RUN" in done.stderr + done.stdout


def test_a_sealed_file_round_trips_and_refuses_corruption(tmp_path):
    state = {"weight": torch.linspace(-1, 1, 64), "config": {"lr": 3e-4, "hidden": [128, 128]}}
    path = tmp_path / "best.pt"
    save_sealed(path, "training checkpoint", state)
    loaded = load_sealed(path, "training checkpoint")
    assert torch.equal(loaded["weight"], state["weight"]) and loaded["config"] == state["config"]

    flipped = torch.load(path, weights_only=True)  # one weight's sign bit flipped in a copy
    flipped["state"]["weight"][3] = -flipped["state"]["weight"][3]
    torch.save(flipped, tmp_path / "flipped.pt")
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    (tmp_path / "empty.pt").write_bytes(b"")
    torch.save({"model": torch.zeros(3)}, tmp_path / "foreign.pt")
    (tmp_path / "text.pt").write_text("not a checkpoint\n")
    reasons = {
        "flipped.pt": "do not match their SHA-256 digest",
        "truncated.pt": "torch.load failed",
        "empty.pt": "the file is empty",
        "foreign.pt": "not a sealed training checkpoint",
        "text.pt": "torch.load failed",
    }
    for name, reason in reasons.items():
        with pytest.raises(CheckpointError) as err:
            load_sealed(tmp_path / name, "training checkpoint")
        message = str(err.value)
        assert message.startswith(f"{tmp_path / name} is not an oversight_rl training checkpoint")
        assert reason in message and "\n" not in message
    with pytest.raises(CheckpointError, match="holds 'training checkpoint'"):
        load_sealed(path, "solved DGM network")


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["collector.total_transitions=1000"],
         (r"collector.total_transitions=1000 is not a whole number of update rounds "
          r".* \(e.g. 2048 or 4096\)")),
        (["threads=0"], r"threads=0 is out of range"),
        (["threads=two"], r"threads='two' is invalid; allowed: an integer >= 1, 'auto'"),
        (["eval.seed=-1"], r"eval.seed=-1 is out of range"),
        (["eval.max_invalid_fraction=2"], r"eval.max_invalid_fraction=2.0 is out of range"),
    ],
)
def test_training_settings_are_never_silently_changed(tmp_path, overrides, message):
    with pytest.raises(ValueError, match=message):
        train(_compose("train", ["experiment=smoke", *overrides]), tmp_path / "run")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("overrides", [["threads=0"], ["threads=two"], ["eval.seed=-1"]])
def test_evaluation_settings_are_never_silently_changed(tmp_path, overrides):
    with pytest.raises(ValueError, match=overrides[0].split("=")[0]):
        evaluate(_compose("evaluate", [*FEW, *overrides]), tmp_path / "run")


def test_threads_auto_uses_every_usable_core_and_the_run_records_it(tmp_path):
    cmd = [sys.executable, "-m", "oversight_rl.evaluate", *FEW, "threads=auto",
           f"hydra.run.dir={tmp_path}"]
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False, env=env)
    assert done.returncode == 0, done.stderr[-3000:]
    machine = json.loads((tmp_path / "run_info.json").read_text())["machine"]
    assert machine["threads"] == usable_cores()
    assert machine["omp_wait_policy"] == "PASSIVE"
    # the last bits depend on the CPU's kernels: the run says which (ATEN_CPU_CAPABILITY wins)
    assert machine["cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert isinstance(machine["cpu"], str)


@pytest.mark.parametrize("name", ["train", "evaluate", "solve"])
def test_an_unknown_setting_is_refused_at_start_up(tmp_path, name):
    cfg = _compose(name, [*(["experiment=smoke"] if name == "train" else []), "+eval.pathz=10"])
    run = {"train": train, "evaluate": evaluate, "solve": solve}[name]
    with pytest.raises(ValueError, match=r"eval.pathz is not a setting of eval; allowed: .*paths"):
        run(cfg, tmp_path / "run")
    assert not (tmp_path / "run").exists()
