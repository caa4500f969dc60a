"""Where the full-information learner's remaining gap to the oracle lies: by reward component
and by the time course of supervision, from each start.

    .venv/bin/python outputs/reports/gaps/full_gap.py   # from the repository root

The oracle, the full-information Hawkes-PPO and Hawkes-PPO on the 4,096 common-noise evaluation
paths per start of every report (eval.seed 2024, float32, eager, threads=1); nothing here is
chosen, it only describes committed policies. Writes beside this file:

* full_gap_components.csv / .md: per start and reward component, J_component(oracle) -
  J_component(method), paired path by path (90% intervals; positive: the method loses there);
* full_gap_timing.csv / .md: per method and start, the share of paths that switch at least
  once, the time of the first switch (hand-back from the Human start, take-over from the AI
  start; mean over the paths that switch, and its quartiles) and the Human time in the first
  and in the remaining time units;
* full_gap.png: the Human share of the paths against time, per start;
* full_gap_hybrid.md: the full-information learner with the oracle's controls under the Human
  in the first time unit (t < 1) and its own everywhere else, paired against the learner and
  the oracle: how much of the gap the first hand-back holds.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path

import matplotlib
import torch

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from oversight_rl.dgm.checkpoint import load_policy as load_solved_policy
from oversight_rl.envs.factory import EnvSpec
from oversight_rl.envs.policy import Policy
from oversight_rl.evaluation.evaluator import Evaluator, paired_contrast
from oversight_rl.evaluation.stats import mean_interval
from oversight_rl.physics.params import REWARD_COMPONENTS, ModelParams
from oversight_rl.physics.regimes import HUMAN
from oversight_rl.physics.threads import use_threads
from oversight_rl.training.checkpoint import load_policy

HERE = Path(__file__).resolve().parent
REPORTS = HERE.parent
SEED, PATHS = 2024, 4096
STARTS = ("ai_start", "human_start")


class Recording(Policy):
    """A policy that also keeps the regime of every path at every decision it is asked."""

    def __init__(self, policy: Policy) -> None:
        self.policy, self.name = policy, policy.label
        self.filters, self.observation = policy.filters, policy.observation
        self.regimes: list[torch.Tensor] = []

    def __call__(self, tensordict):
        self.regimes.append(tensordict.get("regime").reshape(-1).clone())
        return self.policy(tensordict)

    def run(self, observation: str) -> tuple[dict, dict[str, torch.Tensor]]:
        """Records and the regimes ``[paths, decisions]`` of each start."""
        spec = EnvSpec(ModelParams(), observation=observation)
        self.regimes = []
        out = Evaluator(spec, paths=PATHS, seed=SEED, filters=self.filters,
                        starts=list(STARTS), progress=False).run(self)
        both = torch.stack(self.regimes, dim=1)  # the evaluator's batch: the starts in order
        return out, {s: both[i * PATHS:(i + 1) * PATHS] for i, s in enumerate(STARTS)}


class EarlyHuman(Policy):
    """``early``'s controls under the Human while ``t < until``, ``late``'s everywhere else."""

    def __init__(self, early: Policy, late: Policy, until: float) -> None:
        self.early, self.late, self.until = early, late, until
        self.name, self.filters, self.observation = "hybrid", late.filters, late.observation

    def __call__(self, tensordict):
        mask = (tensordict.get("regime") == HUMAN) & (tensordict.get("t") < self.until)
        early = self.early(tensordict.clone()).get("action")
        out = self.late(tensordict)
        return out.set("action", torch.where(mask, early, out.get("action")))


def first_switch(regimes: torch.Tensor, delta: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Per path: whether the regime ever changes, and the time of the first change."""
    changed = regimes[:, 1:] != regimes[:, :1]
    any_change = changed.any(-1)
    index = torch.where(any_change, changed.float().argmax(-1) + 1, regimes.shape[1])
    return any_change, index.double() * delta


