"""The sensitivity study (docs/model.md sections 3 and 8, table 2) from the run folders of a
multirun.

:func:`load_study` finds the job folders under a multirun folder (``python -m oversight_rl.train
--multirun experiment=sensitivity`` or ``experiment=seeds``), identifies each job's
configuration from its composed config (the three multipliers ``env.params.excitation_scale``,
``human_cost_scale`` and ``switch_fee_scale``, mapped to the 11 labels of
:data:`CONFIGURATIONS`; the ``sensitivity=`` choice of ``.hydra/overrides.yaml`` is checked
against them) and its training seed, and reads its ``summary.json`` with
:func:`oversight_rl.evaluation.summary.read_summary`; it computes the paired contrasts and the
between-seed statistics. :func:`oversight_rl.analysis.study_report.write_study` writes

* ``table.md`` / ``table.csv``: table 2, for each configuration and start Human time (%),
  conditional effort, switches, incidents, burst (%), terminal quality and objective with 90%
  intervals, then the paired contrast of each configuration against the baseline;
* ``contrasts.csv``: those contrasts: per-path differences on common noise (same evaluation seed
  and path ids) from each job's ``final_records.pt``, paths invalid in either run excluded,
  :func:`oversight_rl.evaluation.stats.paired_difference`;
* ``seeds.md`` / ``seeds.csv`` when a configuration ran with several training seeds: beside each
  run's evaluation interval, the between-seed mean, standard deviation and 90% t-interval of
  the objective and of Human time for each start;
* ``figures/sensitivity.png``: one panel per measure, configurations on the x axis, AI and
  Human starts side by side, 90% error bars (and the paired objective contrast).

A failed job (a folder without ``summary.json``), an invalid run, a job whose records cannot be
paired, and each of the 11 configurations absent from a sensitivity study are *problems*: named
in the tables and in :attr:`Study.problems`, never left out silently.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import torch
from omegaconf import OmegaConf

from oversight_rl.evaluation.stats import paired_difference
from oversight_rl.evaluation.summary import read_summary
from oversight_rl.physics.configurations import (
    BASELINE,
    CONFIGURATIONS,
    MULTIPLIERS,
    SYMBOLS,
    configuration_label,
    label_of,
)
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.regimes import STARTS
from oversight_rl.runs.record import RunRecord

START_LABELS = {"ai_start": "AI start", "human_start": "Human start"}

# table 2's measures: summary key, column title
MEASURES = (
    ("human_time_pct", "Human time (%)"),
    ("conditional_effort", "cond. effort"),
    ("switches", "switches"),
    ("incidents", "incidents"),
    ("burst_pct", "burst (%)"),
    ("terminal_quality", "X_T"),
    ("objective", "objective"),
)
# the paired contrasts: per-path measures (conditional effort is a pooled ratio, not a path
# mean, and has no paired path difference)
CONTRASTS = (
    ("objective", "objective"),
    ("human_time_pct", "Human time (pp)"),
    ("switches", "switches"),
    ("incidents", "incidents"),
    ("burst_pct", "burst (pp)"),
    ("terminal_quality", "X_T"),
)
SEED_MEASURES = (("objective", "objective"), ("human_time_pct", "Human time (%)"))

# settings that may differ between the jobs of one study without changing their results
_IGNORED = re.compile(
    r"^(seed|resume|stop_after_transitions|checkpoint_interval|log_episodes|progress|threads|kernel_threads|"
    r"eval\.progress|logger\..*|report\..*|env\.params\.("
    + "|".join(MULTIPLIERS)
    + r"))$"
)


@dataclass
class Job:
    """One job folder of the study."""

    name: str  # the folder, relative to the study folder
    folder: Path
    configuration: str | None = None  # label (None: no composed config to read)
    multipliers: tuple[float, float, float] | None = None
    choice: str | None = None  # the sensitivity= option the job was launched with
    seed: int | None = None
    eval_seed: int | None = None
    horizon: float = ModelParams().horizon
    status: str = "ok"  # ok, failed, invalid, unknown
    message: str = ""
    summary: dict | None = None
    settings: dict = field(default_factory=dict)
    experiment: str | None = None
    wall_s: float | None = None  # wall time of the run's last attempt (run_info.json)
    transitions: int | None = None
    record_unreadable: bool = False  # run_info.json is there but not a run's record

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def describe(self) -> str:
        seed = f", seed {self.seed}" if self.seed is not None else ""
        return f"{self.name} ({self.configuration or 'unknown configuration'}{seed})"

    def records(self) -> dict[str, dict[str, torch.Tensor]]:
        """The per-path records ``{start: {key: tensor}}`` of ``final_records.pt``."""
        path = self.folder / "final_records.pt"
        if not path.is_file():
            raise ValueError(f"{self.name} has no final_records.pt (per-path records)")
        return torch.load(path, map_location="cpu", weights_only=True)


@dataclass
class Study:
    """The jobs of a multirun folder, what was expected of it and what went wrong."""

    root: Path
    jobs: list[Job]
    expected: list[str]  # configurations expected (the 11 for a sensitivity study)
    problems: list[str]
    notes: list[str]

    @property
    def configurations(self) -> list[str]:
        """Expected configurations first (table 2's order), then any others found."""
        found = [j.configuration for j in self.jobs if j.configuration]
        order = list(self.expected) + [c for c in CONFIGURATIONS if c in found]
        order += sorted(c for c in found if c not in CONFIGURATIONS)
        return list(dict.fromkeys(order))

    def ok_jobs(self, configuration: str | None = None) -> list[Job]:
        jobs = [j for j in self.jobs if j.ok]
        if configuration is not None:
            jobs = [j for j in jobs if j.configuration == configuration]
        return sorted(jobs, key=lambda j: (j.seed if j.seed is not None else -1, j.name))

    def missing(self) -> list[str]:
        """Expected configurations without any job folder."""
        found = {j.configuration for j in self.jobs}
        return [c for c in self.expected if c not in found]


# ---------------------------------------------------------------------------------- reading
def _natural(path: Path) -> list:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name)]


