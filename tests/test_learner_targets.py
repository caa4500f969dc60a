"""The learners' targets through the path a training takes (issue 33).

The hand targets of ``test_off_policy``, ``test_ct_ddpg`` and ``test_ppo_algorithm`` call the
losses directly; here the same hand batches go through ``gradient_step`` (PPO: ``update``), and
rounds of transitions go through ``update`` and the replay, with the loss's input captured by a
forward pre-hook: the terminal flags, next regimes and rewards it receives are the
transitions' own, the logged metrics are the loss's values (by hand, or the mean over the
round's updates), and every target network a loss declares exists and, after an update, is
its Polyak average and no longer the online network.
"""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from test_ct_ddpg import _hand_loss, _segment_batch, _untie
from test_ct_ddpg import _learner as _ct_learner
from test_off_policy import TOL, _batch, _ddpg_target, _perturb, _sac_predictions, _sac_target
from test_off_policy import _learner as _off_learner
from test_ppo_algorithm import _constant_critic, _hand_rollout

from oversight_rl.algorithms.ct_ddpg import CTDDPGConfig
from oversight_rl.algorithms.ppo import PPO, PPOConfig
from oversight_rl.models.actor_critic import ModelConfig

OBS = 46
HIGH = (1.0, 1.0, 4.0)
ID = 2  # the observation column that names a transition (a filter coordinate)
# the target networks each loss declares (CT-DDPG: the value network's alone)
TARGETS = {"sac": ("qvalue",), "ddpg": ("actor", "value"), "ct_ddpg": ("value",)}


def _capture(module: torch.nn.Module) -> tuple[list, list]:
    """The inputs and outputs of every call of ``module`` (clones)."""
    inputs, outputs = [], []
    module.register_forward_pre_hook(lambda m, args: inputs.append(args[0].clone()))
    module.register_forward_hook(
        lambda m, args, out: outputs.append({k: v.detach().clone() for k, v in out.items()}))
    return inputs, outputs


def _same(td: TensorDict, batch: TensorDict, *keys) -> None:
    for key in keys:
        assert torch.equal(td[key], batch[key]), key


# ---------------------------------------------------------------------------------- hand batches
def test_sac_gradient_step_gives_the_loss_the_batch_and_logs_the_hand_loss():
    sac = _off_learner("sac", gamma=0.9, alpha_init=0.2)
    _perturb(sac.loss.target_qvalue_network_params, 0.3, seed=1)
    _perturb(sac.loss.actor_network_params, 0.3, seed=2)
    batch = _batch(seed=3)
    expected = (_sac_predictions(sac, batch) - _sac_target(sac, batch, seed=11)).square()
    inputs, _ = _capture(sac.loss)
    torch.manual_seed(11)  # the loss's first draw is the next control
    metrics = sac.gradient_step(batch.clone())
    (td,) = inputs
    _same(td, batch, ("next", "terminated"), ("next", "regime"), ("next", "train_reward"),
          "regime", "control")
    assert metrics["loss_qvalue"] == pytest.approx(float(expected.mean(1).sum()), rel=1e-5)
    assert metrics["alpha"] == pytest.approx(float(sac.loss.log_alpha.detach().exp()))


def test_ddpg_gradient_step_gives_the_loss_the_batch_and_logs_the_hand_target():
    ddpg = _off_learner("ddpg", gamma=0.9)
    _perturb(ddpg.loss.target_actor_network_params, 0.3, seed=1)
    _perturb(ddpg.loss.target_value_network_params, 0.3, seed=2)
    batch = _batch(seed=3)
    target = _ddpg_target(ddpg, batch)
    inputs, outputs = _capture(ddpg.loss)
    metrics = ddpg.gradient_step(batch.clone())
    (td,) = inputs
    _same(td, batch, ("next", "terminated"), ("next", "regime"), ("next", "train_reward"))
    torch.testing.assert_close(outputs[0]["target_value"], target, **TOL)
    assert metrics["target_value"] == pytest.approx(float(target.mean()), abs=1e-5)
    assert metrics["loss_value"] == pytest.approx(float(outputs[0]["loss_value"]), rel=1e-6)


