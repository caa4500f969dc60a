import sys
import time

import torch

from oversight_rl.envs.factory import EnvSpec, make_env
from oversight_rl.evaluation.baselines import PureAIPolicy
from oversight_rl.physics.threads import use_threads

k = int(sys.argv[1])
use_threads(1, k)
n = 4096
env = make_env(EnvSpec(microstep="compiled"), n, "ai", seed=2024)
pol = PureAIPolicy()
sim = env.base_env.sim
orig = sim.advance
acc = [0.0]
def timed(*a, **kw):
    t0 = time.perf_counter(); r = orig(*a, **kw); acc[0] += time.perf_counter() - t0; return r
def layer_c():
    env.set_seed(2024); td = env.reset()
    with torch.no_grad():
        for _ in range(160): td = env.step_mdp(env.step(pol(td)))
def layer_a():
    base = env.base_env; base.set_seed(2024); base.reset(); st = base.state; a = torch.zeros(n, 3)
    with torch.no_grad():
        for _ in range(160): st, _ = sim.advance(st, a)
layer_c(); layer_a()
sim.advance = timed
for _ in range(3):
    acc[0] = 0; t0 = time.perf_counter(); layer_c(); tc = time.perf_counter() - t0; in_c = acc[0]
    acc[0] = 0; t0 = time.perf_counter(); layer_a(); ta = time.perf_counter() - t0; in_a = acc[0]
    print(f"kernel threads {k}: (c) {tc:.3f} s of which advance {in_c:.3f};  "
          f"(a) {ta:.3f} s of which advance {in_a:.3f}")
