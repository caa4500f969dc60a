"""The mutants of the mutation check (issue 33): one deliberate bug each, of the kinds that a
statistic's or a learner's test must catch (a quantile, a sign, a transpose, an end, a clamp,
a tie, a pairing, a terminal mask, a next regime, a target network, a metric's averaging, a
run-folder mark).

Each mutant replaces ``old`` (which must occur exactly once in ``path``) by ``new``; ``tests``
are the pytest arguments run against it first (the relevant tests), ``wide`` the larger set a
survivor is then run against. Data only: importing this module does nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass

PINNED = "tests/test_statistics_pinned.py"
TARGETS = "tests/test_learner_targets.py"
MARKS = "tests/test_run_marks.py"
CAL = "tests/test_calibration.py"
CAL_FAST = [f"{CAL}::test_the_log_likelihood_is_the_direct_double_sum",
            (f"{CAL}::test_the_kernel_weights_are_the_simulators_refit_and_their_gradient_is_its_"
            "derivative"),
            f"{CAL}::test_a_simulated_log_gives_back_its_parameters_within_their_standard_errors",
            f"{CAL}::test_the_bootstrap_t_interval_covers_where_the_wald_interval_does_not"]
STATS = "tests/test_stats.py"
MAPS_FAST = ["tests/test_maps.py::test_the_map_of_a_constant_policy_is_constant",
             ("tests/test_maps.py::test_the_thresholds_of_a_policy_built_to_switch_at_known_loads_"
             "are_those_loads")]
STUDY = "tests/test_study.py::test_aggregator_reproduces_hand_computed_statistics"
OFF = "tests/test_off_policy.py"
CT = "tests/test_ct_ddpg.py"
PPO = "tests/test_ppo_algorithm.py"
RUNS_FAST = ["tests/test_runs.py::test_a_folder_that_holds_a_run_is_refused_and_left_as_it_was",
             "tests/test_runs.py::test_a_refused_start_leaves_another_runs_hydra_files_alone"]


@dataclass(frozen=True)
class Mutant:
    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]
    wide: tuple[str, ...]
    what: str


FIT = "oversight_rl/calibration/fit.py"
LIK = "oversight_rl/calibration/likelihood.py"
GOF = "oversight_rl/calibration/goodness.py"
BOOT = "oversight_rl/calibration/bootstrap.py"
PROF = "oversight_rl/calibration/profile.py"
ST = "oversight_rl/evaluation/stats.py"
EV = "oversight_rl/evaluation/evaluator.py"
MP = "oversight_rl/analysis/maps.py"
SF = "oversight_rl/analysis/shortfall.py"
SY = "oversight_rl/analysis/study.py"
RF = "oversight_rl/runs/folder.py"
OP = "oversight_rl/algorithms/off_policy.py"
SAC = "oversight_rl/algorithms/sac.py"
DD = "oversight_rl/algorithms/ddpg.py"
CTL = "oversight_rl/algorithms/ct_ddpg_loss.py"
CTA = "oversight_rl/algorithms/ct_ddpg.py"
PP = "oversight_rl/algorithms/ppo.py"

_CAL = (PINNED, *CAL_FAST)
_CALW = (CAL, STATS)
_ST = (PINNED, STATS)
_MP = (PINNED, *MAPS_FAST)
_MPW = ("tests/test_maps.py",)
_LRN = (TARGETS,)
_LRNW = (OFF, CT, PPO, "tests/test_learner_contract.py")

MUTANTS = [
    # ------------------------------------------------------------------ calibration: fit
    Mutant("wald_one_sided_quantile", FIT,
           "z = float(stats.norm.ppf(0.5 + level / 2))\n    lower",
           "z = float(stats.norm.ppf(level))\n    lower", _CAL, _CALW,
           "Wald intervals with Phi^-1(level) instead of Phi^-1((1 + level) / 2)"),
    Mutant("branching_one_sided_quantile", FIT,
           "z = float(stats.norm.ppf(0.5 + level / 2))\n    free",
           "z = float(stats.norm.ppf(level))\n    free", _CAL, _CALW,
           "branching-ratio intervals with the one-sided quantile"),
    Mutant("covariance_diagonal_only", FIT,
           "covariance[np.ix_(free, free)] = np.linalg.inv(sub)",
           "covariance[np.ix_(free, free)] = np.diag(1.0 / np.diag(sub))", _CAL, _CALW,
           "covariance as the inverse of the information's diagonal"),
    Mutant("wald_no_lower_clamp", FIT,
           "Interval(value, se, max(value - z * se, lower[i]), value + z * se)",
           "Interval(value, se, value - z * se, value + z * se)", _CAL, _CALW,
           "Wald lower end not clamped at the parameter's bound"),
    Mutant("wald_clamp_both_ends", FIT,
           "Interval(value, se, max(value - z * se, lower[i]), value + z * se)",
           "Interval(value, se, max(value - z * se, lower[i]), value + z * se"
           " - min(value - z * se - lower[i], 0.0))", _CAL, _CALW,
           "Wald upper end shifted by the lower clamp (a symmetric clipped interval)"),
    Mutant("branching_diagonal_variance", FIT,
           "var = float(grad @ np.where(np.isnan(covariance), 0.0, covariance) @ grad)",
           "var = float(grad**2 @ np.nan_to_num(np.diag(covariance)))", _CAL, _CALW,
           "delta method on the covariance's diagonal only"),
    Mutant("spectral_radius_transpose_product", FIT,
           "a[0, 1] * a[1, 0])", "a[0, 1] * a[0, 1])", _CAL, _CALW,
           "spectral radius with A_SA^2 instead of A_SA A_AS"),
    Mutant("power_law_integral", FIT,
           "spectral_radius(a) / (rho * (beta - 1.0))", "spectral_radius(a) / (rho * beta)",
           _CAL, _CALW, "power law's integral 1 / (rho beta) instead of 1 / (rho (beta - 1))"),
    Mutant("mixture_integral", LIK,
           "(w / torch.as_tensor(self.rates, dtype=torch.float64)).sum()",
           "(w * torch.as_tensor(self.rates, dtype=torch.float64)).sum()", _CAL, _CALW,
           "mixture integral sum w_k beta_k instead of sum w_k / beta_k"),
    # ------------------------------------------------------------------ likelihood, goodness
    Mutant("intensity_transpose", LIK,
           "(a[self.types] * excitation)", "(a.T[self.types] * excitation)", _CAL, _CALW,
           "intensity with A^T (row = triggering type)"),
    Mutant("compensator_transpose", LIK,
           "(a * excited[None, :]).sum()", "(a * excited[:, None]).sum()", _CAL, _CALW,
           "total compensator with A^T"),
    Mutant("compensator_at_incidents_transpose", LIK,
           "self.times[:, None] + excited @ a.T", "self.times[:, None] + excited @ a", _CAL,
           _CALW, "time-rescaling compensators at the incidents with A instead of A^T"),
    Mutant("compensator_at_ends_transpose", LIK,
           "self.horizons[:, None] + excited @ a.T", "self.horizons[:, None] + excited @ a",
           _CAL, _CALW, "time-rescaling compensators at the stream ends with A^T"),
    Mutant("rescaling_streams_not_end_to_end", GOF,
           "offsets = np.concatenate([[0.0], np.cumsum(at_ends[:-1, i])])",
           "offsets = np.zeros(len(at_ends))", _CAL, _CALW,
           "rescaled streams overlaid instead of laid end to end"),
    Mutant("rescaling_survival_not_cdf", GOF,
           "u = -np.expm1(-np.diff(rescaled, prepend=0.0))",
           "u = np.exp(-np.diff(rescaled, prepend=0.0))", _CAL, _CALW,
           "u = exp(-gap) instead of 1 - exp(-gap)"),
    # ------------------------------------------------------------------ bootstrap, profile
    Mutant("bootstrap_t_not_reflected", BOOT,
           "return value - t[-k] * se, value - t[k - 1] * se",
           "return value + t[k - 1] * se, value + t[-k] * se", _CAL, _CALW,
           "bootstrap-t ends not crossed (percentile-t without the reflection)"),
    Mutant("bootstrap_t_one_sided_k", BOOT,
           "(1.0 - level) / 2.0 + 1e-9", "(1.0 - level) + 1e-9", _CAL, _CALW,
           "k = floor((B + 1)(1 - level)) (one-sided)"),
    Mutant("bootstrap_t_keeps_bad_ses", BOOT,
           "finite = np.isfinite(values) & np.isfinite(ses) & (ses > 0)",
           "finite = np.isfinite(values)", _CAL, _CALW,
           "fits without a finite positive standard error kept"),
    Mutant("bootstrap_p_value_strict", BOOT,
           "s[name] >= value", "s[name] > value", _CAL, _CALW,
           "bootstrap p-value counts ties as less extreme"),
    Mutant("profile_two_sided_quantile", PROF,
           "quantile = float(stats.chi2.ppf(level, 1))",
           "quantile = float(stats.chi2.ppf(0.5 + level / 2, 1))", _CAL, _CALW,
           "profile threshold chi2 at (1 + level) / 2"),
    Mutant("profile_no_factor_two", PROF,
           "return 2.0 * (top - best) - quantile, x", "return (top - best) - quantile, x",
           _CAL, _CALW, "log-likelihood drop instead of the deviance"),
    Mutant("profile_open_to_infinity", PROF,
           "ends.append(inner[0] if edge is not None else direction * np.inf)",
           "ends.append(direction * np.inf)", _CAL, _CALW,
           "an end open up to the bound reported as infinite"),
    # ------------------------------------------------------------------ reported statistics
    Mutant("z90_one_sided", ST,
           "Z90 = 1.6448536269514722", "Z90 = 1.2815515655446004", _ST, (STATS,),
           "the evaluator's 90% intervals with Phi^-1(0.9)"),
    Mutant("mean_interval_ddof0", ST,
           "se = x.std(correction=1).item() / math.sqrt(n) if n > 1 else math.nan\n    return",
           "se = x.std(correction=0).item() / math.sqrt(n) if n > 1 else math.nan\n    return",
           _ST, (STATS,), "normal interval with the ddof=0 standard deviation"),
    Mutant("paired_difference_sign", ST,
           "return mean_interval(x - y, z)", "return mean_interval(y - x, z)", _ST, (STATS,),
           "paired difference y - x"),
    Mutant("ratio_influence_unscaled", ST,
           "psi = (numer - ratio * denom) / denom.mean()", "psi = numer - ratio * denom",
           _ST, (STATS,), "influence function not divided by mean(T_H)"),
    Mutant("wilson_centre_is_p", ST,
           "centre = (p + z2n / 2) / (1 + z2n)", "centre = p", _ST, (STATS,),
           "Wilson interval centred on the sample proportion"),
    Mutant("paired_contrast_one_sided_validity", EV,
           'valid = ~(first[start]["invalid"] | second[start]["invalid"])',
           'valid = ~first[start]["invalid"]', (PINNED, "tests/test_evaluation.py"),
           ("tests/test_evaluation.py",), "paths invalid under the second policy kept"),
    # ------------------------------------------------------------------ maps, shortfall
    Mutant("load_bin_ties_up", MP,
           "return torch.bucketize(total_intensity, edges)",
           "return torch.bucketize(total_intensity, edges, right=True)", _MP, _MPW,
           "a load on a bin edge goes to the upper bin"),
    Mutant("likely_switch_at_threshold", MP,
           "return self.controls[..., 2] > self.config.threshold",
           "return self.controls[..., 2] >= self.config.threshold", _MP, _MPW,
           "nu = ln 2 / h counted as a likely switch"),
    Mutant("hand_back_smallest", MP,
           'hand = torch.where(human, k, NONE).amax(1)\n        return {"take_back": '
           'torch.where(take == big, NONE, take), "hand_back": hand}',
           'hand = torch.where(human, k, big).amin(1)\n        return {"take_back": '
           'torch.where(take == big, NONE, take), "hand_back": torch.where(hand == big, NONE, '
           'hand)}', _MP, _MPW, "hand-back at the smallest likely load"),
    Mutant("take_back_largest", MP,
           "take = torch.where(ai, k, big).amin(1)",
           "take = torch.where(ai, k, -1).amax(1)\n        take = torch.where(take < 0, big, take)",
           _MP, _MPW, "take-back at the largest likely load"),
    Mutant("rule_summary_none_on_grid", MP,
           "torch.where(take == NONE, top, take)", "torch.where(take == NONE, top - 1, take)",
           _MP, _MPW, "a take-back beyond the grid counted as its last load"),
    Mutant("shortfall_sign", SF,
           'difference = mine[start]["objective"] - theirs[start]["objective"]',
           'difference = theirs[start]["objective"] - mine[start]["objective"]', _MP, _MPW,
           "shortfall reference minus policy"),
    Mutant("shortfall_validity_one_sided", SF,
           'valid = ~(mine[start]["invalid"] | theirs[start]["invalid"])',
           'valid = ~mine[start]["invalid"]', _MP, _MPW,
           "paths invalid under the reference kept"),
    Mutant("worst_time_last_not_first", SF,
           "worse = differ & (k > self.worst_load)", "worse = differ & (k >= self.worst_load)",
           _MP, _MPW, "the worst load's time is its last disagreement, not its first"),
    Mutant("contribution_bin_mean", SF,
           '"contribution": float(self.difference[sel].sum()) / n',
           '"contribution": float(self.difference[sel].sum()) / max(count, 1)', _MP, _MPW,
           "a bin's contribution as its own mean"),
    Mutant("shortfall_bin_at_least", SF,
           "else self.worst_load == k", "else self.worst_load >= k", _MP, _MPW,
           "a bin holds the paths at or above its load"),
    # ------------------------------------------------------------------ study
    Mutant("study_last_repeat", SY,
           "per_seed.setdefault(job.seed, job)", "per_seed[job.seed] = job", (PINNED, STUDY),
           ("tests/test_study.py",), "the between-seed statistics take the last repeat"),
    Mutant("study_baseline_ignores_seed", SY,
           "base = next((b for b in bases if b.seed == job.seed), bases[0])",
           "base = bases[0]", (PINNED, STUDY), ("tests/test_study.py",),
           "every contrast against the first baseline"),
    Mutant("study_contrast_sign", SY,
           "_path_values(x, key, job.horizon)[valid], _path_values(y, key, base.horizon)[valid]",
           "_path_values(y, key, base.horizon)[valid], _path_values(x, key, job.horizon)[valid]",
           (PINNED, STUDY), ("tests/test_study.py",), "contrast baseline minus job"),
    Mutant("between_seeds_normal_quantile", SY,
           "half = float(student_t.ppf(0.5 + level / 2, n - 1)) * sd / math.sqrt(n)",
           "half = 1.6448536269514722 * sd / math.sqrt(n)", (PINNED, STUDY),
           ("tests/test_study.py",), "between-seed interval with z instead of t"),
    # ------------------------------------------------------------------ run folder
    Mutant("marks_without_run_info", RF,
           'RUN_MARKS = ("run_info.json", "summary.json", "checkpoints", ".hydra")',
           'RUN_MARKS = ("summary.json", "checkpoints", ".hydra")', (MARKS, *RUNS_FAST),
           ("tests/test_runs.py",), "a folder with only run_info.json is free"),
    Mutant("marks_without_hydra", RF,
           'RUN_MARKS = ("run_info.json", "summary.json", "checkpoints", ".hydra")',
           'RUN_MARKS = ("run_info.json", "summary.json", "checkpoints")', (MARKS, *RUNS_FAST),
           ("tests/test_runs.py",), "a folder with only .hydra is free"),
    Mutant("marks_files_only", RF,
           "(Path(folder) / mark).exists()", "(Path(folder) / mark).is_file()",
           (MARKS, *RUNS_FAST), ("tests/test_runs.py",), "a mark that is a folder not seen"),
    # ------------------------------------------------------------------ learners
    Mutant("sac_terminated_zeroed", SAC,
           "out = self.loss(batch)\n        self.alpha_optim",
           'batch.set(("next", "terminated"), torch.zeros_like(batch.get(("next", '
           '"terminated"))))\n        out = self.loss(batch)\n        self.alpha_optim',
           _LRN, _LRNW, "SAC's batch loses its terminal flags on the way into the loss"),
    Mutant("sac_online_critic_target", SAC,
           "delay_qvalue=True,", "delay_qvalue=False,", _LRN, _LRNW,
           "SAC's critic target from the online critics"),
    Mutant("ddpg_online_critic_target", DD,
           "delay_value=True,", "delay_value=False,", _LRN, _LRNW,
           "DDPG's target with the online critic"),
    Mutant("ddpg_online_actor_target", DD,
           "delay_actor=True,", "delay_actor=False,", _LRN, _LRNW,
           "DDPG's target with the online actor"),
    Mutant("ddpg_metrics_summed", DD,
           "float(out[k].detach().mean())", "float(out[k].detach().sum())", _LRN, _LRNW,
           "DDPG's per-row metrics logged as sums"),
    Mutant("replay_next_regime_is_current", OP,
           "return rollout.select(*self.replay_keys).reshape(-1)",
           'data = rollout.select(*self.replay_keys).reshape(-1)\n        return '
           'data.set(("next", "regime"), data.get("regime").clone())', _LRN, _LRNW,
           "the replay stores the current regime as the next one"),
    Mutant("update_metrics_not_averaged", OP,
           "metrics.update({k: v / n for k, v in sums.items()})",
           "metrics.update({k: v / steps for k, v in sums.items()})", _LRN, _LRNW,
           "off-policy metrics summed over the round's updates"),
    Mutant("polyak_one_minus_tau", OP,
           "SoftUpdate(self.loss, tau=c.tau)", "SoftUpdate(self.loss, tau=1 - c.tau)", _LRN,
           _LRNW, "Polyak update with 1 - tau"),
    Mutant("value_check_swapped", OP,
           "values[:, k].mean(), rewards[:, k].mean(),",
           "rewards[:, k].mean(), values[:, k].mean(),", _LRN, _LRNW,
           "the value check's value and reward swapped"),
    Mutant("ct_target_current_regime", CTL,
           "end.select(keys.observation, keys.regime), self.target_value_network_params",
           "end.select(keys.observation).set(keys.regime, tensordict.get(keys.regime)[segments,"
           " lengths - 1]), self.target_value_network_params", _LRN, _LRNW,
           "CT-DDPG's bootstrap through the last decision's own regime"),
    Mutant("ct_online_bootstrap", CTL,
           "keys.regime), self.target_value_network_params",
           "keys.regime), self.value_network_params", _LRN, _LRNW,
           "CT-DDPG's bootstrap from the online value network"),
    Mutant("ct_no_value_target", CTL,
           'self.convert_to_functional(value_network, "value_network", '
           "create_target_params=True)",
           'self.convert_to_functional(value_network, "value_network", '
           "create_target_params=False)", _LRN, _LRNW,
           "CT-DDPG without a target value network"),
    Mutant("ct_terminated_zeroed", CTA,
           "out = self.loss(batch)\n        if self.updates",
           'batch.set(("next", "terminated"), torch.zeros_like(batch.get(("next", '
           '"terminated"))))\n        out = self.loss(batch)\n        if self.updates',
           _LRN, _LRNW, "CT-DDPG's segments lose their terminal flags on the way into the loss"),
    Mutant("ppo_terminated_zeroed", PP,
           "with torch.no_grad():\n            self.loss.value_estimator(rollout)",
           'rollout.set(("next", "terminated"), torch.zeros_like(rollout.get(("next", '
           '"terminated"))))\n        with torch.no_grad():\n            '
           "self.loss.value_estimator(rollout)", _LRN, _LRNW,
           "PPO's GAE bootstraps past the terminal"),
    Mutant("ppo_metrics_per_epoch", PP,
           "metrics = {k: v / steps for k, v in sums.items()}",
           "metrics = {k: v / c.epochs for k, v in sums.items()}", _LRN, _LRNW,
           "PPO's metrics divided by the epochs, not the minibatch steps"),
    Mutant("ppo_advantage_mean_standardised", PP,
           "advantage_mean=float(raw.mean()),",
           'advantage_mean=float(rollout.get("advantage").mean()),', _LRN, _LRNW,
           "PPO logs the standardised advantage's mean"),
]
