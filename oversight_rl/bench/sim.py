"""The simulator's throughput through the env layers (``python -m oversight_rl.bench sim``).

    python -m oversight_rl.bench sim [--batch 1024 4096] [--dtype float32|float64]
        [--microstep eager compiled] [--decisions 160] [--repeats 3] [--warmup 10]
        [--profile-decisions 20] [--seed 2024] [--threads N|auto] [--kernel-threads N|auto]
        [--agents N] [--json PATH]

``sim`` runs the pure-AI policy (initial regime AI, ``nu = 0``) through four layers and reports
path-microsteps per second (paths x microsteps per decision x decisions):

    (a) ``Simulator.advance`` in a loop on plain tensors,
    (b) the raw ``TurbulentOversightEnv`` (``env.step`` + ``env.step_mdp``, fixed action tensor),
    (c) the transformed env of ``envs.make_env`` (filter bank + policy observation) with
        the ``PureAIPolicy`` call,
    (d) ``Evaluator(...).run(PureAIPolicy())`` end to end (construction included; always a full
        horizon).

Each ``--microstep`` variant (the eager reference and the compiled interval, ``env.microstep``)
runs every layer, in one run, so the two compare on the same machine state. ``--agents N``
(``N > 1``) runs the same four layers on a network of ``N`` identical uncoupled agents with one
supervisor, all under the AI (``NetworkOversightEnv``, ``make_network_env``,
``NetworkEvaluator``; eager microsteps only), beside the single-agent layers in the same run;
every row gives ``agent_path_microsteps_per_s_*`` (paths x agents x microsteps per second), and
the summary the network's rate per layer against the single agent's.
Layers (a) to (c) are timed from the reset state, after one short warm-up run (``--warmup``
decisions); (d) is warmed up by a 2-path evaluation. Every run uses the same seed, so each repeat
and each layer simulates the same paths. Then "where the time goes" for the largest batch: a
``torch.profiler`` table of the raw simulator, a split of ``Simulator.advance`` into its noise
draws, its incident candidates and the rest (the microstep loop and the incident report), the
per-decision TensorDict / transform / policy overhead of the env layers, and TorchRL's own cost
per decision (the loop of (c) on an env whose step and transforms return prebuilt entries: what
no change to the simulator or the transforms can remove).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import statistics
import time
from collections import defaultdict

import torch
from tensordict import TensorDictBase
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.transforms import Transform

from oversight_rl.common.checks import check_range, check_seed, check_writable
from oversight_rl.envs import TurbulentOversightEnv
from oversight_rl.envs.factory import DTYPES, EnvSpec, make_env, make_network_env
from oversight_rl.envs.network import GROUP, NetworkOversightEnv
from oversight_rl.envs.resources import check_memory
from oversight_rl.evaluation.baselines import PureAIPolicy
from oversight_rl.evaluation.evaluator import Evaluator, NetworkEvaluator
from oversight_rl.physics import compiled
from oversight_rl.physics.network import Network
from oversight_rl.physics.params import ModelParams
from oversight_rl.physics.recommender import NominalRecommender
from oversight_rl.physics.regimes import AI
from oversight_rl.physics.threads import use_threads
from oversight_rl.runs import record

LAYERS = {
    "a": "(a) Simulator.advance",
    "b": "(b) TurbulentOversightEnv",
    "c": "(c) make_env + policy",
    "d": "(d) Evaluator.run",
}
NETWORK_LAYERS = {  # the same layers on a network of agents (--agents)
    "a": "(a) Simulator.advance",
    "b": "(b) NetworkOversightEnv",
    "c": "(c) make_network_env + policy",
    "d": "(d) NetworkEvaluator.run",
}


# ---------------------------------------------------------------------------------- helpers
def _machine() -> dict:
    import torchrl

    return {
        **record.machine(),
        "cpu_count": os.cpu_count(),
        "torch_interop_threads": torch.get_num_interop_threads(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "torchrl": torchrl.__version__,
    }


class _Timers:
    """Accumulates wall time spent in wrapped methods of individual objects."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)

    @contextlib.contextmanager
    def wrap(self, obj, name: str, label: str):
        """Time ``obj.name`` (an instance attribute shadows the class method; removed after)."""
        original = getattr(obj, name)

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                self.seconds[label] += time.perf_counter() - t0

        obj.__dict__[name] = timed
        try:
            yield
        finally:
            del obj.__dict__[name]


