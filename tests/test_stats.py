"""Tests of the reported statistics (docs/model.md section 8)."""

import json
import math
import warnings

import pytest
import torch

from oversight_rl.evaluation.stats import (
    REWARD_COMPONENTS,
    Z90,
    BurstTracker,
    burst_indicator,
    format_table,
    mean_interval,
    paired_difference,
    percent_interval,
    ratio_interval,
    summarise,
    wilson_interval,
)

SUMMARY_KEYS = {
    "objective",
    "terminal_quality",
    "volatility",
    "human_time_pct",
    "conditional_effort",
    "switches",
    "incidents",
    "burst_pct",
    "reward_components",
    "invalid_paths",
    "n_paths",
}


def _gen(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def _coverage_tolerance(reps: int) -> float:
    return 3 * math.sqrt(0.9 * 0.1 / reps)  # 3 binomial standard errors at the nominal 0.9


def test_z90_is_the_normal_quantile():
    assert Z90 == pytest.approx(
        torch.distributions.Normal(0.0, 1.0).icdf(torch.tensor(0.95)).item()
    )
    assert round(Z90, 5) == 1.64485


def test_mean_interval_values():
    x = torch.tensor([1.0, 2.0, 4.0, 7.0])
    out = mean_interval(x)
    se = x.double().std().item() / 2
    assert out["mean"] == pytest.approx(3.5)
    assert out["se"] == pytest.approx(se)
    assert out["ci_low"] == pytest.approx(3.5 - Z90 * se)
    assert out["ci_high"] == pytest.approx(3.5 + Z90 * se)
    assert all(type(v) is float for v in out.values())


def test_mean_interval_single_path_has_nan_spread():
    out = mean_interval(torch.tensor([2.5]))
    assert out["mean"] == 2.5
    assert all(math.isnan(out[k]) for k in ("se", "ci_low", "ci_high"))


def test_mean_interval_rejects_empty():
    with pytest.raises(ValueError):
        mean_interval(torch.zeros(0))


def test_mean_interval_coverage():
    reps, n, mu = 2000, 50, 1.5
    samples = mu + 2.0 * torch.randn(reps, n, generator=_gen(1), dtype=torch.float64)
    hits = 0
    for row in samples:
        out = mean_interval(row)
        hits += out["ci_low"] <= mu <= out["ci_high"]
    # the z interval with n = 50 covers about 0.894 (t-quantile effect), well inside the band
    assert abs(hits / reps - 0.9) < _coverage_tolerance(reps)


def _effort_data(n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    g = _gen(seed)
    t_h = 8.0 * torch.rand(n, generator=g, dtype=torch.float64)
    t_h[torch.rand(n, generator=g) < 0.2] = 0.0  # some paths never in Human mode
    e_h = t_h * (0.4 + 0.3 * torch.rand(n, generator=g, dtype=torch.float64))
    return e_h, t_h


def test_ratio_interval_matches_delta_method_and_bootstrap():
    e_h, t_h = _effort_data(400, seed=2)
    out = ratio_interval(e_h, t_h)
    ratio = (e_h.sum() / t_h.sum()).item()
    assert out["mean"] == pytest.approx(ratio)

    # delta method for mean(E) / mean(T)
    n = e_h.numel()
    cov = torch.cov(torch.stack([e_h, t_h]))
    var = (cov[0, 0] - 2 * ratio * cov[0, 1] + ratio**2 * cov[1, 1]) / t_h.mean() ** 2 / n
    assert out["se"] == pytest.approx(var.sqrt().item(), rel=1e-10)

    idx = torch.randint(0, n, (4000, n), generator=_gen(3))
    boot = e_h[idx].sum(dim=1) / t_h[idx].sum(dim=1)
    assert out["se"] == pytest.approx(boot.std().item(), rel=0.1)
    assert out["ci_high"] - out["ci_low"] == pytest.approx(2 * Z90 * out["se"])


def test_ratio_interval_coverage():
    reps, n = 1000, 100
    e_all, t_all = _effort_data(reps * n, seed=4)
    truth = 0.55  # E[E_H] / E[T_H] with e uniform on [0.4, 0.7] independent of T_H
    hits = 0
    for e_h, t_h in zip(e_all.view(reps, n), t_all.view(reps, n)):
        out = ratio_interval(e_h, t_h)
        hits += out["ci_low"] <= truth <= out["ci_high"]
    assert abs(hits / reps - 0.9) < _coverage_tolerance(reps)


def test_ratio_interval_without_human_time_is_nan():
    out = ratio_interval(torch.zeros(5), torch.zeros(5))
    assert all(math.isnan(v) for v in out.values())


def test_percent_interval_is_scaled_mean():
    t_h = torch.tensor([0.0, 2.0, 4.0, 8.0])
    out = percent_interval(t_h, total=8.0)
    assert out["mean"] == pytest.approx(100 * t_h.sum().item() / (4 * 8.0))
    assert out["se"] == pytest.approx(100 / 8.0 * mean_interval(t_h)["se"])


def test_wilson_interval_hand_values():
    three = torch.tensor([True] * 3 + [False] * 7)
    out = wilson_interval(three, scale=1.0)
    assert out["mean"] == pytest.approx(0.3)
    assert out["ci_low"] == pytest.approx(0.1268766, abs=1e-6)
    assert out["ci_high"] == pytest.approx(0.5583002, abs=1e-6)

    zero = wilson_interval(torch.zeros(10, dtype=torch.bool))  # percent by default
    assert zero["mean"] == 0.0
    assert zero["ci_low"] == 0.0
    assert zero["ci_high"] == pytest.approx(100 * Z90**2 / (10 + Z90**2))  # = 21.294%

    full = wilson_interval(torch.ones(10, dtype=torch.bool))
    assert full["ci_high"] == 100.0
    assert full["ci_low"] == pytest.approx(100 - zero["ci_high"])


def test_wilson_interval_coverage():
    reps, n, p = 2000, 40, 0.15
    draws = torch.rand(reps, n, generator=_gen(5)) < p
    hits = 0
    for row in draws:
        out = wilson_interval(row, scale=1.0)
        hits += out["ci_low"] <= p <= out["ci_high"]
    # Wilson coverage oscillates with n p; allow the same 3-SE band around 0.9 plus 0.02
    assert abs(hits / reps - 0.9) < _coverage_tolerance(reps) + 0.02


def test_paired_difference_is_mean_difference_and_narrower():
    g = _gen(6)
    common = torch.randn(300, generator=g, dtype=torch.float64)
    x = 1.0 + common + 0.3 * torch.randn(300, generator=g, dtype=torch.float64)
    y = 0.8 + common + 0.3 * torch.randn(300, generator=g, dtype=torch.float64)
    out = paired_difference(x, y)
    assert out["mean"] == pytest.approx((x.mean() - y.mean()).item())
    unpaired_se = math.sqrt(mean_interval(x)["se"] ** 2 + mean_interval(y)["se"] ** 2)
    assert out["se"] < 0.5 * unpaired_se
    assert out["ci_high"] - out["ci_low"] == pytest.approx(2 * Z90 * out["se"])


def test_paired_difference_rejects_different_paths():
    with pytest.raises(ValueError):
        paired_difference(torch.zeros(5), torch.zeros(6))


def test_burst_indicator_hand_cases():
    inf = math.inf
    times = torch.tensor(
        [
            [0.25, 0.75, 1.25, inf],  # spread exactly 1.0: closed window, a burst
            [0.0, 0.5, 1.0 + 2**-20, inf],  # just over 1.0
            [3.0, 0.1, 3.5, 3.9],  # unsorted: 3.0, 3.5, 3.9 is a burst
            [0.1, 0.2, inf, inf],  # two incidents are never a burst
            [0.1, 0.2, 0.3, 0.4],  # the masked fourth slot does not count
        ],
        dtype=torch.float64,
    )
    mask = torch.isfinite(times)
    mask[4, 2:] = False
    expected = [True, False, True, False, False]
    assert burst_indicator(times, mask).tolist() == expected
    assert burst_indicator(times, mask.sum(dim=1)).tolist() == expected  # per-path counts
    rows = [t[m].tolist() for t, m in zip(times, mask)]
    assert burst_indicator(rows).tolist() == expected
    assert burst_indicator(rows, window=0.1).tolist() == [False] * 5
    assert burst_indicator([[], [0.0, 0.1]]).tolist() == [False, False]


def test_burst_tracker_equals_batch():
    g = _gen(7)
    n, intervals, width, m = 400, 32, 0.25, 6
    rate = 0.08 * torch.rand(n, 1, generator=g)  # per-path slot occupancy: calm to turbulent
    tracker = BurstTracker(n)
    all_times, all_masks = [], []
    for k in range(intervals):
        times = k * width + width * torch.rand(n, m, generator=g, dtype=torch.float64)
        mask = torch.rand(n, m, generator=g) < rate
        tracker.update(times, mask)
        all_times.append(times)
        all_masks.append(mask)
    batch = burst_indicator(torch.cat(all_times, dim=1), torch.cat(all_masks, dim=1))
    assert 0.1 < batch.float().mean() < 0.9  # the data exercise both outcomes
    assert torch.equal(tracker.burst, batch)
    last = torch.cat(all_times, dim=1).masked_fill(~torch.cat(all_masks, dim=1), -math.inf)
    assert torch.equal(tracker.last_two, last.sort(dim=1).values[:, -2:])


def test_burst_tracker_rejects_time_going_back():
    tracker = BurstTracker(1)
    tracker.update(torch.tensor([[0.5]]), torch.tensor([[True]]))
    with pytest.raises(ValueError):
        tracker.update(torch.tensor([[0.4]]), torch.tensor([[True]]))


def _records(n: int, seed: int = 8) -> dict[str, torch.Tensor]:
    g = _gen(seed)
    comps = torch.randn(n, len(REWARD_COMPONENTS), generator=g, dtype=torch.float64)
    human_time = 8.0 * torch.rand(n, generator=g, dtype=torch.float64)
    return {
        "objective": comps.sum(dim=1),
        "terminal_quality": torch.randn(n, generator=g),
        "volatility": torch.rand(n, generator=g),
        "human_time": human_time,
        "human_effort": 0.5 * human_time,
        "switches": torch.randint(0, 5, (n,), generator=g),
        "incidents": torch.randint(0, 10, (n,), generator=g),
        "burst": torch.rand(n, generator=g) < 0.3,
        "reward_components": comps,
        "invalid": torch.zeros(n, dtype=torch.bool),
    }


def test_summarise_schema_and_values():
    rec = _records(200)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning when every path is valid
        out = summarise(rec, horizon=8.0)
    assert set(out) == SUMMARY_KEYS
    assert list(out["reward_components"]) == list(REWARD_COMPONENTS)
    assert out["n_paths"] == 200 and out["invalid_paths"] == 0
    assert out["objective"] == mean_interval(rec["objective"])
    assert out["human_time_pct"] == percent_interval(rec["human_time"], 8.0)
    assert out["conditional_effort"]["mean"] == pytest.approx(0.5)
    assert out["burst_pct"] == wilson_interval(rec["burst"], scale=100.0)
    for key in SUMMARY_KEYS - {"reward_components", "invalid_paths", "n_paths"}:
        assert {"mean", "ci_low", "ci_high"} <= set(out[key])
    json.dumps(out)


def test_summarise_excludes_invalid_paths():
    rec = _records(100)
    bad = torch.zeros(100, dtype=torch.bool)
    bad[[3, 10, 50, 77, 99]] = True
    rec["invalid"] = bad
    for value in rec.values():
        if value.is_floating_point():
            value[bad] = math.nan  # anything that leaks from an invalid path shows up as nan
    with pytest.warns(RuntimeWarning, match="5 of 100"):
        out = summarise(rec, horizon=8.0)
    assert out["n_paths"] == 95 and out["invalid_paths"] == 5
    clean = summarise({k: v[~bad] for k, v in rec.items()}, horizon=8.0)
    assert {**out, "invalid_paths": 0} == clean

    valid = torch.ones(100, dtype=torch.bool)
    valid[0] = False
    with pytest.warns(RuntimeWarning, match="6 of 100"):  # valid_mask adds to records["invalid"]
        out = summarise(rec, horizon=8.0, valid_mask=valid)
    assert out["n_paths"] == 94


def test_summarise_all_invalid_raises():
    rec = _records(10)
    rec["invalid"][:] = True
    with pytest.raises(ValueError, match="all 10 paths are invalid"):
        summarise(rec, horizon=8.0)


def test_summarise_pure_ai_has_nan_conditional_effort():
    rec = _records(20)
    rec["human_time"].zero_()
    rec["human_effort"].zero_()
    out = summarise(rec, horizon=8.0)
    assert out["human_time_pct"]["mean"] == 0.0
    assert math.isnan(out["conditional_effort"]["mean"])


def test_format_table_contains_labels():
    pure_ai = _records(20)
    pure_ai["human_time"].zero_()
    summaries = {
        "Hawkes-PPO / AI start": summarise(_records(30, seed=9), horizon=8.0),
        "Pure AI / Human start": summarise(pure_ai, horizon=8.0),
    }
    for markdown in (False, True):
        table = format_table(summaries, markdown=markdown)
        lines = table.splitlines()
        assert len(lines) == (4 if markdown else 3)
        for text in ["Hawkes-PPO / AI start", "Pure AI / Human start", "Human time %", "burst %"]:
            assert text in table
        assert "n/a [n/a, n/a]" in lines[-1]  # conditional effort without Human time
    assert all(
        line.startswith("| ") for line in format_table(summaries, markdown=True).splitlines()
    )
    assert len({len(line) for line in format_table(summaries).splitlines()}) == 1  # fixed width
