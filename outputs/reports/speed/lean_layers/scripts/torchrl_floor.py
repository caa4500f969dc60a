"""TorchRL's fixed cost per decision for an env with these specs: the same env and transforms'
keys, but _step returns a prebuilt tensordict and the transforms pass it through."""
import sys
import time

import torch
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.transforms import Transform
from torchrl.envs.utils import step_mdp

from oversight_rl.envs.factory import EnvSpec, make_env
from oversight_rl.envs.turbulent_oversight import TurbulentOversightEnv
from oversight_rl.evaluation.baselines import PureAIPolicy

torch.set_num_threads(1)
n = int(sys.argv[1]) if len(sys.argv) > 1 else 4096
decisions = 160

class NullEnv(TurbulentOversightEnv):
    def _step(self, tensordict):
        return self._cached.clone(False)

class Pass(Transform):
    def __init__(self, key, spec_from):
        super().__init__(in_keys=[spec_from], out_keys=[key])
        self.key, self.spec_from = key, spec_from
        self.value = None
    def _step(self, td, nxt):
        return nxt.set(self.key, self.value)
    def _reset(self, td, tdr):
        return tdr.set(self.key, self.value)
    def transform_observation_spec(self, spec):
        from torchrl.data import Unbounded
        shape = (*spec.shape, 2, 20) if self.key == "filters" else (*spec.shape, 46)
        spec[self.key] = Unbounded(shape=shape, dtype=torch.float32)
        return spec

spec = EnvSpec(microstep="compiled")
real = make_env(spec, n, "ai", seed=2024)
pol = PureAIPolicy()
td = real.reset()
stepped = real.step(pol(td))
base = NullEnv(batch_size=n, seed=2024, recommender=spec.recommender, microstep="compiled")
f, o = Pass("filters", "incident_ages"), Pass("observation", "t")
f.value, o.value = stepped["next", "filters"], stepped["next", "observation"]
null = TransformedEnv(base, Compose(f, o))
td0 = null.reset()
base._cached = stepped["next"].exclude("filters", "observation")
def horizon(env, mdp):
    td = env.reset()
    t0 = time.perf_counter()
    for _ in range(decisions):
        td = mdp(env.step(pol(td)))
    return (time.perf_counter() - t0) / decisions * 1e3
for label, mdp in (("step_mdp", step_mdp), ("env._step_mdp", null._step_mdp)):
    best = min(horizon(null, mdp) for _ in range(5))
    print(f"TorchRL floor ({label}): {best:.3f} ms per decision at {n} paths")
base2 = NullEnv(batch_size=n, seed=2024, recommender=spec.recommender, microstep="compiled")
base2.reset(); base2._cached = base._cached
best = min(horizon(base2, step_mdp) for _ in range(5))
print(f"bare EnvBase floor (no transforms, step_mdp): {best:.3f} ms per decision")