# ---------------------------------------------------------------------------------- the layers
def _policy_steps(env, td: TensorDictBase, policy, decisions: int) -> tuple[float, TensorDictBase]:
    """Seconds of ``decisions`` policy calls, env steps and ``env.step_mdp`` from ``td``, and the
    last tensordict (the loop of layer (c))."""
    t0 = time.perf_counter()
    for _ in range(decisions):
        td = env.step_mdp(env.step(policy(td)))
    return time.perf_counter() - t0, td


class _Setup:
    """The objects of one (batch, dtype, agents) measurement, built once and reused by every
    repeat."""

    def __init__(self, params, recommender, n: int, dtype: torch.dtype, seed: int,
                 microstep: str = "eager", agents: int = 1) -> None:
        self.params, self.recommender, self.n, self.dtype, self.seed = (
            params, recommender, n, dtype, seed,
        )
        self.microstep, self.agents = microstep, agents
        network = Network(agents=agents)
        self.spec = EnvSpec(params, dtype, recommender=recommender, microstep=microstep,
                            network=network)
        self.policy = PureAIPolicy()
        if agents == 1:
            self.raw = TurbulentOversightEnv(params, batch_size=n, initial_regime=AI, seed=seed,
                                             dtype=dtype, recommender=recommender,
                                             microstep=microstep)
            self.full = make_env(self.spec, n, AI, seed=seed)
            self.action_key, self.action = "action", torch.zeros(n, 3, dtype=dtype)
            self.evaluator = Evaluator
        else:
            self.raw = NetworkOversightEnv(params, network, batch_size=n,
                                           initial_regime="all_ai", seed=seed, dtype=dtype,
                                           recommender=recommender, microstep=microstep)
            self.full = make_network_env(self.spec, n, "all_ai", seed=seed)
            self.action_key = (GROUP, "action")
            self.action = torch.zeros(n, agents, 3, dtype=dtype)
            self.evaluator = NetworkEvaluator

    def run(self, layer: str, decisions: int) -> float:
        """Seconds of ``decisions`` decisions of ``layer`` (from the reset state; (d): a whole
        evaluation, construction included)."""
        with torch.no_grad():
            if layer == "d":
                t0 = time.perf_counter()
                spec = EnvSpec(self.params, self.dtype, microstep=self.microstep,
                               network=self.spec.network)
                self.evaluator(spec, paths=self.n, seed=self.seed, starts=["ai_start"],
                               progress=False).run(self.policy)
                return time.perf_counter() - t0
            env = self.raw if layer in "ab" else self.full
            env.set_seed(self.seed)
            td = env.reset()
            if layer == "a":
                sim, state, action = env.sim, env.state, self.action.reshape(-1, 3)
                t0 = time.perf_counter()
                for _ in range(decisions):
                    state, _ = sim.advance(state, action)
            elif layer == "b":
                t0 = time.perf_counter()
                for _ in range(decisions):
                    td.set(self.action_key, self.action)
                    td = env.step_mdp(env.step(td))
            else:
                return _policy_steps(env, td, self.policy, decisions)[0]
            return time.perf_counter() - t0

    def warm_up(self, layer: str, decisions: int) -> None:
        if layer == "d":
            with torch.no_grad():
                self.evaluator(self.spec, paths=2, seed=self.seed, starts=["ai_start"],
                               progress=False).run(self.policy)
        else:
            self.run(layer, decisions)


