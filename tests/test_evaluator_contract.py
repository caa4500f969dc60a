"""The evaluator's contract (docs/model.md section 8): common noise across starts and policies,
and a committed report reproduced by ``evaluate checkpoint=``.

* Path ``i`` of each start draws the same noise: the simulator's per-microstep draws (the
  Box-Muller pair of the Brownian increments of ``X`` and ``R``, the incident and switch
  candidate uniforms) and the per-candidate draws (time, acceptance, mark) are recorded at
  :class:`~oversight_rl.physics.noise.CommonNoise` while :meth:`Evaluator.run` runs, and compared
  row by row between the AI-start and Human-start paths.
* A start's paths are the same whether it is evaluated alone or beside the other start, and
  two policies evaluated by one :class:`Evaluator` (pure AI included, which runs one start
  only) draw the same noise.
* ``evaluate checkpoint=outputs/reports/hawkes_ppo/best.pt`` reproduces the committed
  ``summary.json``, and a 16-path check reproduces numbers pinned once (2026-12-20, on the
  2-core AMD EPYC that reproduced the committed report bit for bit). Both compare to 1e-6
  relative, not bit for bit: across CPUs the same evaluation differs by about 1e-10 in the
  objective and up to 1e-7 in the terminal quality (outputs/reports/cross_cpu), while a single
  different discrete event (an incident, a switch) moves a 16-path mean by more than 1e-3
  relative.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_module

import oversight_rl.evaluation.evaluator as evaluator_module
from oversight_rl.envs.factory import EnvSpec
from oversight_rl.evaluate import evaluate
from oversight_rl.evaluation.baselines import ConstantPolicy, PureAIPolicy
from oversight_rl.evaluation.evaluator import Evaluator
from oversight_rl.physics.noise import CommonNoise
from oversight_rl.physics.regimes import STARTS

REPORT = Path(__file__).resolve().parents[1] / "outputs" / "reports" / "hawkes_ppo"
PATHS = 8
SWITCHING = ConstantPolicy(0.4, 0.5, 1.0)  # switches often, so the two starts diverge
OTHER = ConstantPolicy(0.7, 0.2, 3.0)
RTOL, ATOL = 1e-6, 1e-9  # across CPUs (module docstring)


@pytest.fixture(autouse=True)
def _one_thread():
    """One torch thread, as the commands' default ``threads=1`` (restored after each test)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture
def evaluator(recommender):
    return Evaluator(EnvSpec(recommender=recommender), paths=PATHS, seed=7, progress=False)


@pytest.fixture
def noise(monkeypatch):
    """Records every draw of the simulator's noise and every env the evaluator builds."""
    log: dict[str, list] = {"microstep": [], "candidate": [], "envs": []}
    microstep_hashes = CommonNoise.microstep_hashes
    candidate_hashes = CommonNoise.candidate_hashes
    make_env = evaluator_module.make_env

    def record_microstep(self, keys, first_microstep, count):
        out = microstep_hashes(self, keys, first_microstep, count)
        log["microstep"].append(out.clone())  # [count, paths, draws]
        return out

    def record_candidate(self, keys, row):
        out = candidate_hashes(self, keys, row)
        log["candidate"].append((keys.clone(), row.clone(), out.clone()))
        return out

    def record_env(*args, **kwargs):
        env = make_env(*args, **kwargs)
        log["envs"].append(env)
        return env

    monkeypatch.setattr(CommonNoise, "microstep_hashes", record_microstep)
    monkeypatch.setattr(CommonNoise, "candidate_hashes", record_candidate)
    monkeypatch.setattr(evaluator_module, "make_env", record_env)
    return log


def _drawn(log: dict) -> tuple[torch.Tensor, torch.Tensor, list]:
    """The draws of the one run just recorded: the per-microstep hashes
    ``[decisions, microsteps, paths, draws]``, the env's assigned start per path, and the
    candidates; the log is emptied."""
    (env,) = log["envs"]
    hashes = torch.stack(log["microstep"])
    starts = env.base_env.initial_regime.clone()
    candidates = list(log["candidate"])
    for entries in log.values():
        entries.clear()
    return hashes, starts, candidates


def _rows(starts: torch.Tensor, start: str) -> torch.Tensor:
    return (starts == STARTS[start]).nonzero().squeeze(1)


def test_path_i_of_each_start_draws_the_same_noise(evaluator, noise):
    records = evaluator.run(SWITCHING)
    hashes, starts, candidates = _drawn(noise)
    ai, human = _rows(starts, "ai_start"), _rows(starts, "human_start")
    assert len(ai) == len(human) == PATHS
    assert hashes.shape[0] == evaluator.params.decisions_per_episode
    # Brownian increments, incident and switch candidate uniforms: path i against path i
    assert torch.equal(hashes[:, :, ai], hashes[:, :, human])
    assert not torch.equal(hashes[:, :, ai[0]], hashes[:, :, ai[1]])  # paths differ
    # each incident candidate (path key, episode microstep, channel, slot) is drawn for path i
    # of both starts, with the same time, acceptance and mark
    drawn = Counter()
    for keys, row, out in candidates:
        drawn.update(zip(keys.tolist(), row.tolist(), map(tuple, out.tolist())))
    assert drawn and set(drawn.values()) == {2}
    # the starts ran differently on that common noise
    assert not torch.equal(records["ai_start"]["human_time"], records["human_start"]["human_time"])


