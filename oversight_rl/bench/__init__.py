"""Throughput benchmarks of the simulator stack and of training.

    python -m oversight_rl.bench sim [--batch 1024 4096] [--dtype float32|float64]
        [--microstep eager compiled] [--decisions 160] [--repeats 3] [--warmup 10]
        [--profile-decisions 20] [--seed 2024] [--threads N|auto] [--kernel-threads N|auto]
        [--json PATH]
    python -m oversight_rl.bench train [--rounds 3] [--threads N|auto] [--dev] [--json PATH]
        [Hydra overrides, e.g. algo=ppo]

``sim`` is :mod:`oversight_rl.bench.sim` (path-microsteps per second through the env layers,
and where the time goes); ``train`` is :mod:`oversight_rl.bench.train` (the per-round split of
a learner's training and the extrapolation to the configured budget).
"""
