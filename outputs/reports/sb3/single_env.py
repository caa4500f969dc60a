"""Where the single Gymnasium env's step time goes, and what the cheap changes buy.

    python outputs/reports/sb3/single_env.py [--steps 100] [--rounds 5] [--profile-steps 300]

Steps per second of ``gymnasium.make("oversight_rl/TurbulentOversight-v0")`` under uniform
random actions (autoreset by hand), for four variants taking turns in chunks of ``--steps``
steps (so that all see the same load of a shared machine), per second of wall time and of the
process's CPU time:

* ``aminmax check, 2 threads``: the action check as it was (``torch.aminmax`` over the batch),
  with torch's default thread count on the 2-core machine;
* ``eager, 2 threads``: the check as it is (elementwise comparisons);
* ``eager, 1 thread``: ``torch.set_num_threads(1)``;
* ``compiled, 1 thread``: ``gymnasium.make(..., microstep="compiled")`` (numba).

Then a cProfile of the eager env at 1 thread: the share of a step in the simulator's interval
(``Simulator.advance``), in TorchRL's step and transforms around it, in ``step_mdp`` and in the
Gymnasium layer (numpy copies, the info dict).
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import time

import oversight_rl.envs  # noqa: F401 (before torch: OpenMP's idle threads sleep, see README)

# isort: split
import gymnasium
import torch

from oversight_rl.envs.gym import ENV_ID
from oversight_rl.envs.turbulent_oversight import TurbulentOversightEnv


def aminmax_check(self, action: torch.Tensor) -> torch.Tensor:
    """The action check before the change (its in-box path: one aminmax over the batch)."""
    action = action.detach().to(self.dtype)
    low, high = self._action_box
    smallest, largest = torch.aminmax(action, dim=0)
    assert bool(((smallest >= low) & (largest <= high)).all())
    return action


def play(env, actions) -> tuple[float, float]:
    """Steps per second of wall time and of this process's CPU time (all its threads)."""
    start, cpu = time.perf_counter(), time.process_time()
    for action in actions:
        if env.step(action)[2]:
            env.reset()
    return len(actions) / (time.perf_counter() - start), len(actions) / (time.process_time() - cpu)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--profile-steps", type=int, default=300)
    args = parser.parse_args()
    default_threads = torch.get_num_threads()
    variants = {  # name: (microstep, threads, the old check)
        f"aminmax check, {default_threads} threads": ("eager", default_threads, True),
        f"eager, {default_threads} threads": ("eager", default_threads, False),
        "eager, 1 thread": ("eager", 1, False),
        "compiled, 1 thread": ("compiled", 1, False),
    }
    envs = {name: gymnasium.make(ENV_ID, microstep=m) for name, (m, _, _) in variants.items()}
    space = envs["eager, 1 thread"].action_space
    space.seed(0)
    actions = [space.sample() for _ in range(args.steps)]
    for env in envs.values():
        env.reset(seed=0)
        play(env, actions[:10])  # warm-up (the compiled kernel loads from numba's cache)
    rates = {name: [] for name in variants}
    new_check = TurbulentOversightEnv._check_action
    for _ in range(args.rounds):
        for name, (_, threads, old) in variants.items():
            torch.set_num_threads(threads)
            TurbulentOversightEnv._check_action = aminmax_check if old else new_check
            rates[name].append(play(envs[name], actions))
    TurbulentOversightEnv._check_action = new_check
    print(f"| variant | steps/s (median of {args.rounds} chunks of {args.steps}) | min | max "
          "| steps per CPU-s (median) |\n| --- | --- | --- | --- | --- |")
    for name, r in rates.items():
        wall, cpu = zip(*r)
        print(f"| {name} | {statistics.median(wall):,.0f} | {min(wall):,.0f} | {max(wall):,.0f} "
              f"| {statistics.median(cpu):,.0f} |")

    torch.set_num_threads(1)
    env = envs["eager, 1 thread"]
    profile = cProfile.Profile()
    profile.runcall(play, env, actions * (args.profile_steps // args.steps))
    stats = pstats.Stats(profile).stats

    def seconds(path_end: str, function: str) -> float:
        return sum(cum for (path, _, name), (_, _, _, cum, _) in stats.items()
                   if path.endswith(path_end) and name == function)

    total = seconds("single_env.py", "play")
    advance = seconds("oversight_rl/physics/simulator.py", "advance")
    parts = {
        "Simulator.advance (the interval's torch operations)": advance,
        "TorchRL's step and the transforms around it": seconds("torchrl/envs/common.py", "step")
        - advance,
        "TorchRL's step_mdp": seconds("torchrl/envs/common.py", "step_mdp"),
    }
    parts["the Gymnasium layer (wrappers, numpy copies, info dict, resets)"] = (
        total - sum(parts.values())
    )
    steps = args.steps * (args.profile_steps // args.steps)
    print(f"\ncProfile of {steps} eager steps at 1 thread: {total / steps * 1e3:.2f} ms a step "
          "(cProfile's own overhead included)")
    print("| part | share |\n| --- | --- |")
    for name, part in parts.items():
        print(f"| {name} | {part / total:.0%} |")


if __name__ == "__main__":
    main()