def test_ct_ddpg_gradient_step_gives_the_loss_the_segments_and_logs_the_hand_losses():
    learner = _ct_learner(dtype=torch.float64)
    _untie(learner)
    batch = _segment_batch()
    loss_value, loss_actor = _hand_loss(learner, batch)
    inputs, _ = _capture(learner.loss)
    metrics = learner.gradient_step(batch.clone())
    (td,) = inputs
    _same(td, batch, ("next", "terminated"), ("next", "regime"), ("next", "running_reward"),
          "segment_mask")
    assert metrics["loss_value"] == pytest.approx(float(loss_value), rel=1e-6)
    assert metrics["loss_actor"] == pytest.approx(float(loss_actor), rel=1e-6)
    assert metrics["segment_length"] == pytest.approx((3 + 8 + 20) / 3)


def test_ppo_update_feeds_gae_the_terminal_and_next_regime_and_logs_the_hand_values():
    """The hand rollout of ``test_ppo_algorithm`` (V_Human = 1, V_AI = 3) through ``update``:
    the value targets the loss receives are the hand GAE targets, the metrics are the losses'
    means over the 2 x 2 minibatch steps and the first step's critic loss is the hand one."""
    torch.manual_seed(0)
    ppo = PPO(PPOConfig(epochs=2, minibatch_size=2), ModelConfig(), OBS, HIGH)
    _constant_critic(ppo, (1.0, 3.0))
    rollout = _hand_rollout()
    rollout.set("latent", torch.zeros(1, 4, 3))
    rollout.set("latent_log_prob", torch.zeros(1, 4))
    given = rollout.clone()
    estimated, _ = _capture(ppo.loss.value_estimator)
    inputs, outputs = _capture(ppo.loss)
    metrics = ppo.update(rollout, 0)
    _same(estimated[0], given, ("next", "terminated"), ("next", "regime"))
    a1 = 0.95 * -2.5
    advantage = torch.tensor([1 + 0.95 * a1, a1, -2.5, 3.5])
    value = torch.tensor([1.0, 1.0, 3.0, 1.0])
    target = advantage + value
    first = inputs[0]
    rows = [int((given["observation"][0, :, 0] == o).nonzero()) for o in first["observation"][:, 0]]
    torch.testing.assert_close(first["value_target"].flatten(), target[rows], rtol=0, atol=1e-6)
    standard = (advantage - advantage.mean()) / advantage.std()
    torch.testing.assert_close(first["advantage"].flatten(), standard[rows], rtol=0, atol=1e-5)
    assert outputs[0]["loss_critic"] == pytest.approx(
        float(0.5 * (target[rows] - value[rows]).square().mean()), rel=1e-5)
    assert metrics["updates"] == len(outputs) == 4
    for key in ("loss_critic", "loss_objective", "entropy", "clip_fraction"):
        assert metrics[key] == pytest.approx(sum(float(o[key]) for o in outputs) / 4, rel=1e-6)
    assert metrics["advantage_mean"] == pytest.approx(float(advantage.mean()), abs=1e-6)
    assert metrics["value_target_mean"] == pytest.approx(float(target.mean()), abs=1e-6)
    assert metrics["lr_factor"] == 1.0


# ---------------------------------------------------------------------------------- the replay path
def _rounds(name: str, envs: int = 4) -> list[TensorDict]:
    """Collection rounds ``[envs, steps]`` (warm-up, then one vector step) with the collector's
    keys; column ``ID`` of each observation names its transition, a quarter of the transitions
    are terminal and the regimes change at random."""
    g = torch.Generator().manual_seed(7)
    lengths = (20, 1) if name == "ct_ddpg" else (1, 1)
    out, start = [], 0
    for steps in lengths:
        ids = (1000 * torch.arange(envs)[:, None] + torch.arange(start, start + steps)).float()
        start += steps

        def observation(ids=ids, steps=steps):
            o = torch.randn(envs, steps, OBS, generator=g)
            o[..., 0] = 7.5 * torch.rand(envs, steps, generator=g)
            o[..., ID] = ids
            return o

        control = torch.rand(envs, steps, 3, generator=g) * 2 - 1
        terminated = torch.rand(envs, steps, 1, generator=g) < 0.25
        terminated[0] = False  # no episode ends before the last vector step on every path
        done = terminated.clone()
        if len(out) == len(lengths) - 1:
            done[:, -1] = True  # ... where each path's ends (path 0's truncated)
        reward = 50 * torch.randn(envs, steps, 1, generator=g)
        td = TensorDict({
            "observation": observation(),
            "regime": torch.randint(0, 2, (envs, steps, 1), generator=g),
            "control": control,
            "action": (1 + control) / 2 * torch.tensor(HIGH),
            "next": {"observation": observation(), "regime": torch.randint(0, 2, (envs, steps, 1),
                                                                          generator=g),
                     "reward": reward, "running_reward": reward.clone(),
                     "done": done, "terminated": terminated},
        }, batch_size=[envs, steps])
        out.append(td)
    return out