def _is_job(folder: Path) -> bool:
    return any(
        (folder / f).is_file() for f in (".hydra/config.yaml", "config.yaml", "summary.json")
    )


def find_job_folders(root: Path) -> list[Path]:
    """Job folders under ``root`` (``root`` itself if it is one), in job-number order.

    A job folder holds ``.hydra/config.yaml``, ``config.yaml`` or ``summary.json``; hidden
    folders (``.submitit``, ``.hydra``) are not searched.
    """
    root = Path(root)
    if _is_job(root):
        return [root]
    found = []
    for sub in sorted((p for p in root.iterdir() if p.is_dir()), key=_natural):
        if not sub.name.startswith("."):
            found += find_job_folders(sub)
    return found


def _flatten(node, prefix: str = "") -> dict:
    if isinstance(node, dict):
        out = {}
        for k, v in node.items():
            out.update(_flatten(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: node}


def _choice(folder: Path) -> tuple[str | None, str | None]:
    """The ``sensitivity`` and ``experiment`` options the job was launched with, if known."""
    sensitivity = experiment = None
    hydra_file = folder / ".hydra" / "hydra.yaml"
    if hydra_file.is_file():
        choices = OmegaConf.load(hydra_file).hydra.runtime.get("choices", {}) or {}
        sensitivity, experiment = choices.get("sensitivity"), choices.get("experiment")
    overrides = folder / ".hydra" / "overrides.yaml"
    if overrides.is_file():
        for line in OmegaConf.to_container(OmegaConf.load(overrides)) or []:
            key, _, value = str(line).lstrip("+~").partition("=")
            if key == "sensitivity":
                sensitivity = value
            elif key == "experiment":
                experiment = value
    return sensitivity, experiment


def read_job(folder: Path, root: Path) -> Job:
    """A job folder's configuration, seed and summary (its status says what is wrong)."""
    folder = Path(folder)
    name = folder.relative_to(root).as_posix() if folder != root else folder.name
    job = Job(name=name, folder=folder)
    job.choice, job.experiment = _choice(folder)
    for config in (folder / "config.yaml", folder / ".hydra" / "config.yaml"):
        if config.is_file():
            cfg = OmegaConf.to_container(OmegaConf.load(config), resolve=False)
            params = (cfg.get("env") or {}).get("params") or {}
            job.multipliers = tuple(float(params.get(m, 1.0)) for m in MULTIPLIERS)
            job.configuration = label_of(job.multipliers)
            job.seed = cfg.get("seed")
            job.eval_seed = (cfg.get("eval") or {}).get("seed")
            job.horizon = float(params.get("horizon", job.horizon))
            job.settings = {
                k: v for k, v in _flatten(cfg).items() if not _IGNORED.match(k)
            }
            break
    if job.configuration is None:
        job.configuration = job.choice  # best guess; the job is reported as failed anyway
    elif job.choice and job.choice in CONFIGURATIONS and job.choice != job.configuration:
        job.message = (
            f"launched as sensitivity={job.choice} but its multipliers "
            f"{dict(zip(SYMBOLS, job.multipliers))} are those of {job.configuration}"
        )
    try:
        record = RunRecord.read(folder, "study")
    except ValueError as err:  # the job is still tabled (a problem): its run time is unknown
        job.message = f"run_info.json unreadable ({err}); its run time is unknown"
        job.record_unreadable = True
        record = None
    if record is not None:
        job.wall_s, job.transitions = (record.fields.get("wall_time_s"),
                                       record.fields.get("transitions"))
    if not (folder / "summary.json").is_file():
        job.status = "failed"
        log_files = sorted(p.name for p in folder.glob("*.log"))
        where = f" (see {', '.join(log_files)})" if log_files else ""
        job.message = f"no summary.json: the job did not finish{where}"
        return job
    try:
        job.summary = read_summary(folder, name)
    except ValueError as err:
        job.status = "invalid" if "invalid run" in str(err) else "failed"
        job.message = str(err)
        return job
    if job.configuration is None:
        job.status, job.message = "unknown", "no config.yaml: its configuration is unknown"
    return job


def _is_sensitivity_study(root: Path, jobs: list[Job]) -> bool:
    multirun = root / "multirun.yaml"
    if multirun.is_file():
        params = OmegaConf.load(multirun).get("hydra", {}).get("sweeper", {}).get("params") or {}
        if "sensitivity" in params or "+sensitivity" in params:
            return True
    return any(j.experiment == "sensitivity" for j in jobs)


def _swept_configurations(root: Path) -> list[str] | None:
    """The configurations that the multirun's command line chose (``sensitivity=a,b``), None
    if it chose none (the preset's sweep, all 11, or no sensitivity study)."""
    multirun = root / "multirun.yaml"
    if not multirun.is_file():
        return None
    task = OmegaConf.load(multirun).get("hydra", {}).get("overrides", {}).get("task") or []
    for override in task:
        key, _, value = str(override).partition("=")
        if key.lstrip("+") == "sensitivity" and value:
            names = value.removeprefix("choice(").removesuffix(")").split(",")
            return [n.strip() for n in names if n.strip() in CONFIGURATIONS] or None
    return None


def load_study(root: Path | str, expect: str = "auto") -> Study:
    """Read every job of a multirun folder.

    Args:
        root: the multirun folder (``hydra.sweep.dir``), or any folder above job folders.
        expect: which configurations must be present: ``"all"`` the 11, ``"found"`` those
            found, ``"auto"`` those that the multirun's command line chose
            (``sensitivity=baseline,excitation_1.5``), else the 11 when the folder is a
            sensitivity study (its sweep ran ``experiment=sensitivity`` or swept
            ``sensitivity``), else those found.

    Raises:
        ValueError: if ``root`` is not a folder, is one run's folder or holds no job folder.
    """
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f"study: {root} is not a folder")
    if _is_job(root):
        raise ValueError(
            f"study: {root} is one run's folder, not a multirun folder; allowed: the folder of "
            "a multirun (hydra.sweep.dir, e.g. outputs/multirun/train/<date>) or one above its "
            "job folders"
        )
    if expect not in ("auto", "all", "found"):
        raise ValueError(f"expect={expect!r} is unknown; allowed: auto, all, found")
    folders = find_job_folders(root)
    if not folders:
        raise ValueError(f"study: {root} holds no job folder (no summary.json, no config.yaml)")
    jobs = [read_job(f, root) for f in folders]
    swept = _swept_configurations(root)
    if expect == "all":
        expected = list(CONFIGURATIONS)
    elif expect == "auto" and swept is not None:  # the sweep asked for these on its command line
        expected = swept
    elif expect == "auto" and _is_sensitivity_study(root, jobs):
        expected = list(CONFIGURATIONS)
    else:
        expected = []
    problems, notes = [], []
    for job in jobs:
        if not job.ok:
            problems.append(f"{job.status.upper()} job {job.describe()}: {job.message}")
        elif job.record_unreadable:  # tabled, but its folder was changed or cut short
            problems.append(f"UNREADABLE record of job {job.describe()}: {job.message}")
        elif job.message:
            notes.append(f"{job.describe()}: {job.message}")
    study = Study(root, jobs, expected, problems, notes)
    for configuration in study.missing():
        problems.append(f"MISSING configuration {configuration}: no job folder in {root}")
    seen: dict[tuple, str] = {}
    for job in study.ok_jobs():
        key = (job.configuration, job.seed)
        if key in seen:
            notes.append(
                f"{job.name} repeats {seen[key]} ({job.configuration}, seed {job.seed}); "
                "the between-seed statistics use the first"
            )
        seen.setdefault(key, job.name)
    ok = study.ok_jobs()
    if ok:
        reference = ok[0].settings
        differ = sorted(
            {k for j in ok[1:] for k in reference.keys() | j.settings.keys()
             if reference.get(k) != j.settings.get(k)}
        )
        if differ:
            notes.append(
                "the jobs differ in settings other than the multipliers and the training seed: "
                + ", ".join(differ)
            )
    return study