def measure(setup: _Setup, layer: str, decisions: int, repeats: int, warmup: int) -> dict:
    p = setup.params
    full = p.decisions_per_episode
    timed = full if layer == "d" else decisions
    setup.warm_up(layer, min(warmup, decisions))
    seconds = [setup.run(layer, decisions) for _ in range(repeats)]
    per_decision = [s / timed for s in seconds]
    best, median = min(per_decision), statistics.median(per_decision)
    return {
        "layer": layer,
        "name": (LAYERS if setup.agents == 1 else NETWORK_LAYERS)[layer],
        "microstep": setup.microstep,
        "batch": setup.n,
        "dtype": str(setup.dtype).removeprefix("torch."),
        "decisions": timed,
        "seconds": seconds,
        "s_per_horizon_best": best * full,
        "s_per_horizon_median": median * full,
        "ms_per_decision_best": best * 1e3,
        "ms_per_decision_median": median * 1e3,
        "path_microsteps_per_s_best": setup.n * p.microsteps_per_decision / best,
        "path_microsteps_per_s_median": setup.n * p.microsteps_per_decision / median,
        "agents": setup.agents,
        "agent_path_microsteps_per_s_best": setup.n * setup.agents
        * p.microsteps_per_decision / best,
        "agent_path_microsteps_per_s_median": setup.n * setup.agents
        * p.microsteps_per_decision / median,
    }


def network_rates(rows: list[dict], agents: int) -> list[dict]:
    """Per layer, batch and microstep, the network's median agent-path-microsteps per second
    against the single agent's of the same microstep and, when measured, the single agent's
    compiled rate (``ratio_to_compiled``), all in the same run (empty for one agent)."""
    if agents == 1:
        return []
    key = {(r["layer"], r["batch"], r["microstep"], r["agents"]): r for r in rows}
    rate = "agent_path_microsteps_per_s_median"
    out = []
    for (layer, batch, microstep, n_agents), row in key.items():
        if n_agents != agents:
            continue
        single = key[(layer, batch, microstep, 1)][rate]
        compiled_single = key.get((layer, batch, "compiled", 1), {}).get(rate)
        line = {"layer": layer, "name": row["name"], "batch": batch, "microstep": microstep,
                "agents": agents, "network_median": row[rate], "single_median": single,
                "ratio": row[rate] / single}
        if compiled_single is not None:
            line.update(single_compiled_median=compiled_single,
                        ratio_to_compiled=row[rate] / compiled_single)
        out.append(line)
    return out


# ------------------------------------------------------------------------- where the time goes
def profile_simulator(setup: _Setup, decisions: int, top: int = 15) -> dict:
    """``torch.profiler`` (CPU) of ``decisions`` raw ``Simulator.advance`` calls."""
    from torch.profiler import ProfilerActivity, profile

    # Kineto (the profiler's backend) prints a "USDT: ... profiler_start" line to stderr at
    # each start and stop unless its log level is above its trace markers' (5); read at the
    # profiler's first start
    os.environ.setdefault("KINETO_LOG_LEVEL", "6")
    env = setup.raw
    env.set_seed(setup.seed)
    env.reset()
    sim, state = env.sim, env.state
    with torch.no_grad(), profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(decisions):
            state, _ = sim.advance(state, setup.action)
    events = [e for e in prof.key_averages() if e.self_cpu_time_total > 0]
    total_us = sum(e.self_cpu_time_total for e in events)
    events.sort(key=lambda e: e.self_cpu_time_total, reverse=True)
    ops = [
        {"op": e.key, "self_cpu_ms": e.self_cpu_time_total / 1e3, "calls": e.count,
         "share": e.self_cpu_time_total / total_us}
        for e in events[:top]
    ]
    return {"decisions": decisions, "self_cpu_ms_total": total_us / 1e3, "top_ops": ops}


def split_advance(setup: _Setup, decisions: int) -> dict:
    """Per-decision ms of ``Simulator.advance`` and of its noise draws and candidates, timed by
    calling ``noise_draws`` and ``_candidates`` directly on each decision's state."""
    env = setup.raw
    env.set_seed(setup.seed)
    env.reset()
    sim, state, action = env.sim, env.state, setup.action
    t = defaultdict(float)
    with torch.no_grad():
        for _ in range(decisions):
            t0 = time.perf_counter()
            noise = sim.noise_draws(state, action[:, 2])
            t1 = time.perf_counter()
            sim._candidates(state, noise)
            t2 = time.perf_counter()
            state, _ = sim.advance(state, action)
            t3 = time.perf_counter()
            t["noise_draws"] += t1 - t0
            t["candidates"] += t2 - t1
            t["advance"] += t3 - t2
    ms = {k: v / decisions * 1e3 for k, v in t.items()}
    ms["microstep_loop_and_report"] = ms["advance"] - ms["noise_draws"] - ms["candidates"]
    return ms


