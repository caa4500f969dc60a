"""The sensitivity study: the `sensitivity` config group, the study presets, the launchers and
the aggregator (`python -m oversight_rl.study`) on synthetic run folders and on real multiruns
through the joblib and submitit-local launchers."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from oversight_rl.analysis.study import load_study
from oversight_rl.analysis.study_report import write_study
from oversight_rl.app.store import register_configs
from oversight_rl.physics.configurations import CONFIGURATIONS
from oversight_rl.physics.params import REWARD_COMPONENTS
from oversight_rl.training.config import check_train_config

register_configs()

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"
Z90 = 1.6448536269514722
MULTIPLIERS = ("excitation_scale", "human_cost_scale", "switch_fee_scale")
# the spec's 11 configurations (section 3), written out again here rather than imported
EXPECTED = {
    "baseline": {},
    "excitation_0.5": {"excitation_scale": 0.5},
    "excitation_1.5": {"excitation_scale": 1.5},
    "human_cost_0.75": {"human_cost_scale": 0.75},
    "human_cost_1.25": {"human_cost_scale": 1.25},
    "switch_fee_0.5": {"switch_fee_scale": 0.5},
    "switch_fee_2": {"switch_fee_scale": 2.0},
    "excitation_0.5_human_cost_0.75": {"excitation_scale": 0.5, "human_cost_scale": 0.75},
    "excitation_0.5_human_cost_1.25": {"excitation_scale": 0.5, "human_cost_scale": 1.25},
    "excitation_1.5_human_cost_0.75": {"excitation_scale": 1.5, "human_cost_scale": 0.75},
    "excitation_1.5_human_cost_1.25": {"excitation_scale": 1.5, "human_cost_scale": 1.25},
}
# far below experiment=smoke: one rollout of 16 paths x 4 decisions, one development evaluation
# on 8 paths per start, a final evaluation on 16 paths per start
BUDGET = [
    "collector.envs=16",
    "algo.rollout_decisions=4",
    "collector.total_transitions=64",
    "eval.dev_interval=64",
    "eval.dev_paths=8",
    "eval.paths=16",
    "algo.minibatch_size=32",
    "report.figures=false",
    "report.benchmarks=[]",
    "report.path_candidates=4",
    "progress=false",
    "eval.progress=false",
    "threads=1",
]


def _in_defaults() -> bool:
    """Whether conf/train.yaml already lists the sensitivity group in its defaults."""
    return any(
        isinstance(d, dict) and "sensitivity" in d
        for d in OmegaConf.to_container(OmegaConf.load(CONF / "train.yaml"))["defaults"]
    )


def _option(name: str) -> str:
    return f"{'' if _in_defaults() else '+'}sensitivity={name}"


def _compose(overrides, hydra=False):
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        return compose(config_name="train", overrides=overrides, return_hydra_config=hydra)


# ------------------------------------------------------------------------ the config group
def test_the_group_holds_the_11_configurations():
    names = {p.stem for p in (CONF / "sensitivity").glob("*.yaml")}
    assert names == set(EXPECTED) == set(CONFIGURATIONS)
    for name, values in CONFIGURATIONS.items():  # the aggregator's labels are the spec's
        assert values == tuple(EXPECTED[name].get(m, 1.0) for m in MULTIPLIERS)


def test_every_option_sets_exactly_the_multipliers_it_names():
    base = OmegaConf.to_container(_compose([_option("baseline")]), resolve=True)
    for name, changed in EXPECTED.items():
        cfg = _compose([_option(name)])
        check_train_config(cfg)  # a valid training config (stable excitation, ranges)
        mine = OmegaConf.to_container(cfg, resolve=True)
        params, base_params = mine["env"].pop("params"), dict(base["env"]["params"])
        assert set(params) == set(base_params)
        differ = {k: v for k, v in params.items() if v != base_params[k]}
        assert differ == changed, name
        other = {k: v for k, v in base.items() if k != "env"}
        assert {k: v for k, v in mine.items() if k != "env"} == other, name
        assert mine["env"] == {k: v for k, v in base["env"].items() if k != "params"}, name


def test_the_baseline_option_is_the_default_config():
    default = OmegaConf.to_container(_compose([]), resolve=True)
    assert OmegaConf.to_container(_compose([_option("baseline")]), resolve=True) == default
    assert all(default["env"]["params"][m] == 1.0 for m in MULTIPLIERS)


def test_study_presets_take_the_paper_budget_and_sweep():
    paper = _compose(["experiment=paper"], hydra=True)
    for preset, key, value in (("sensitivity", "sensitivity", "glob(*)"),
                               ("seeds", "seed", "10,11,12,13,14")):
        cfg = _compose([f"experiment={preset}"], hydra=True)
        for group in ("collector", "eval", "algo", "report"):
            assert cfg[group] == paper[group], (preset, group)
        assert cfg.seed == paper.seed
        assert dict(cfg.hydra.sweeper.params) == {key: value}
        assert "hydra.runtime.choices.sensitivity" in OmegaConf.to_yaml(cfg.hydra.sweep)
    seeds = [10, 11, 12, 13, 14]
    for seed in seeds:  # every seed of experiment=seeds is a valid, distinct training seed
        settings = check_train_config(_compose(["experiment=seeds", f"seed={seed}"]))
        assert seed not in (settings.eval.seed, settings.eval.dev_seed)


def test_launcher_options_are_found_in_the_package():
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    local = _compose(["hydra/launcher=local"], hydra=True).hydra.launcher
    assert local._target_.endswith("JoblibLauncher") and local.n_jobs == 2
    slurm = _compose(["hydra/launcher=slurm", "hydra.launcher.partition=cpu"], hydra=True)
    slurm = slurm.hydra.launcher
    assert slurm._target_.endswith("SlurmLauncher")
    assert (slurm.partition, slurm.cpus_per_task, slurm.mem_gb, slurm.timeout_min) == (
        "cpu", 1, 8, 120)
    assert _compose([], hydra=True).hydra.runtime.choices["hydra/launcher"] == "basic"


# ------------------------------------------------------------------------ synthetic study
def _records(rng, n, invalid=()):
    r = {
        "objective": torch.tensor(rng.normal(-100, 5, n)),
        "terminal_quality": torch.tensor(rng.normal(1, 0.3, n)),
        "volatility": torch.tensor(rng.uniform(0.5, 0.7, n)),
        "human_time": torch.tensor(rng.uniform(0, 8, n)),
        "human_effort": torch.tensor(rng.uniform(0, 4, n)),
        "switches": torch.tensor(rng.integers(0, 3, n).astype(float)),
        "incidents": torch.tensor(rng.integers(3, 12, n).astype(float)),
        "burst": torch.tensor(rng.uniform(size=n) < 0.5),
        "reward_components": torch.tensor(rng.normal(size=(n, len(REWARD_COMPONENTS)))),
        "invalid": torch.zeros(n, dtype=torch.bool),
    }
    r["invalid"][list(invalid)] = True
    return r


def _hand_interval(x):
    x = np.asarray(x, dtype=float)
    se = x.std(ddof=1) / np.sqrt(x.size)
    return {"mean": x.mean(), "ci_low": x.mean() - Z90 * se, "ci_high": x.mean() + Z90 * se,
            "se": se}


def _write_job(folder, name, seed, records=None, eval_seed=2024, valid=True, summary=True,
               horizon=8.0):
    folder.mkdir(parents=True)
    params = {"horizon": horizon, **{m: EXPECTED[name].get(m, 1.0) for m in MULTIPLIERS}}
    cfg = {"seed": seed, "env": {"params": params}, "eval": {"seed": eval_seed, "paths": 16}}
    OmegaConf.save(OmegaConf.create(cfg), folder / "config.yaml")
    (folder / ".hydra").mkdir()
    OmegaConf.save(OmegaConf.create([f"sensitivity={name}", "experiment=sensitivity"]),
                   folder / ".hydra" / "overrides.yaml")
    (folder / "train.log").write_text("")
    if records is None or not summary:
        return
    wall = 1000.0 + 10 * seed + len(name)  # a made-up run time per job, read back below
    (folder / "run_info.json").write_text(json.dumps({"wall_time_s": wall, "transitions": 64}))
    torch.save(records, folder / "final_records.pt")
    stats = {}
    for start, r in records.items():  # what the table must show: hand-made numbers
        ok = ~r["invalid"].numpy()
        s = {k: _hand_interval(r[k].numpy()[ok]) for k in ("objective", "terminal_quality",
                                                           "switches", "incidents")}
        s["human_time_pct"] = _hand_interval(100 * r["human_time"].numpy()[ok] / horizon)
        s["conditional_effort"] = {"mean": 0.5, "ci_low": 0.4, "ci_high": 0.6, "se": 0.05}
        s["burst_pct"] = {"mean": 50.0, "ci_low": 30.0, "ci_high": 70.0}
        s["n_paths"], s["invalid_paths"] = int(ok.sum()), int((~ok).sum())
        stats[start] = s
    status = {"valid": valid, "invalid_paths": 1, "paths": 32, "invalid_fraction": 1 / 32,
              "max_invalid_fraction": 0.1 if valid else 0.0}
    (folder / "summary.json").write_text(json.dumps({"status": status, **stats}))


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture
def synthetic(tmp_path):
    """A study folder: baseline and excitation_1.5 with seeds 10, 11, 12 on common noise,
    an invalid switch_fee_2 run, a human_cost_0.75 job that never finished, an excitation_0.5
    run evaluated on other noise, and the other configurations absent."""
    rng = np.random.default_rng(0)
    root = tmp_path / "multirun"
    n = 16
    records, num = {}, 0
    for name in ("baseline", "excitation_1.5"):
        for seed in (10, 11, 12):
            r = {s: _records(rng, n, invalid=[3] if (name, s) == ("baseline", "ai_start")
                             else [5] if (name, s) == ("excitation_1.5", "ai_start") else [])
                 for s in ("ai_start", "human_start")}
            records[name, seed] = r
            _write_job(root / f"{num}_{name}_seed{seed}", name, seed, r)
            num += 1
    _write_job(root / f"{num}_switch_fee_2_seed10", "switch_fee_2", 10,
               {s: _records(rng, n) for s in ("ai_start", "human_start")}, valid=False)
    _write_job(root / f"{num + 1}_human_cost_0.75_seed10", "human_cost_0.75", 10)
    _write_job(root / f"{num + 2}_excitation_0.5_seed10", "excitation_0.5", 10,
               {s: _records(rng, n) for s in ("ai_start", "human_start")}, eval_seed=7)
    (root / f"{num + 2}_excitation_0.5_seed10" / "run_info.json").write_text("{truncated")
    (root / ".submitit").mkdir()  # launcher logs are not jobs
    return root, records


def test_aggregator_reproduces_hand_computed_statistics(synthetic, tmp_path):
    root, records = synthetic
    study = load_study(root)
    written = write_study(study, tmp_path / "out")
    assert {"table.md", "table.csv", "contrasts.csv", "runs.csv", "seeds.md", "seeds.csv",
            "figure", "seeds figure"} <= set(written)
    assert written["seeds figure"].stat().st_size > 10_000  # a PNG with its panels
    table = written["table.md"].read_text()

    # run times: every job, its recorded wall time (none for the job that never finished)
    times = {r["job"]: r for r in _rows(written["runs.csv"])}
    assert set(times) == {j.name for j in study.jobs}
    walls = []
    for job in study.jobs:
        row = times[job.name]
        if job.name.startswith("7_human_cost"):  # never finished: no run_info.json
            assert (row["status"], row["wall_s"]) == ("failed", "")
            continue
        if job.name.startswith("8_excitation_0.5"):  # an unreadable run_info.json is named
            assert row["wall_s"] == "" and "run_info.json unreadable" in job.message
            continue
        walls.append(1000.0 + 10 * job.seed + len(job.configuration))
        assert float(row["wall_s"]) == walls[-1] and row["transitions"] == "64"
    assert f"Sum of the {len(walls)} recorded run times: {sum(walls):,.0f} s" in table

    # levels: each job's summary, row by row
    rows = _rows(written["table.csv"])
    for (name, seed), r in records.items():
        for start in ("ai_start", "human_start"):
            (row,) = [x for x in rows if (x["configuration"], x["seed"], x["start"]) ==
                      (name, str(seed), start)]
            ok = ~r[start]["invalid"].numpy()
            assert float(row["objective_mean"]) == pytest.approx(
                r[start]["objective"].numpy()[ok].mean(), rel=1e-12)
            assert float(row["human_time_pct_ci_high"]) == pytest.approx(
                _hand_interval(100 * r[start]["human_time"].numpy()[ok] / 8.0)["ci_high"])
            assert int(row["n_paths"]) == ok.sum()

    # paired contrasts: same seed's baseline, paths invalid in either run excluded
    contrasts = _rows(written["contrasts.csv"])
    for seed in (10, 11, 12):
        for start in ("ai_start", "human_start"):
            x, y = records["excitation_1.5", seed][start], records["baseline", seed][start]
            ok = ~(x["invalid"] | y["invalid"]).numpy()
            for key, fx in (("objective", lambda r: r["objective"].numpy()),
                            ("human_time_pct", lambda r: 100 * r["human_time"].numpy() / 8.0),
                            ("burst_pct", lambda r: 100 * r["burst"].numpy().astype(float))):
                d = (fx(x) - fx(y))[ok]
                expected = _hand_interval(d)
                (row,) = [c for c in contrasts if (c["configuration"], c["seed"], c["start"]) ==
                          ("excitation_1.5", str(seed), start)]
                assert row["baseline_job"].endswith(f"baseline_seed{seed}")
                assert int(row["n_paths"]) == ok.sum() == (14 if start == "ai_start" else 16)
                for part in ("mean", "ci_low", "ci_high"):
                    assert float(row[f"{key}_{part}"]) == pytest.approx(expected[part], abs=1e-9)

    # between seeds: mean, sd (ddof=1) and the 90% t-interval (t_{0.95, 2} = 2.919985580355516)
    seeds = _rows(written["seeds.csv"])
    for name in ("baseline", "excitation_1.5"):
        for start in ("ai_start", "human_start"):
            for key, fx in (("objective", lambda r: r["objective"].numpy()),
                            ("human_time_pct", lambda r: 100 * r["human_time"].numpy() / 8.0)):
                means = np.array([fx(records[name, s][start])[
                    ~records[name, s][start]["invalid"].numpy()].mean() for s in (10, 11, 12)])
                sd = means.std(ddof=1)
                half = 2.919985580355516 * sd / np.sqrt(3)
                (row,) = [s for s in seeds if (s["configuration"], s["start"], s["measure"],
                                               s["row"]) == (name, start, key, "between-seed")]
                assert float(row["mean"]) == pytest.approx(means.mean(), rel=1e-12)
                assert float(row["sd"]) == pytest.approx(sd, rel=1e-9)
                assert float(row["ci_low"]) == pytest.approx(means.mean() - half, rel=1e-9)
                assert float(row["ci_high"]) == pytest.approx(means.mean() + half, rel=1e-9)
                assert len([s for s in seeds if (s["configuration"], s["start"], s["measure"])
                            == (name, start, key) and s["row"].startswith("seed ")]) == 3

    # problems: named in the table, the CSV and the study, never left out
    problems = "\n".join(study.problems)
    assert "INVALID job 6_switch_fee_2_seed10" in problems
    assert "FAILED job 7_human_cost_0.75_seed10" in problems and "no summary.json" in problems
    assert "NOT PAIRED job 8_excitation_0.5_seed10" in problems and "eval.seed=7" in problems
    missing = sorted(set(EXPECTED) - {"baseline", "excitation_1.5", "switch_fee_2",
                                      "human_cost_0.75", "excitation_0.5"})
    for name in missing:
        assert f"MISSING configuration {name}" in problems
        assert any(r["configuration"] == name and r["status"] == "missing" for r in rows)
    for text in ("6_switch_fee_2_seed10", "7_human_cost_0.75_seed10", "**MISSING**",
                 "8_excitation_0.5_seed10", "**NOT PAIRED**"):
        assert text in table
    assert {r["status"] for r in rows if r["job"] == "6_switch_fee_2_seed10"} == {"invalid"}
    assert not any(".submitit" in j.name for j in study.jobs)


def test_the_command_line_names_every_problem(synthetic, tmp_path, caplog, capsys):
    from oversight_rl.study import main

    root, _ = synthetic
    with pytest.raises(SystemExit) as exit_info:
        main([str(root), "--out", str(tmp_path / "cli"), "--no-figures"])
    assert exit_info.value.code == 1
    captured = capsys.readouterr()
    out = caplog.text + captured.out
    for text in ("6_switch_fee_2_seed10", "7_human_cost_0.75_seed10", "switch_fee_0.5",
                 "excitation_1.5_human_cost_1.25", "UNREADABLE record of job 8_excitation_0.5"):
        assert text in out
    listed = caplog.text.split(" problem(s):\n")[0].split()[-1]  # the count above the list
    (error,) = [ln for ln in captured.err.splitlines() if ln.startswith("error:")]
    assert error.startswith(f"error: study: {listed} problem(s) in {root}")
    assert "the first: INVALID job 6_switch_fee_2_seed10" in error
    assert (tmp_path / "cli" / "table.md").is_file()
    assert not (tmp_path / "cli" / "figures").exists()
    # only the configurations found are expected with --expect found
    assert not [p for p in load_study(root, expect="found").problems if "MISSING" in p]


# ------------------------------------------------------------------------ real multiruns
def _config_args(tmp_path: Path) -> list[str]:
    """Until conf/train.yaml lists the group, a scratch copy of conf/ that does."""
    if _in_defaults():
        return []
    scratch = tmp_path / "conf"
    shutil.copytree(CONF, scratch, ignore=shutil.ignore_patterns("__pycache__"))
    text = (scratch / "train.yaml").read_text()
    assert "\n  - _self_\n" in text
    (scratch / "train.yaml").write_text(
        text.replace("\n  - _self_\n", "\n  - sensitivity: baseline\n  - _self_\n", 1))
    return ["--config-path", str(scratch)]


def _train(args, timeout=300):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "0"}
    return subprocess.run([sys.executable, "-m", "oversight_rl.train", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout, check=False)


@pytest.mark.parametrize("launcher", ["local", "submitit_local"])
def test_a_multirun_of_two_configurations_gives_the_table(launcher, tmp_path):
    plugin = {"local": "hydra_joblib_launcher", "submitit_local": "hydra_submitit_launcher"}
    pytest.importorskip(f"hydra_plugins.{plugin[launcher]}")
    sweep = tmp_path / "sweep"
    args = [*_config_args(tmp_path), "--multirun", "experiment=sensitivity",
            "sensitivity=baseline,excitation_1.5", f"hydra/launcher={launcher}", *BUDGET,
            f"hydra.sweep.dir={sweep}"]
    if launcher == "submitit_local":
        args += ["hydra.launcher.timeout_min=10"]
    out = _train(args)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    jobs = sorted(p.name for p in sweep.iterdir() if not p.name.startswith("."))
    assert jobs == ["0_baseline_seed0", "1_excitation_1.5_seed0", "multirun.yaml"]
    if launcher == "submitit_local":  # separate processes, logged by submitit
        assert len(list((sweep / ".submitit").glob("*/*_log.out"))) == 2
    if launcher == "local":  # a third job that fails at run time (all its paths invalid)
        broken = _train([*_config_args(tmp_path / "b"), "experiment=sensitivity", *BUDGET,
                         "sensitivity=switch_fee_2", "env.params.candidate_capacity=1",
                         f"hydra.run.dir={sweep / '2_switch_fee_2_seed0'}"])
        assert broken.returncode != 0, broken.stderr[-3000:]
        assert "all 8 paths are invalid" in broken.stderr, broken.stderr[-3000:]
        assert (sweep / "2_switch_fee_2_seed0" / "config.yaml").is_file()
    study = load_study(sweep)
    written = write_study(study, tmp_path / "study", figures=False)
    assert [j.configuration for j in study.ok_jobs()] == ["baseline", "excitation_1.5"]
    rows = _rows(written["table.csv"])
    times = {r["job"]: r for r in _rows(written["runs.csv"])}
    for job in ("0_baseline_seed0", "1_excitation_1.5_seed0"):  # the runs' own run_info.json
        assert float(times[job]["wall_s"]) > 0 and int(times[job]["transitions"]) > 0
    assert {(r["configuration"], r["start"]) for r in rows if r["status"] == "ok"} == {
        (c, s) for c in ("baseline", "excitation_1.5") for s in ("ai_start", "human_start")}
    contrasts = [r for r in _rows(written["contrasts.csv"]) if r["status"] == "ok"]
    assert {r["start"] for r in contrasts} == {"ai_start", "human_start"}
    assert all(r["configuration"] == "excitation_1.5" for r in contrasts)
    problems = "\n".join(study.problems)
    # the command line chose two configurations: the study expects those (the README's example
    # exits 0); --expect all still names the other nine
    assert "MISSING" not in problems
    every = "\n".join(load_study(sweep, expect="all").problems)
    for name in set(EXPECTED) - {"baseline", "excitation_1.5", "switch_fee_2"}:
        assert f"MISSING configuration {name}" in every
    if launcher == "local":
        assert "FAILED job 2_switch_fee_2_seed0 (switch_fee_2, seed 0)" in problems
        assert "2_switch_fee_2_seed0" in written["table.md"].read_text()
    else:
        assert "MISSING configuration switch_fee_2" in every


def test_resume_auto_lets_a_multirun_span_sessions(tmp_path):
    """``resume=auto`` with a fixed sweep folder: a stopped job continues from its checkpoint,
    a finished job is skipped (its files untouched), a new job starts."""
    sweep = tmp_path / "sweep"
    budget = [o for o in BUDGET if not o.startswith("collector.total_transitions")]
    args = [*_config_args(tmp_path), "--multirun", "experiment=sensitivity",
            "sensitivity=baseline", "resume=auto", *budget, "collector.total_transitions=128",
            f"hydra.sweep.dir={sweep}"]
    job = sweep / "0_baseline_seed0"
    first = _train([*args, "stop_after_transitions=64"])
    assert first.returncode == 0, first.stdout[-3000:] + first.stderr[-3000:]
    info = json.loads((job / "run_info.json").read_text())
    assert info["status"] == "stopped" and info["transitions"] == 64
    assert not (job / "summary.json").exists()
    second = _train(args)
    assert second.returncode == 0, second.stdout[-3000:] + second.stderr[-3000:]
    info = json.loads((job / "run_info.json").read_text())
    assert info["status"] == "finished" and info["transitions"] == 128
    assert [h["transitions"] for h in info["dev_history"]] == [0, 64, 128]
    assert len(list((job / ".hydra").glob("resume-*"))) == 1  # the first start's .hydra kept
    assert "resuming after 64 transitions" in (job / "train.log").read_text()
    summary = (job / "summary.json").read_bytes()
    third = _train(args)
    assert third.returncode == 0, third.stdout[-3000:] + third.stderr[-3000:]
    assert "has finished; skipped" in (job / "train.log").read_text()
    assert (job / "summary.json").read_bytes() == summary
    assert json.loads((job / "run_info.json").read_text())["status"] == "finished"
