"""PPO minibatch step vs its bare compute, same networks, same batch, one run.
python update_floor.py THREADS"""
import oversight_rl  # noqa: F401 - first, before torch: its OpenMP wait policy (PASSIVE) applies

# isort: split
import copy
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch
from hydra import compose, initialize_config_module

from oversight_rl.algorithms.ppo import LOSS_KEYS
from oversight_rl.app.store import register_configs
from oversight_rl.physics.threads import use_threads
from oversight_rl.training.build import build
from oversight_rl.training.config import check_train_config

use_threads(sys.argv[1] if sys.argv[1] == "auto" else int(sys.argv[1]))
register_configs()
with initialize_config_module(config_module="oversight_rl.conf", version_base="1.3"):
    cfg = compose(config_name="train",
                  overrides=["progress=false", "experiment=paper"] + sys.argv[2:])
settings = check_train_config(cfg)

def med(fn, n=7):
    ts = []
    for _ in range(n):
        t = time.perf_counter(); fn(); ts.append(time.perf_counter() - t)
    return statistics.median(ts)

with tempfile.TemporaryDirectory() as tmp:
    trainer, _ = build(cfg, settings, Path(tmp), None)
    L = trainer.learner
    data, _ = trainer.collector.rollout()
    L.update(data.clone(), 0)
    full = med(lambda: L.update(data.clone(), 0), 3) / 32
    flat = L.estimate(data.clone()).select(*LOSS_KEYS).reshape(-1)
    mb = flat[:4096]
    obs, reg = mb["observation"], mb["regime"]
    print("threads", torch.get_num_threads(), "regime share AI", float(reg.float().mean()))
    loss_only = med(lambda: L.loss(mb))
    def loss_step():
        out = L.loss(mb)
        L.actor_optim.zero_grad(set_to_none=True); L.critic_optim.zero_grad(set_to_none=True)
        (out["loss_objective"] + out["loss_entropy"] + out["loss_critic"]).backward()
        torch.nn.utils.clip_grad_norm_(L.actor.parameters(), 1.0)
        torch.nn.utils.clip_grad_norm_(L.critic.parameters(), 5.0)
        L.actor_optim.step(); L.critic_optim.step()
    step = med(loss_step)
    routed_a = L.actor.module[0].module.routed if hasattr(L.actor.module[0], "module") else None
    # bare: the same routed networks, trivial loss
    actor_routed = next(m for m in L.actor.modules() if m.__class__.__name__ == "RegimeRouted")
    critic_routed = next(m for m in L.critic.modules() if m.__class__.__name__ == "RegimeRouted")
    A, C = copy.deepcopy(actor_routed), copy.deepcopy(critic_routed)
    oa, oc = torch.optim.Adam(A.parameters(), 1e-4), torch.optim.Adam(C.parameters(), 1e-4)
    def bare_routed():
        out = A(obs, reg); v = C(obs, reg)
        oa.zero_grad(); oc.zero_grad()
        (out.square().mean() + v.square().mean()).backward(); oa.step(); oc.step()
    rows = [(reg.reshape(-1) == r).nonzero().squeeze(1) for r in (0, 1)]
    xs = [obs.index_select(0, r) for r in rows]
    def bare_split():
        loss = 0
        for r in (0, 1):
            loss = (loss + A.networks[r](xs[r]).square().mean()
                    + C.networks[r](xs[r]).square().mean())
        oa.zero_grad(); oc.zero_grad(); loss.backward(); oa.step(); oc.step()
    def fwd_bwd_only():
        loss = 0
        for r in (0, 1):
            loss = (loss + A.networks[r](xs[r]).square().mean()
                    + C.networks[r](xs[r]).square().mean())
        oa.zero_grad(); oc.zero_grad(); loss.backward()
    def adam_only():
        oa.step(); oc.step()
    br, bs, fb, ad = med(bare_routed), med(bare_split), med(fwd_bwd_only), med(adam_only)
    print(f"threads={sys.argv[1]} per minibatch ms: update/32 {full*1e3:.1f}  "
          f"loss-step {step*1e3:.1f}  loss-forward {loss_only*1e3:.1f}  bare-routed {br*1e3:.1f}  "
          f"bare-presplit {bs*1e3:.1f}  fwd+bwd {fb*1e3:.1f}  adam {ad*1e3:.1f}")