def env_overhead(setup: _Setup, decisions: int) -> dict:
    """Per-decision ms of the pieces of an env step, for the raw (b) and full (c) env."""
    out = {}
    for layer, env in (("b", setup.raw), ("c", setup.full)):
        base = env if layer == "b" else env.base_env
        timers = _Timers()
        with contextlib.ExitStack() as stack, torch.no_grad():
            stack.enter_context(timers.wrap(base.sim, "advance", "Simulator.advance"))
            stack.enter_context(timers.wrap(base, "_check_action", "env._check_action"))
            stack.enter_context(timers.wrap(base, "_observation", "env._observation (TensorDict)"))
            stack.enter_context(timers.wrap(base, "_step", "base env._step"))
            if layer == "c":
                for transform in env.transform:
                    stack.enter_context(
                        timers.wrap(transform, "_step", f"{type(transform).__name__}._step")
                    )
            env.set_seed(setup.seed)
            td = env.reset()
            s = timers.seconds
            for _ in range(decisions):
                t0 = time.perf_counter()
                if layer == "b":
                    td.set("action", setup.action)
                else:
                    td = setup.policy(td)
                t1 = time.perf_counter()
                td = env.step(td)
                t2 = time.perf_counter()
                td = env.step_mdp(td)
                t3 = time.perf_counter()
                s["policy" if layer == "c" else "set action"] += t1 - t0
                s["env.step"] += t2 - t1
                s["step_mdp"] += t3 - t2
        ms = {k: v / decisions * 1e3 for k, v in timers.seconds.items()}
        base_step = ms.pop("base env._step")
        ms["env._step rest"] = (
            base_step - ms["Simulator.advance"] - ms["env._check_action"]
            - ms["env._observation (TensorDict)"]
        )
        transform_names = [k for k in ms if k.endswith("._step")]
        ms["EnvBase.step machinery"] = (
            ms.pop("env.step") - base_step - sum(ms[k] for k in transform_names)
        )
        ms["total"] = sum(ms.values())
        ms["total - Simulator.advance"] = ms["total"] - ms["Simulator.advance"]
        order = ["policy", "set action", "Simulator.advance", "env._check_action",
                 "env._observation (TensorDict)", "env._step rest", *transform_names,
                 "EnvBase.step machinery", "step_mdp", "total", "total - Simulator.advance"]
        out[layer] = {k: ms[k] for k in order if k in ms}
    return out


class _PrebuiltEnv(TurbulentOversightEnv):
    """The env with all its specs and keys, whose step returns a prebuilt tensordict."""

    prebuilt: TensorDictBase

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self.prebuilt.clone(False)


class _Prebuilt(Transform):
    """Writes a prebuilt entry with its spec: a transform that does no work."""

    def __init__(self, key: str, value: torch.Tensor, spec) -> None:
        super().__init__(in_keys=[], out_keys=[key])
        self.value, self.spec = value, spec

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase):
        return next_tensordict.set(self.out_keys[0], self.value)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase):
        return tensordict_reset.set(self.out_keys[0], self.value)

    def transform_observation_spec(self, observation_spec):
        observation_spec[self.out_keys[0]] = self.spec.clone()
        return observation_spec


def torchrl_floor(setup: _Setup, decisions: int) -> float:
    """TorchRL's own cost in ms per decision: the loop of layer (c) (policy, ``env.step``,
    ``env.step_mdp``) on an env with the same specs and keys whose step returns a prebuilt
    tensordict, behind transforms that write prebuilt entries (no simulation, no transform
    work)."""
    full = setup.full
    full.set_seed(setup.seed)
    with torch.no_grad():
        stepped = full.step(setup.policy(full.reset())).get("next")
    keys = [t.out_keys[0] for t in full.transform]
    base = _PrebuiltEnv(setup.params, batch_size=setup.n, initial_regime=AI, seed=setup.seed,
                        dtype=setup.dtype, recommender=setup.recommender)
    base.prebuilt = stepped.exclude(*keys)
    env = TransformedEnv(base, Compose(
        *(_Prebuilt(k, stepped.get(k), full.observation_spec[k]) for k in keys)
    ))
    with torch.no_grad():
        _, td = _policy_steps(env, env.reset(), setup.policy, decisions)  # the warm-up
        seconds, _ = _policy_steps(env, td, setup.policy, decisions)
    return seconds / decisions * 1e3