def test_a_start_has_the_same_paths_alone_and_beside_the_other_start(evaluator):
    both = evaluator.run(SWITCHING)
    for start in STARTS:
        alone = evaluator.run(SWITCHING, starts=[start])[start]
        for key in ("incidents", "switches", "invalid"):  # the discrete events: exactly
            assert torch.equal(alone[key], both[start][key]), (start, key)
        for key in ("objective", "terminal_quality", "qv", "human_time", "human_effort"):
            torch.testing.assert_close(alone[key], both[start][key], rtol=1e-5, atol=1e-6,
                                       msg=f"{start} {key}")


def test_two_policies_evaluated_by_one_evaluator_draw_the_same_noise(evaluator, noise):
    evaluator.run(SWITCHING)
    first, starts, first_candidates = _drawn(noise)
    evaluator.run(OTHER)
    second, other_starts, second_candidates = _drawn(noise)
    assert torch.equal(starts, other_starts) and torch.equal(first, second)
    assert Counter(_candidate_rows(first_candidates)) == Counter(_candidate_rows(second_candidates))
    # pure AI runs the AI start only: its paths are the AI-start paths of the others
    evaluator.run(PureAIPolicy())
    pure_ai, ai_only, _ = _drawn(noise)
    assert bool((ai_only == STARTS["ai_start"]).all())
    assert torch.equal(pure_ai, first[:, :, _rows(starts, "ai_start")])


def _candidate_rows(candidates: list) -> list[tuple]:
    return [entry for keys, row, out in candidates
            for entry in zip(keys.tolist(), row.tolist(), map(tuple, out.tolist()))]


# ------------------------------------------------------------------ the committed report
def _evaluate_checkpoint(tmp_path: Path, overrides: list[str]) -> dict:
    with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
        cfg = compose(config_name="evaluate", overrides=[
            f"checkpoint={REPORT / 'best.pt'}", "eval.progress=false", "threads=1", *overrides,
        ])
    evaluate(cfg, tmp_path / "run")
    return json.loads((tmp_path / "run" / "summary.json").read_text())


def _assert_numbers_close(got, expected, where: str = "") -> None:
    """Every number of ``expected`` (nested dicts) is in ``got``, to RTOL relative."""
    if isinstance(expected, dict):
        for key, value in expected.items():
            assert key in got, f"{where}{key} missing"
            _assert_numbers_close(got[key], value, f"{where}{key}.")
    elif isinstance(expected, bool) or not isinstance(expected, (int, float)):
        assert got == expected, f"{where}: {got!r} != {expected!r}"
    else:
        assert got == pytest.approx(expected, rel=RTOL, abs=ATOL), (
            f"{where}: {got!r} != {expected!r}"
        )


# 16 paths per start, seed 2024 (the report's paths 0 to 15), means of each statistic
SMALL_CHECK = {
    "status": {"valid": True, "invalid_paths": 0, "paths": 32},
    "ai_start": {
        "objective": {"mean": -91.33916471971634, "se": 2.867705608247795},
        "terminal_quality": {"mean": 1.3432370517402887},
        "volatility": {"mean": 0.5958981655260154},
        "human_time_pct": {"mean": 36.523435334675014},
        "conditional_effort": {"mean": 0.9366284547688665},
        "switches": {"mean": 1.5},
        "incidents": {"mean": 5.5},
        "burst_pct": {"mean": 43.75},
        "invalid_paths": 0,
        "n_paths": 16,
    },
    "human_start": {
        "objective": {"mean": -93.64928396261627, "se": 2.704178788194571},
        "terminal_quality": {"mean": 1.4567052437923849},
        "volatility": {"mean": 0.594015642830536},
        "human_time_pct": {"mean": 52.92968436260708},
        "conditional_effort": {"mean": 0.7504364026791223},
        "switches": {"mean": 2.375},
        "incidents": {"mean": 5.5},
        "burst_pct": {"mean": 43.75},
        "invalid_paths": 0,
        "n_paths": 16,
    },
}


def test_evaluate_checkpoint_reproduces_the_committed_report_on_16_paths(tmp_path):
    summary = _evaluate_checkpoint(tmp_path, ["eval.paths=16"])
    _assert_numbers_close(summary, SMALL_CHECK)


def test_evaluate_checkpoint_reproduces_the_committed_report(tmp_path):
    """The report's own command: 4,096 common-noise paths per start, seed 2024 (a few seconds
    alone on the reference machine)."""
    committed = json.loads((REPORT / "summary.json").read_text())
    committed.pop("configuration")  # written by training's report, not by evaluate
    _assert_numbers_close(_evaluate_checkpoint(tmp_path, []), committed)
