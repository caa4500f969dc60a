"""Take-back and hand-back thresholds across the sensitivity study's configurations.

    python outputs/reports/maps/sensitivity.py            # from the repository root

Reads each configuration's committed Hawkes-PPO policy (``outputs/reports/sensitivity/runs/
<job>/best.pt``, its parameters from the run's ``config.yaml``) and the oracles solved for the
baseline (``outputs/reports/oracle``) and for the configurations under ``oracles/<config>/``
of this folder, draws their delegation maps on the default grid (``MapConfig()``) and writes

* ``sensitivity/thresholds.csv``: every configuration, method, ``t`` and ``X`` with the
  take-back and hand-back thresholds;
* ``sensitivity/summary.csv`` and ``summary.md``: their means over the grid (a threshold
  beyond the grid counted one step beyond it) beside the study's Human time;
* ``sensitivity/take_back.png``, ``hand_back.png``: the thresholds against ``X``, a row per
  factor (excitation, human cost, switch fee), a column per time; Hawkes-PPO solid, oracle
  dashed.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import torch
from omegaconf import OmegaConf

from oversight_rl.analysis.map_figures import plot_thresholds
from oversight_rl.analysis.maps import MapConfig, delegation_map, rule_summary
from oversight_rl.common.checks import structured
from oversight_rl.common.files import write_csv
from oversight_rl.dgm.checkpoint import load_oracle
from oversight_rl.envs.factory import EnvConfig, EnvSpec
from oversight_rl.physics.configurations import CONFIGURATIONS, configuration_label
from oversight_rl.training.checkpoint import load_policy

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
RUNS = ROOT / "outputs" / "reports" / "sensitivity" / "runs"
OUT = HERE / "sensitivity"
FACTORS = {  # figure row -> (label, configurations in order)
    "excitation s_A": ("s_A", ["excitation_0.5", "baseline", "excitation_1.5"]),
    "human cost s_c": ("s_c", ["human_cost_0.75", "baseline", "human_cost_1.25"]),
    "switch fee s_K": ("s_K", ["switch_fee_0.5", "baseline", "switch_fee_2"]),
}


def human_time() -> dict[tuple[str, str], str]:
    """The study's Human time (%) per configuration and start, as printed in its table."""
    with (ROOT / "outputs" / "reports" / "sensitivity" / "table.csv").open() as f:
        return {(r["configuration"], r["start"]): r["human_time_pct_mean"]
                for r in csv.DictReader(f)}


def main() -> int:
    torch.set_num_threads(1)
    grid = MapConfig()
    maps, rows, summary = {}, [], []
    for run in sorted(RUNS.iterdir(), key=lambda p: int(p.name.split("_")[0])):
        env = structured(EnvConfig, OmegaConf.load(run / "config.yaml").env, "env")
        spec = EnvSpec.from_config(env)
        label = configuration_label(spec.params)
        found = {"Hawkes-PPO": delegation_map(load_policy(run / "best.pt"), spec, grid)}
        oracle_dir = (ROOT / "outputs" / "reports" / "oracle" if label == "baseline"
                      else HERE / "oracles" / label)
        if (oracle_dir / "network.pt").is_file():
            found["Oracle"] = delegation_map(load_oracle(str(oracle_dir), spec.params), spec, grid)
        maps[label] = found
        for method, dmap in found.items():
            rule = dmap.rule()
            for i, t in enumerate(grid.times):
                for j, x in enumerate(grid.qualities):
                    rows.append({"configuration": label, "method": method, "t": t, "X": x,
                                 "take_back": int(rule["take_back"][i, j]),
                                 "hand_back": int(rule["hand_back"][i, j])})
            summary.append({"configuration": label, "method": method, **rule_summary(dmap)})
        print(label, {m: rule_summary(d) for m, d in found.items()}, flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    write_csv(OUT / "thresholds.csv", rows)
    hours = human_time()
    for row in summary:
        for start in ("ai_start", "human_start"):
            row[f"study Human time % ({start})"] = (hours.get((row["configuration"], start), "")
                                                   if row["method"] == "Hawkes-PPO" else "")
    write_csv(OUT / "summary.csv", summary)
    order = {c: i for i, c in enumerate(CONFIGURATIONS)}
    summary.sort(key=lambda r: (order.get(r["configuration"], 99), r["method"]))
    lines = [("| configuration | method | mean take-back k | share none | mean hand-back k | "
              "share none | Human time % (AI / Human start, study) |"),
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in summary:
        hours_cell = " / ".join(f"{float(v):.1f}" for v in (r["study Human time % (ai_start)"],
                                                           r["study Human time % (human_start)"])
                                if v != "")
        lines.append(f"| {r['configuration']} | {r['method']} | {r['take_back_mean']:.3f} | "
                     f"{r['take_back_none']:.3f} | {r['hand_back_mean']:.3f} | "
                     f"{r['hand_back_none']:.3f} | {hours_cell} |")
    (OUT / "summary.md").write_text("\n".join(lines) + "\n")
    for rule in ("take_back", "hand_back"):
        groups = {}
        for title, (symbol, configs) in FACTORS.items():
            entries = []
            for colour, config in enumerate(configs):
                value = CONFIGURATIONS[config][list(FACTORS).index(title)]
                for method, style in (("Hawkes-PPO", "-"), ("Oracle", "--")):
                    if method in maps.get(config, {}):
                        entries.append((f"{method}, {symbol} = {value:g}", maps[config][method],
                                        {"linestyle": style, "color": f"C{colour}"}))
            groups[title] = entries
        plot_thresholds(groups, rule, OUT / f"{rule}.png")
    print("wrote", OUT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