# ---------------------------------------------------------------------------------- report
_HEAD = (f"{'layer':<31} {'microstep':>9} {'batch':>6} {'agents':>6} {'dtype':>8} "
         f"{'s/horizon':>10} {'median':>8} "
         f"{'agent-path-microsteps/s':>24} {'overhead ms/dec':>16}")


def _print_row(row: dict, previous: dict | None) -> None:
    """One table line (printed as soon as it is measured); sets the row's overhead."""
    row["overhead_ms_per_decision"] = (
        row["ms_per_decision_best"] - previous["ms_per_decision_best"]
        if previous is not None and (previous["batch"], previous["microstep"], previous["agents"])
        == (row["batch"], row["microstep"], row["agents"]) else None
    )
    overhead = row["overhead_ms_per_decision"]
    overhead = "-" if overhead is None else f"{overhead:+.2f}"
    print(f"{row['name']:<31} {row['microstep']:>9} {row['batch']:>6} {row['agents']:>6} "
          f"{row['dtype']:>8} {row['s_per_horizon_best']:>10.3f} "
          f"{row['s_per_horizon_median']:>8.3f} "
          f"{row['agent_path_microsteps_per_s_best']:>24,.0f} {overhead:>16}", flush=True)


def _print_where(where: dict) -> None:
    prof = where["profile"]
    print(f"\ntorch.profiler, raw simulator ({where['microstep']} microsteps), "
          f"{prof['decisions']} decisions: "
          f"self CPU total {prof['self_cpu_ms_total']:.1f} ms")
    print(f"  {'op':<32} {'self CPU ms':>12} {'share':>7} {'calls':>7}")
    for op in prof["top_ops"]:
        print(f"  {op['op']:<32} {op['self_cpu_ms']:>12.2f} {op['share']:>7.1%} {op['calls']:>7}")

    split = where.get("advance_split")
    if split is None:
        pass  # the compiled interval draws inside its kernel: nothing to split
    elif "error" in split:
        print("\nSimulator.advance split, ms per decision:")
        print(f"  unavailable: {split['error']}")
    else:
        print("\nSimulator.advance split, ms per decision:")
        total = split["advance"]
        for k in ("noise_draws", "candidates", "microstep_loop_and_report", "advance"):
            print(f"  {k:<28} {split[k]:>9.2f}  {split[k] / total:>6.1%}")
        print("  (noise_draws and _candidates timed by calling them directly on each decision's "
              "state; the rest is advance minus both)")

    for layer, ms in where["env_overhead"].items():
        print(f"\n{LAYERS[layer]}: ms per decision")
        for k, v in ms.items():
            print(f"  {k:<32} {v:>9.2f}")
    print(f"\nTorchRL's own cost: {where['torchrl_floor_ms']:.2f} ms per decision (the loop of "
          "(c) on an env with the same specs whose step\nreturns a prebuilt tensordict, behind "
          "transforms that write prebuilt entries)")


