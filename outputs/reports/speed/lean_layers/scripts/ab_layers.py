"""In-process A/B of layer (c) (the transformed env + pure-AI policy) at N paths, compiled
microsteps: the env and transforms of b8f6b13 (loaded from its worktree) against the working
tree's, one full horizon each, alternating 12 times; plus layer (a), the raw simulator, which
both share. One torch thread, the compiled kernel on 2."""
import importlib.util
import statistics
import sys
import time

import torch
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.utils import step_mdp

from oversight_rl.envs.factory import EnvSpec, make_env
from oversight_rl.evaluation.baselines import PureAIPolicy
from oversight_rl.physics.threads import use_threads


def load(name, path):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec); spec.loader.exec_module(mod); return mod
old_t = load("old_transforms", "/work/base_wt/oversight_rl/envs/transforms.py")
old_e = load("old_env", "/work/base_wt/oversight_rl/envs/turbulent_oversight.py")
use_threads(1, 2)
n = int(sys.argv[1]) if len(sys.argv) > 1 else 4096
spec = EnvSpec(microstep="compiled")
new = make_env(spec, n, "ai", seed=2024)
old = TransformedEnv(
    old_e.TurbulentOversightEnv(spec.params, batch_size=n, initial_regime=1, seed=2024,
                                recommender=spec.recommender, microstep="compiled"),
    Compose(old_t.HawkesFilterBank(), old_t.PolicyObservation()))
pol = PureAIPolicy()
decisions = spec.params.decisions_per_episode

def horizon(env, mdp):
    env.set_seed(2024)
    td = env.reset()
    t0 = time.perf_counter()
    with torch.no_grad():
        for _ in range(decisions):
            td = mdp(env.step(pol(td)))
    return time.perf_counter() - t0, td

def raw(env):
    base = env.base_env
    base.set_seed(2024); base.reset()
    sim, state, action = base.sim, base.state, torch.zeros(n, 3)
    t0 = time.perf_counter()
    with torch.no_grad():
        for _ in range(decisions):
            state, _ = sim.advance(state, action)
    return time.perf_counter() - t0

_, a = horizon(old, step_mdp); _, b = horizon(new, new.step_mdp)
same = all(torch.equal(a[k], b[k])
           for k in ("observation", "filters", "quality", "incident_counts"))
print(f"{n} paths, {decisions} decisions; the same final observation bit for bit: {same}")
t = {"before (c)": [], "after (c)": [], "(a) raw": []}
for _ in range(12):
    t["before (c)"].append(horizon(old, step_mdp)[0])
    t["after (c)"].append(horizon(new, new.step_mdp)[0])
    t["(a) raw"].append(raw(new))
raw_med = statistics.median(t["(a) raw"])
for k, v in t.items():
    med = statistics.median(v)
    extra = "" if k == "(a) raw" else (f"   layers {med - raw_med:.3f} s = "
                                       f"+{100 * (med - raw_med) / raw_med:.0f}% of (a)")
    print(f"{k:<11} median {med:.3f} s per horizon (min {min(v):.3f}), "
          f"{n * decisions * 5 / med / 1e6:.2f} M path-microsteps/s{extra}")