# ---------------------------------------------------------------------------------- contrasts
def _path_values(records: dict[str, torch.Tensor], key: str, horizon: float) -> torch.Tensor:
    if key == "human_time_pct":
        return 100.0 * records["human_time"].double() / horizon
    if key == "burst_pct":
        return 100.0 * records["burst"].double()
    return records[key].double()


def contrast(job: Job, base: Job) -> dict[str, dict]:
    """Paired path differences ``job - base`` of :data:`CONTRASTS` for each start both have.

    Returns:
        ``{start: {"n_paths": int, measure: interval dict}}``.

    Raises:
        ValueError: if the two runs were not evaluated on the same common-noise paths.
    """
    if job.eval_seed != base.eval_seed:
        raise ValueError(
            f"{job.name} was evaluated with eval.seed={job.eval_seed}, the baseline "
            f"{base.name} with {base.eval_seed}: no common noise"
        )
    mine, theirs = job.records(), base.records()
    out = {}
    for start in [s for s in STARTS if s in mine and s in theirs]:
        x, y = mine[start], theirs[start]
        n = x["objective"].shape[0]
        if y["objective"].shape[0] != n:
            raise ValueError(
                f"{job.name} has {n} paths from {start}, the baseline {base.name} "
                f"{y['objective'].shape[0]}: not the same paths"
            )
        invalid = torch.zeros(n, dtype=torch.bool)
        for r in (x, y):
            if "invalid" in r:
                invalid |= r["invalid"].bool()
        valid = ~invalid
        if int(valid.sum()) == 0:
            raise ValueError(f"{job.name} vs {base.name}: no path valid in both from {start}")
        row = {"n_paths": int(valid.sum())}
        for key, _ in CONTRASTS:
            row[key] = paired_difference(
                _path_values(x, key, job.horizon)[valid], _path_values(y, key, base.horizon)[valid]
            )
        out[start] = row
    return out