def bench_sim(args: argparse.Namespace) -> dict:
    params = ModelParams()
    dtype = DTYPES[args.dtype]
    full = params.decisions_per_episode
    check_range("--decisions", args.decisions, 1, full, integer=True)
    for name, low in (("repeats", 1), ("profile_decisions", 1), ("warmup", 0)):
        check_range(f"--{name.replace('_', '-')}", getattr(args, name), low, integer=True)
    for batch in args.batch:
        check_range("--batch", batch, 1, integer=True)
        check_memory(params, batch, "--batch")
    check_range("--agents", args.agents, 1, integer=True)
    for batch in args.batch:
        check_memory(params, batch * args.agents, "--batch x --agents")
    check_seed("--seed", args.seed)
    check_writable("--json", args.json)  # before the benchmark, not after it
    use_threads(args.threads, args.kernel_threads)
    if "compiled" in args.microstep:
        compiled._kernel()  # numba loaded: the recorded kernel threads are those it uses
    machine = _machine()
    config = {
        "batches": args.batch, "dtype": args.dtype, "decisions": args.decisions,
        "decisions_per_episode": full, "microsteps_per_decision": params.microsteps_per_decision,
        "repeats": args.repeats, "warmup_decisions": args.warmup, "seed": args.seed,
        "profile_decisions": args.profile_decisions, "microsteps": args.microstep,
        "agents": args.agents,
    }
    print("oversight_rl.bench sim: pure-AI policy (initial regime AI, nu = 0)")
    print(f"machine: {machine['platform']}, {machine['cpu_count']} CPUs ({machine['cpu']}, "
          f"torch kernels {machine['cpu_capability']})")
    print(f"torch {machine['torch']} threads {machine['threads']} (interop "
          f"{machine['torch_interop_threads']}; compiled kernel {machine['kernel_threads']}; "
          f"OMP_WAIT_POLICY {machine['omp_wait_policy']}), torchrl {machine['torchrl']}, "
          f"python {machine['python']}")
    print(f"config: batch {' '.join(map(str, args.batch))}, {args.dtype}, {args.decisions} of "
          f"{full} decisions x {params.microsteps_per_decision} microsteps, {args.repeats} "
          f"repeat(s) after a {min(args.warmup, args.decisions)}-decision warm-up, "
          f"seed {args.seed}")

    started = time.perf_counter()
    recommender = NominalRecommender(params)
    print()
    print(_HEAD)
    print("-" * len(_HEAD), flush=True)
    rows = []
    for n in args.batch:
        for microstep in args.microstep:
            for agents in sorted({1, args.agents}):
                setup = _Setup(params, recommender, n, dtype, args.seed, microstep, agents)
                for layer in LAYERS:
                    rows.append(measure(setup, layer, args.decisions, args.repeats,
                                        args.warmup))
                    _print_row(rows[-1], rows[-2] if len(rows) > 1 else None)
    print("s/horizon: best of the repeats (median next to it), scaled to a full horizon; "
          "agent-path-microsteps/s (paths x agents x microsteps per s) from the best;\n"
          "overhead: best ms per decision minus the previous layer's at the same batch, "
          "microstep and agents.")
    network = network_rates(rows, args.agents)
    for line in network:
        to_compiled = ("" if "ratio_to_compiled" not in line else
                       f"; to one compiled agent {line['ratio_to_compiled']:.3f}")
        print(f"{line['name']:<31} {line['microstep']:>8} batch {line['batch']:>6}: "
              f"{line['agents']} agents {line['network_median']:>12,.0f} against one agent "
              f"{line['single_median']:>12,.0f} agent-path-microsteps/s (median), ratio "
              f"{line['ratio']:.3f}{to_compiled}")

    decisions = min(args.profile_decisions, full)
    where = {}
    for microstep in args.microstep:
        setup = _Setup(params, recommender, max(args.batch), dtype, args.seed, microstep)
        part = {"batch": setup.n, "decisions": decisions, "microstep": microstep,
                "profile": profile_simulator(setup, decisions)}
        if microstep == "eager":
            try:
                part["advance_split"] = split_advance(setup, decisions)
            except (AttributeError, TypeError, ValueError) as err:  # internals may change
                part["advance_split"] = {"error": f"{type(err).__name__}: {err}"}
        part["env_overhead"] = env_overhead(setup, decisions)
        part["torchrl_floor_ms"] = torchrl_floor(setup, max(decisions, 100))
        print(f"\nwhere the time goes (batch {setup.n}, {args.dtype}, {microstep} microsteps, "
              f"first {decisions} decisions)")
        _print_where(part)
        where[microstep] = part

    elapsed = time.perf_counter() - started
    print(f"\nbenchmark wall time {elapsed:.1f} s")
    result = {"machine": machine, "config": config, "results": rows, "network": network,
              "where": where, "wall_s": elapsed}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
        print(f"wrote {args.json}")
    return result
