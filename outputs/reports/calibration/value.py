"""The value of calibration (issue 24, item 4): in the excitation x1.5 world, Hawkes-PPO trained on
the parameters fitted from a realistic log, against the committed Hawkes-PPO trained on the true
parameters (outputs/reports/sensitivity/runs/4_excitation_1.5_seed0: the paper budget, training
seed 0), both evaluated in the true world on the same common-noise paths; the paired difference
is the regret that estimation error costs, in the objective's units.

    python outputs/reports/calibration/value.py log --streams 200     # value/log_200.csv
    python -m oversight_rl.calibrate data=outputs/reports/calibration/value/log_200.csv \\
        calibration.microstep=0.01 hydra.run.dir=outputs/reports/calibration/value/calibration_200
    python -m oversight_rl.train \\
        --config-dir outputs/reports/calibration/value/calibration_200/conf \\
        env=calibrated seed=0 progress=false eval.progress=false \\
        hydra.run.dir=<a training folder>
    python outputs/reports/calibration/value.py compare --fitted <that training folder> \\
        --streams 200

The log is simulated in the true world under the validation's supervision schedule (study.py);
``calibration.microstep=0.01`` fits the simulator's exact discretised likelihood, so that the
fitted world differs from the true one by estimation error only. ``compare`` writes
``value/value_<streams>.json`` and ``value/value_<streams>.md``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
VALUE = HERE / "value"
TRUE_POLICY = HERE.parent / "sensitivity" / "runs" / "4_excitation_1.5_seed0"
SCALE = 1.5
LOG_SEED = 24_000  # the seed of the "team's" log (one draw, fixed before any training)
EVAL_PATHS, EVAL_SEED = 4096, 2024  # the sensitivity study's final evaluation


def log(args) -> None:
    import torch

    from oversight_rl.calibration.log import write_log
    from oversight_rl.calibration.simulate import Schedule, simulate_log
    from oversight_rl.physics import ModelParams

    torch.set_num_threads(1)
    incidents, invalid = simulate_log(ModelParams(excitation_scale=SCALE), Schedule(),
                                      args.streams, LOG_SEED + args.streams)
    path = write_log(VALUE / f"log_{args.streams}.csv", incidents)
    print(f"{path}: {incidents.describe()} ({invalid} invalid episodes left out)")


def compare(args) -> None:
    import torch

    from oversight_rl.envs.factory import EnvSpec
    from oversight_rl.evaluation.evaluator import Evaluator, paired_contrast
    from oversight_rl.physics import ModelParams
    from oversight_rl.training.checkpoint import load_policy

    torch.set_num_threads(1)
    spec = EnvSpec(ModelParams(excitation_scale=SCALE))  # the true world, float32 as trained
    evaluator = Evaluator(spec, paths=EVAL_PATHS, seed=EVAL_SEED, progress=False)
    policies = {"true": load_policy(TRUE_POLICY / "best.pt", "Hawkes-PPO (true parameters)"),
                "fitted": load_policy(Path(args.fitted), "Hawkes-PPO (fitted parameters)")}
    records = {k: evaluator.run(p) for k, p in policies.items()}
    summaries = {k: evaluator.summarise(r) for k, r in records.items()}
    regret = paired_contrast(records["true"], records["fitted"])
    calibration = json.loads((VALUE / f"calibration_{args.streams}" / "summary.json").read_text())
    out = {"world": f"excitation_scale={SCALE}", "eval": {"paths": EVAL_PATHS, "seed": EVAL_SEED},
           "log": calibration["log"], "fitted": {k: v["value"] for k, v in
                                                 calibration["estimates"].items()},
           "true_policy": str(TRUE_POLICY.relative_to(HERE.parent.parent.parent)),
           "fitted_policy": str(args.fitted),
           "objective": {k: {s: v[s]["objective"] for s in v} for k, v in summaries.items()},
           "regret_true_minus_fitted": regret}
    (VALUE / f"value_{args.streams}.json").write_text(json.dumps(out, indent=2) + "\n")
    lines = [(f"In the excitation x{SCALE} world, {EVAL_PATHS} common-noise paths per start "
             f"(seed {EVAL_SEED}); the fitted policy was trained on the parameters fitted from "
             f"{calibration['log']['streams']} streams."), "",
             ("| start | true-parameter policy | fitted-parameter policy | regret (true - fitted, "
             "paired) |"), "|---|---|---|---|"]
    for start, diff in regret.items():
        a, b = (summaries[k][start]["objective"] for k in ("true", "fitted"))
        lines.append(f"| {start} | {a['mean']:.3f} [{a['ci_low']:.3f}, {a['ci_high']:.3f}] | "
                     f"{b['mean']:.3f} [{b['ci_low']:.3f}, {b['ci_high']:.3f}] | "
                     f"{diff['mean']:+.3f} [{diff['ci_low']:+.3f}, {diff['ci_high']:+.3f}] |")
    (VALUE / f"value_{args.streams}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("stage", choices=["log", "compare"])
    parser.add_argument("--streams", type=int, default=200)
    parser.add_argument("--fitted", help="the training run folder of the fitted-parameter policy")
    args = parser.parse_args()
    {"log": log, "compare": compare}[args.stage](args)


if __name__ == "__main__":
    main()