def _learner(name: str):
    if name == "ct_ddpg":
        config = CTDDPGConfig(minibatch_size=48, buffer_size=256, warmup_steps=20, tau=0.25,
                              critic_lr=1e-2, updates_per_step=2)
        learner = _ct_learner(config=config)
        _perturb(learner.loss.value_network_params, 0.3, seed=1)  # off the tied start
        return learner
    return _off_learner(name, tau=0.25, actor_lr=1e-2, critic_lr=1e-2)


@pytest.mark.parametrize("name", list(TARGETS))
def test_the_loss_receives_the_stored_transitions_and_the_targets_follow_polyak(name):
    learner = _learner(name)
    rounds = _rounds(name)
    source = torch.cat([r.reshape(-1) for r in rounds])
    where = {float(i): j for j, i in enumerate(source["observation"][:, ID])}
    online = {n: getattr(learner.loss, f"{n}_network_params") for n in TARGETS[name]}
    targets = {n: getattr(learner.loss, f"target_{n}_network_params") for n in TARGETS[name]}

    def snapshot(params):
        return {k: v.detach().clone() for k, v in params.flatten_keys(".").items()}

    inputs, _ = _capture(learner.loss)
    steps, moved = [], []
    original = learner.gradient_step

    def gradient_step(batch):  # records each update's metrics and the online networks after it
        steps.append(original(batch))
        moved.append({n: snapshot(p) for n, p in online.items()})
        return steps[-1]

    learner.gradient_step = gradient_step
    with torch.no_grad():
        values = [learner.critic_value(r.clone()).mean(0).flatten() for r in rounds]
    learner.update(rounds[0].clone(), 0)
    assert not inputs  # the warm-up
    before = {n: snapshot(t) for n, t in targets.items()}
    metrics = learner.update(rounds[1].clone(), rounds[0].numel())

    # what the loss received: each row the stored transition of its id
    assert len(inputs) == len(steps) == metrics["updates"] == 2
    seen = 0
    for td in inputs:
        rows = td[td["segment_mask"].squeeze(-1)] if "segment_mask" in td else td
        match = source[[where[float(i)] for i in rows["observation"][:, ID]]]
        _same(rows, match, ("next", "terminated"), ("next", "regime"), "regime", "control")
        if name == "ct_ddpg":
            _same(rows, match, ("next", "running_reward"))
        else:
            torch.testing.assert_close(rows["next", "train_reward"], match["next", "reward"] / 50)
        seen += int(rows["next", "terminated"].sum()) + int(
            (rows["next", "regime"] != rows["regime"]).sum())
    assert seen > 0  # terminal rows and regime switches reached the loss

    # the logged metrics: the mean over the round's updates, the replay and the value check
    # (every path's episode ends at the last vector step: the means over all the steps)
    for key in steps[0]:
        assert metrics[key] == pytest.approx(sum(s[key] for s in steps) / len(steps), rel=1e-6)
    assert metrics["replay_size"] == len(learner.buffer) == source.numel()
    per_step = torch.cat(values)
    assert metrics["value_mean"] == pytest.approx(float(per_step.mean()), rel=1e-5)
    reward = torch.cat([r["next", "reward"] for r in rounds], dim=1).mean(0).flatten() / 50
    to_go = reward.flip(0).cumsum(0).flip(0)
    assert metrics["return_to_go_mean"] == pytest.approx(float(to_go.mean()), rel=1e-5)

    # the declared targets: Polyak averages of the online networks, no longer equal to them
    for n in TARGETS[name]:
        expected = before[n]
        for after in moved:
            expected = {k: 0.75 * v + 0.25 * after[n][k] for k, v in expected.items()}
        now, live = snapshot(targets[n]), snapshot(online[n])
        for k, value in expected.items():
            torch.testing.assert_close(now[k], value, rtol=0, atol=1e-6)
        assert max(float((live[k] - now[k]).abs().max()) for k in now) > 1e-4, n