def main() -> None:
    use_threads(1, None)
    began = time.perf_counter()
    params = ModelParams()
    delta = params.decision_interval
    methods = {
        "Oracle": (load_solved_policy(REPORTS / "oracle"), "public"),
        "Hawkes-PPO (full observation)": (
            load_policy(REPORTS / "hawkes_ppo_full" / "best.pt",
                        name="Hawkes-PPO (full observation)"), "full"),
        "Hawkes-PPO": (load_policy(REPORTS / "hawkes_ppo" / "best.pt"), "public"),
    }
    records, regimes = {}, {}
    for label, (policy, observation) in methods.items():
        records[label], regimes[label] = Recording(policy).run(observation)
        print(f"{label}: {time.perf_counter() - began:.0f} s", flush=True)

    oracle = records["Oracle"]
    rows = []
    for label in list(methods)[1:]:
        for start in STARTS:
            a, b = oracle[start], records[label][start]
            valid = ~(a["invalid"] | b["invalid"])
            diff = a["reward_components"] - b["reward_components"]
            for k, name in enumerate([*REWARD_COMPONENTS, "objective"]):
                values = diff[:, k] if k < len(REWARD_COMPONENTS) else diff.sum(-1)
                stat = mean_interval(values[valid])
                rows.append({"method": label, "start": start, "component": name, **stat})
    with (HERE / "full_gap_components.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, ["method", "start", "component", "mean", "ci_low", "ci_high"])
        writer.writeheader()
        writer.writerows({k: r[k] for k in writer.fieldnames} for r in rows)
    lines = ["| component | " + " | ".join(f"oracle - {m}, {s.replace('_', ' ')}"
                                           for m in list(methods)[1:] for s in STARTS) + " |",
             "| --- |" + " --- |" * 4]
    for name in [*REWARD_COMPONENTS, "objective"]:
        cells = [r for m in list(methods)[1:] for s in STARTS for r in rows
                 if (r["method"], r["start"], r["component"]) == (m, s, name)]
        lines.append(f"| {name} | " + " | ".join(
            f"{r['mean']:+.3f} [{r['ci_low']:+.3f}, {r['ci_high']:+.3f}]" for r in cells) + " |")
    (HERE / "full_gap_components.md").write_text("\n".join(lines) + "\n")

    timing = []
    per_unit = round(1.0 / delta)
    for label in methods:
        for start in STARTS:
            r = regimes[label][start]
            switched, when = first_switch(r, delta)
            human = (r == HUMAN).double()
            t = when[switched]
            q = torch.quantile(t, torch.tensor([0.25, 0.5, 0.75], dtype=torch.float64)) \
                if t.numel() else torch.full((3,), float("nan"))
            timing.append({
                "method": label, "start": start,
                "switched_share": float(switched.double().mean()),
                "first_switch_mean": float(t.mean()) if t.numel() else float("nan"),
                "first_switch_q25": float(q[0]), "first_switch_q50": float(q[1]),
                "first_switch_q75": float(q[2]),
                "human_time_first_unit": float(human[:, :per_unit].sum(-1).mean() * delta),
                "human_time_rest": float(human[:, per_unit:].sum(-1).mean() * delta),
            })
    with (HERE / "full_gap_timing.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, list(timing[0]))
        writer.writeheader()
        writer.writerows(timing)
    lines = [("| method | start | paths that switch | first switch: mean (quartiles) | Human time "
              "in [0, 1) | Human time in [1, T) |"), "| --- | --- | --- | --- | --- | --- |"]
    for r in timing:
        lines.append(
            f"| {r['method']} | {r['start'].replace('_', ' ')} | {r['switched_share']:.1%} | "
            f"{r['first_switch_mean']:.2f} ({r['first_switch_q25']:.2f}, "
            f"{r['first_switch_q50']:.2f}, {r['first_switch_q75']:.2f}) | "
            f"{r['human_time_first_unit']:.3f} | {r['human_time_rest']:.3f} |")
    (HERE / "full_gap_timing.md").write_text("\n".join(lines) + "\n")

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, start in zip(axes, STARTS, strict=True):
        for label in methods:
            share = (regimes[label][start] == HUMAN).double().mean(0)
            ax.plot(torch.arange(share.numel()) * delta, share, label=label)
        ax.set(title=start.replace("_", " "), xlabel="time t (model time units)",
               ylabel="share of paths under the Human")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "full_gap.png", dpi=120)
    full, _ = methods["Hawkes-PPO (full observation)"]
    hybrid, _ = Recording(EarlyHuman(methods["Oracle"][0], full, 1.0)).run("full")
    lines = ["| contrast | AI start [90%] | Human start [90%] |", "| --- | --- | --- |"]
    for name, x, y in (("hybrid - full-information learner", hybrid,
                        records["Hawkes-PPO (full observation)"]),
                       ("oracle - hybrid", oracle, hybrid)):
        c = paired_contrast(x, y)
        lines.append(f"| {name} | " + " | ".join(
            f"{c[s]['mean']:+.3f} [{c[s]['ci_low']:+.3f}, {c[s]['ci_high']:+.3f}]"
            for s in STARTS) + " |")
    (HERE / "full_gap_hybrid.md").write_text("\n".join(lines) + "\n")
    print(f"wrote full_gap_components.*, full_gap_timing.*, full_gap.png, full_gap_hybrid.md "
          f"({time.perf_counter() - began:.0f} s)")


if __name__ == "__main__":
    main()
