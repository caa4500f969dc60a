"""SB3 PPO's transitions per second on the batched adapter against ``make_vec_env`` of single
Gymnasium envs, in one run (the same process, machine state and PPO settings).

    python outputs/reports/sb3/bench_sb3.py [--adapter-envs 1024] [--single-envs 128]
        [--rollouts 3] [--steps 8] [--threads 1] [--json PATH]

Both learners are ``PPO("MlpPolicy", env, n_steps=32, batch_size=4096, n_epochs=4, gamma=1,
gae_lambda=0.95)`` (the project's rollout of 32 decisions per path; an episode has 160), so
every transition costs the same update work; only the environment differs:

* ``adapter``: :class:`oversight_rl.envs.sb3.TurbulentOversightSB3VecEnv` (one batched
  simulator, ``--adapter-envs`` paths, 32 x paths transitions per rollout);
* ``make_vec_env``: SB3's ``make_vec_env("oversight_rl/TurbulentOversight-v0", n_envs=...)``
  (a ``DummyVecEnv`` of single envs; 32 x ``--single-envs`` = 4,096 transitions per rollout,
  one minibatch of 4,096).

Each learner first runs one rollout untimed (set-up, first reset, warm caches), then
``--rollouts`` timed rollouts, one ``learn()`` call each, the two learners taking turns (so that
both see the same changes of a shared machine's load); transitions/s = timed transitions / their
wall time, with the split into collection (SB3's ``collect_rollouts``) and updates (``train``),
and per second of this process's CPU time (``time.process_time``, one torch thread: what a
shared machine's load does not change).
After each rollout, ``--steps`` VecEnv steps under uniform random actions (the same seed) give
the environments' own step rates, also taken in turns.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

import oversight_rl.envs  # noqa: F401 (registers the Gymnasium id)
from oversight_rl.envs.gym import ENV_ID
from oversight_rl.envs.sb3 import TurbulentOversightSB3VecEnv
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.recommender import NominalRecommender
from oversight_rl.runs import record

DECISIONS = 32


class TimedPPO(PPO):
    """SB3's PPO with the wall time of its collection and update phases recorded."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.seconds = defaultdict(float)

    def collect_rollouts(self, *args, **kwargs):
        start = time.perf_counter()
        try:
            return super().collect_rollouts(*args, **kwargs)
        finally:
            self.seconds["collect"] += time.perf_counter() - start

    def train(self):
        start = time.perf_counter()
        super().train()
        self.seconds["update"] += time.perf_counter() - start


def make_ppo(env, seed: int) -> TimedPPO:
    model = TimedPPO("MlpPolicy", env, n_steps=DECISIONS, batch_size=4096, n_epochs=4, gamma=1.0,
                     gae_lambda=0.95, seed=seed, device="cpu")
    model.learn(env.num_envs * DECISIONS)  # warm-up rollout and update
    model.seconds.clear()
    return model


def timed_rollout(model: TimedPPO) -> None:
    """One more rollout and update of ``model``, its wall and CPU time added to ``seconds``."""
    start, cpu = time.perf_counter(), time.process_time()
    model.learn(model.env.num_envs * DECISIONS, reset_num_timesteps=False)
    model.seconds["learn"] += time.perf_counter() - start
    model.seconds["learn_cpu"] += time.process_time() - cpu


def random_actions(env, steps: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    return [rng.uniform(low, high, size=(env.num_envs, 3)).astype(np.float32)
            for _ in range(steps)]


def timed_steps(env, actions: list[np.ndarray]) -> np.ndarray:
    """Wall and CPU time of ``env.step`` over ``actions`` (SB3's VecEnv API, auto-reset
    inside)."""
    start, cpu = time.perf_counter(), time.process_time()
    for action in actions:
        env.step(action)
    return np.array([time.perf_counter() - start, time.process_time() - cpu])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--adapter-envs", type=int, default=1024)
    parser.add_argument("--single-envs", type=int, default=128)
    parser.add_argument("--rollouts", type=int, default=3)
    parser.add_argument("--steps", type=int, default=8, help="random-action steps per round")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    recommender = NominalRecommender(ModelParams())
    adapter = TurbulentOversightSB3VecEnv(args.adapter_envs, recommender=recommender)
    single = make_vec_env(ENV_ID, n_envs=args.single_envs, seed=args.seed)
    models = {"adapter": make_ppo(adapter, args.seed), "make_vec_env": make_ppo(single, args.seed)}
    actions = {name: random_actions(model.env, args.steps, args.seed)
               for name, model in models.items()}
    step_seconds = {name: np.zeros(2) for name in models}  # wall, CPU
    for _ in range(args.rollouts):  # interleaved: both see the same changes of the machine's load
        for name, model in models.items():
            timed_rollout(model)
            step_seconds[name] += timed_steps(model.env, actions[name])
            model._last_obs = None  # the env moved on: the next learn() starts from a reset
    results = {"machine": record.machine(), "args": vars(args)}
    for name, model in models.items():
        transitions = args.rollouts * model.env.num_envs * DECISIONS
        results[name] = {
            "envs": model.env.num_envs, "transitions": transitions,
            "seconds": model.seconds["learn"],
            "transitions_per_s": transitions / model.seconds["learn"],
            "transitions_per_cpu_s": transitions / model.seconds["learn_cpu"],
            "collect_s": model.seconds["collect"], "update_s": model.seconds["update"],
        }
        steps = args.rollouts * args.steps * model.env.num_envs
        results[name]["env_steps_per_s"], results[name]["env_steps_per_cpu_s"] = (
            steps / step_seconds[name]
        ).tolist()
        print(name, json.dumps(results[name]), flush=True)
    for unit in ("s", "cpu_s"):
        results[f"ratio_per_{unit}"] = (results["adapter"][f"transitions_per_{unit}"]
                                        / results["make_vec_env"][f"transitions_per_{unit}"])
    print("\n| environment | paths | SB3 PPO transitions/s | per CPU-s | collection s | update s "
          "| env steps/s (random actions) | per CPU-s |\n| --- | --- | --- | --- | --- | --- | --- "
          "| --- |")
    for name in ("adapter", "make_vec_env"):
        r = results[name]
        print(f"| {name} | {r['envs']:,} | {r['transitions_per_s']:,.0f} | "
              f"{r['transitions_per_cpu_s']:,.0f} | {r['collect_s']:.1f} | {r['update_s']:.1f} | "
              f"{r['env_steps_per_s']:,.0f} | {r['env_steps_per_cpu_s']:,.0f} |")
    print(f"\nadapter / make_vec_env: {results['ratio_per_s']:.1f}x per second of wall time, "
          f"{results['ratio_per_cpu_s']:.1f}x per CPU second")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
