"""In-process A/B of the changed pieces at 4,096 paths (old code loaded from the b8f6b13 worktree),
interleaved ABAB over 30 rounds of 100 calls; one thread. Prints the median ms per call."""
import importlib.util
import statistics
import time

import torch
from torchrl.envs.utils import step_mdp

from oversight_rl.envs import transforms as new_t
from oversight_rl.envs.factory import EnvSpec, make_env
from oversight_rl.evaluation import stats as new_s
from oversight_rl.evaluation.baselines import PureAIPolicy


def load(name, path):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec); spec.loader.exec_module(mod); return mod
old_t = load("old_transforms", "/work/base_wt/oversight_rl/envs/transforms.py")
old_s = load("old_stats", "/work/base_wt/oversight_rl/analysis/stats.py")
torch.set_num_threads(1)
n = 4096
env = make_env(EnvSpec(microstep="compiled"), n, "ai", seed=2024)
pol = PureAIPolicy()
td = env.reset()
for _ in range(40):
    td = env.step_mdp(env.step(pol(td)))
stepped = env.step(pol(td))
nxt = stepped["next"]
ages, mask, prev = nxt["incident_ages"], nxt["incident_mask"], stepped["filters"]
el, rates = nxt["t"] - stepped["t"], env.transform[0].rates.float()
assert torch.equal(old_t.filter_update(prev, el, ages, mask, rates),
                   new_t.filter_update(prev, el, ages, mask, rates))
times = (1.0 - ages.double()).flatten(1); m = mask.flatten(1)
def burst(mod):
    return lambda: mod.BurstTracker(n).update(times, m)  # a fresh tracker (construction included)
pairs = {
    "filter_update": (lambda: old_t.filter_update(prev, el, ages, mask, rates),
                      lambda: new_t.filter_update(prev, el, ages, mask, rates)),
    "BurstTracker.update": (burst(old_s), burst(new_s)),
    "step_mdp -> env.step_mdp": (lambda: step_mdp(stepped), lambda: env.step_mdp(stepped)),
}
print(f"{int(mask.flatten(1).any(1).sum())} of {n} paths with an incident in this interval")
for name, (a, b) in pairs.items():
    ta, tb = [], []
    for _ in range(30):
        for f, acc in ((a, ta), (b, tb)):
            t0 = time.perf_counter()
            for _ in range(100): f()
            acc.append((time.perf_counter() - t0) * 10)
    print(f"{name:<26} before {statistics.median(ta):.3f} ms  after {statistics.median(tb):.3f} ms")
