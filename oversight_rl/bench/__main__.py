"""``python -m oversight_rl.bench sim|train``: see :mod:`oversight_rl.bench`."""

from __future__ import annotations

import argparse

from oversight_rl import bench
from oversight_rl.bench.sim import bench_sim
from oversight_rl.envs.factory import DTYPES
from oversight_rl.physics.simulator import MICROSTEPS
from oversight_rl.physics.threads import threads_argument
from oversight_rl.runs.cli import entry_point


@entry_point
def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m oversight_rl.bench", description=bench.__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("sim", help="simulator throughput through the env layers")
    sim.add_argument("--batch", type=int, nargs="+", default=[1024, 4096], help="batch sizes")
    sim.add_argument("--dtype", choices=sorted(DTYPES), default="float32")
    sim.add_argument("--microstep", nargs="+", choices=list(MICROSTEPS), default=["eager"],
                     help="microstep implementations to compare (env.microstep)")
    sim.add_argument("--decisions", type=int, default=160,
                     help="decisions per timed run of layers (a)-(c) (160: a full horizon)")
    sim.add_argument("--repeats", type=int, default=3, help="timed runs (best and median)")
    sim.add_argument("--warmup", type=int, default=10, help="decisions of the warm-up run")
    sim.add_argument("--profile-decisions", type=int, default=20,
                     help="decisions of the 'where the time goes' section")
    sim.add_argument("--seed", type=int, default=2024)
    sim.add_argument("--threads", type=threads_argument,
                     help="torch's intra-op threads, or auto (default: torch's)")
    sim.add_argument("--kernel-threads", type=threads_argument,
                     help="threads of the compiled microsteps (default: as torch)")
    sim.add_argument("--agents", type=int, default=1,
                     help="also run the layers on a network of this many agents (eager)")
    sim.add_argument("--json", metavar="PATH", help="also write the numbers as JSON")
    sim.set_defaults(func=bench_sim)
    sub.add_parser(
        "train", add_help=False,
        help="per-rollout training split and budget extrapolation of a learner "
             "(the options of python -m oversight_rl.bench.train: --rounds, --threads, "
             "--dev, --json and Hydra overrides such as algo=ppo)",
    )
    args, rest = parser.parse_known_args(argv)
    if args.command == "train":
        from oversight_rl.bench import train  # the training stack only when asked for

        train.main(rest)
        return
    parser.parse_args(argv)  # refuses unknown options of sim
    args.func(args)


if __name__ == "__main__":
    main()