def contrasts(study: Study) -> list[dict]:
    """The paired contrast of every valid non-baseline job with the baseline job of the same
    training seed (else the first valid baseline job); failures become problems."""
    bases = study.ok_jobs(BASELINE)
    rows = []
    if not bases:
        if any(j.configuration != BASELINE for j in study.ok_jobs()):
            study.problems.append(
                "NO BASELINE: no valid baseline run, so no paired contrast was computed"
            )
        return rows
    for job in study.ok_jobs():
        if job.configuration == BASELINE:
            continue
        base = next((b for b in bases if b.seed == job.seed), bases[0])
        try:
            result = contrast(job, base)
        except (ValueError, RuntimeError, OSError) as err:
            study.problems.append(f"NOT PAIRED job {job.describe()}: {err}")
            rows.append({"job": job, "base": base, "error": str(err)})
            continue
        rows.append({"job": job, "base": base, "starts": result})
    return rows


# ---------------------------------------------------------------------------------- seeds
def between_seeds(values: Sequence[float], level: float = 0.90) -> dict[str, float]:
    """Mean, standard deviation (ddof=1) and two-sided ``level`` t-interval of per-seed values.

    Examples:
        >>> round(between_seeds([1.0, 2.0, 3.0])["ci_high"], 4)
        3.6859
    """
    from scipy.stats import t as student_t

    x = torch.tensor([float(v) for v in values], dtype=torch.float64)
    n = x.numel()
    mean = x.mean().item()
    if n < 2:
        return {"mean": mean, "sd": math.nan, "ci_low": math.nan, "ci_high": math.nan, "n": n}
    sd = x.std(correction=1).item()
    half = float(student_t.ppf(0.5 + level / 2, n - 1)) * sd / math.sqrt(n)
    return {"mean": mean, "sd": sd, "ci_low": mean - half, "ci_high": mean + half, "n": n}


def seed_rows(study: Study) -> list[dict]:
    """For each configuration run with at least two training seeds, each start and each of
    :data:`SEED_MEASURES`: the per-seed evaluation intervals and the between-seed statistics."""
    rows = []
    for configuration in study.configurations:
        per_seed: dict[int, Job] = {}
        for job in study.ok_jobs(configuration):
            per_seed.setdefault(job.seed, job)
        if len(per_seed) < 2:
            continue
        for start in STARTS:
            jobs = [j for j in per_seed.values() if start in j.summary]
            if not jobs:
                continue
            for key, title in SEED_MEASURES:
                evals = {j.seed: j.summary[start][key] for j in jobs}
                rows.append({
                    "configuration": configuration,
                    "start": start,
                    "measure": key,
                    "title": title,
                    "evaluations": evals,
                    "between": between_seeds([e["mean"] for e in evals.values()]),
                })
    return rows


# ---------------------------------------------------------------------------------- output


__all__ = [
    "BASELINE",
    "CONFIGURATIONS",
    "Job",
    "Study",
    "between_seeds",
    "configuration_label",
    "contrast",
    "contrasts",
    "find_job_folders",
    "label_of",
    "load_study",
    "seed_rows",
]
