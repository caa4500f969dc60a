"""How many torch operations one step of the single Gymnasium env dispatches (torch.profiler).

    python outputs/reports/sb3/op_count.py [--steps 30]

Counts the outermost ``aten::`` operations per step of
``gymnasium.make("oversight_rl/TurbulentOversight-v0")`` (eager, one thread, random actions),
in all and inside ``Simulator.advance`` (the interval's physics).
"""

from __future__ import annotations

import argparse

import oversight_rl.envs  # noqa: F401 (before torch: OpenMP's idle threads sleep, see README)

# isort: split
import gymnasium
import torch
from torch.profiler import ProfilerActivity, profile, record_function

from oversight_rl.envs.gym import ENV_ID
from oversight_rl.physics.simulator import Simulator


def outermost_aten(event) -> int:
    """The ``aten::`` operations under ``event`` that no other ``aten::`` operation called."""
    count, stack = 0, list(event.cpu_children)
    while stack:
        child = stack.pop()
        if child.name.startswith("aten::"):
            count += 1
        else:
            stack.extend(child.cpu_children)
    return count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=30)
    args = parser.parse_args()
    torch.set_num_threads(1)
    env = gymnasium.make(ENV_ID)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(args.steps + 10)]
    for action in actions[:10]:  # warm-up
        env.step(action)
    advance = Simulator.advance

    def labelled_advance(self, *a, **k):
        with record_function("Simulator.advance"):
            return advance(self, *a, **k)

    Simulator.advance = labelled_advance
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for action in actions[10:]:
            with record_function("step"):
                env.step(action)
    Simulator.advance = advance
    events = list(prof.events())
    for name in ("step", "Simulator.advance"):
        roots = [e for e in events if e.name == name]
        print(f"{name}: {sum(map(outermost_aten, roots)) / len(roots):.0f} torch operations")


if __name__ == "__main__":
    main()
