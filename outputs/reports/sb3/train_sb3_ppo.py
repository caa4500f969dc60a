"""SB3 PPO on the batched adapter, evaluated by the project's Evaluator on common noise.

    python outputs/reports/sb3/train_sb3_ppo.py --transitions 2097152 --out outputs/reports/sb3/ppo

Trains ``PPO("MlpPolicy", VecNormalize(TurbulentOversightSB3VecEnv(1024), gamma=1),
n_steps=32, batch_size=4096, n_epochs=4, gamma=1, gae_lambda=0.95, seed=0)`` (SB3's default
networks, 64 x 64 tanh, and learning rate 3e-4; the project's rollout shape: 1,024 paths, the
first half starting Human, 32 decisions per rollout) for ``--transitions`` transitions with one
torch thread, then evaluates the deterministic policy (``SB3Policy``: the Gaussian's mean,
observations normalised by the frozen ``VecNormalize`` statistics) and the pure-AI benchmark on
the 4,096 common-noise paths per start of every report (evaluation seed 2024).

``--out`` receives what ``python -m oversight_rl.compare`` reads (``summary.json`` with the run
status, ``run_info.json`` with the method and the wall times, ``benchmarks.json`` with Pure AI),
``table.md`` (SB3 PPO beside Pure AI and the committed PPO and Hawkes-PPO reports), and the
trained model (``model.zip``, ``vecnormalize.pkl``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from oversight_rl.analysis.report import detail_table, method_table
from oversight_rl.common.files import write_json
from oversight_rl.envs import EnvSpec
from oversight_rl.envs.sb3 import SB3Policy, TurbulentOversightSB3VecEnv
from oversight_rl.evaluation import Evaluator, PureAIPolicy
from oversight_rl.evaluation.evaluator import paired_contrast
from oversight_rl.evaluation.stats import format_cell
from oversight_rl.evaluation.summary import read_summary, write_summary
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.recommender import NominalRecommender
from oversight_rl.runs.record import RunRecord, git_commit

REPORTS = Path(__file__).resolve().parents[1]
COMMITTED = {"Hawkes-PPO": REPORTS / "hawkes_ppo", "PPO": REPORTS / "ppo"}
SETTINGS = {"n_steps": 32, "batch_size": 4096, "n_epochs": 4, "gamma": 1.0, "gae_lambda": 0.95}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--transitions", type=int, required=True)
    parser.add_argument("--envs", type=int, default=1024)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-paths", type=int, default=4096)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    if args.out.exists():
        raise SystemExit(f"error: --out {args.out} exists; allowed: a new folder")
    torch.set_num_threads(1)
    params = ModelParams()
    spec = EnvSpec(params, recommender=NominalRecommender(params))

    env = VecNormalize(TurbulentOversightSB3VecEnv(args.envs, params, recommender=spec.recommender),
                       gamma=SETTINGS["gamma"])
    model = PPO("MlpPolicy", env, seed=args.seed, device="cpu", **SETTINGS)
    start = time.perf_counter()
    model.learn(args.transitions)
    train_seconds = time.perf_counter() - start
    env.training = False  # the normalisation frozen for the evaluation

    start = time.perf_counter()
    evaluator = Evaluator(spec, paths=args.eval_paths, seed=2024, progress=False)
    records = {"SB3 PPO": evaluator.run(SB3Policy(model, env)),
               "Pure AI": evaluator.run(PureAIPolicy())}
    summaries = {name: evaluator.summarise(r) for name, r in records.items()}
    contrast = paired_contrast(records["SB3 PPO"], records["Pure AI"])["ai_start"]
    eval_seconds = time.perf_counter() - start

    args.out.mkdir(parents=True)
    model.save(args.out / "model.zip")
    env.save(str(args.out / "vecnormalize.pkl"))
    status = write_summary(args.out, summaries["SB3 PPO"], 0.0, method="SB3 PPO",
                           configuration="baseline", commit=git_commit())
    write_json(args.out / "benchmarks.json", {"Pure AI": summaries["Pure AI"]})
    RunRecord.new(
        args.out, args.seed, method="SB3 PPO", status="finished", run_status=status,
        transitions=model.num_timesteps, train_seconds=train_seconds, eval_seconds=eval_seconds,
        settings={"envs": args.envs, "eval_paths": args.eval_paths, "eval_seed": 2024, **SETTINGS},
    ).write()
    table_methods = {"SB3 PPO": summaries["SB3 PPO"], "Pure AI": summaries["Pure AI"]}
    table_methods |= {name: read_summary(folder) for name, folder in COMMITTED.items()}
    table = "\n".join([
        "# SB3 PPO on the batched adapter", "",
        (f"{model.num_timesteps:,} transitions ({args.envs:,} paths, seed {args.seed}) in "
        f"{train_seconds:,.0f} s of training, {eval_seconds:,.0f} s of evaluation; "
        f"{args.eval_paths:,} common-noise paths per start (seed 2024). PPO and Hawkes-PPO: the "
        "committed reports (15,728,640 transitions)."), "",
        "## Objective (90% intervals)", "", method_table(table_methods), "",
        f"SB3 PPO minus Pure AI, AI start, paired on the same paths: {format_cell(contrast)}", "",
        "## All statistics (this run)", "",
        detail_table({"SB3 PPO": summaries["SB3 PPO"], "Pure AI": summaries["Pure AI"]}), "",
    ])
    (args.out / "table.md").write_text(table)
    print(table)


if __name__ == "__main__":
    main()
