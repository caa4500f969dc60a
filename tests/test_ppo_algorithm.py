"""PPO pieces: GAE with the routed critic, the exact log-ratio, the entropy, the schedule and
determinism (docs/model.md section 7.1)."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict

from oversight_rl.algorithms import make_learner
from oversight_rl.algorithms.ppo import PPO, PPOConfig
from oversight_rl.common.schedule import cosine_factor
from oversight_rl.envs.factory import EnvSpec, make_env
from oversight_rl.models.actor_critic import ModelConfig
from oversight_rl.training.collector import RolloutCollector

HIGH = (1.0, 1.0, 4.0)
GAUSS = 0.5 * math.log(2 * math.pi * math.e)


def _constant_critic(ppo: PPO, values: tuple[float, float]) -> None:
    """Make the regime-r critic output ``values[r]`` for every observation."""
    with torch.no_grad():
        for net, v in zip(ppo.critic.module.networks, values):
            head = [m for m in net.modules() if isinstance(m, torch.nn.Linear)][-1]
            head.weight.zero_()
            head.bias.fill_(v)


def _hand_rollout() -> TensorDict:
    """One path, four transitions: a Human -> AI switch inside transition 1, an episode end
    (terminal) at transition 2, and a switch back to AI inside transition 3."""
    reward = torch.tensor([50.0, -100.0, 25.0, 75.0]).reshape(1, 4, 1)
    regime = torch.tensor([0, 0, 1, 0]).reshape(1, 4, 1)
    next_regime = torch.tensor([0, 1, 1, 1]).reshape(1, 4, 1)
    done = torch.tensor([False, False, True, False]).reshape(1, 4, 1)
    obs = torch.randn(1, 4, 46, generator=torch.Generator().manual_seed(0))
    return TensorDict(
        {
            "observation": obs,
            "regime": regime,
            "next": {
                "observation": obs.roll(-1, 1),
                "regime": next_regime,
                "reward": reward,
                "done": done,
                "terminated": done.clone(),
            },
        },
        batch_size=[1, 4],
    )


def test_gae_bootstraps_with_the_next_regimes_critic_and_masks_terminals():
    ppo = PPO(PPOConfig(), ModelConfig(), 46, HIGH)
    _constant_critic(ppo, (1.0, 3.0))  # V_Human = 1, V_AI = 3
    out = ppo.estimate(_hand_rollout())
    # rewards / 50 = (1, -2, 0.5, 1.5); V(o_t) = (1, 1, 3, 1); V(o_{t+1}) = (1, 3, [terminal], 3)
    # deltas: 1 + 1 - 1 = 1;  -2 + 3 - 1 = 0;  0.5 - 3 = -2.5 (not bootstrapped);  1.5 + 3 - 1 = 3.5
    # A_3 = 3.5 (rollout end), A_2 = -2.5 (episode end), A_1 = 0 + 0.95 A_2, A_0 = 1 + 0.95 A_1
    a1 = 0.95 * -2.5
    expected = torch.tensor([1 + 0.95 * a1, a1, -2.5, 3.5]).reshape(1, 4, 1)
    torch.testing.assert_close(out["raw_advantage"], expected, rtol=0, atol=1e-6)
    torch.testing.assert_close(
        out["value_target"],
        expected + torch.tensor([1.0, 1, 3, 1]).reshape(1, 4, 1),
        rtol=0,
        atol=1e-6,
    )
    adv = out["advantage"]
    torch.testing.assert_close(
        adv, (expected - expected.mean()) / expected.std(), rtol=0, atol=1e-5
    )


def test_advantages_are_standardised_over_the_whole_rollout_and_targets_frozen(recommender):
    torch.manual_seed(0)
    env = make_env(EnvSpec(recommender=recommender), 32, "split", seed=3)
    ppo = make_learner({"learner": "ppo", "minibatch_size": 64, "epochs": 3}, {}, 46, HIGH)
    data, _ = RolloutCollector(env, ppo.collection_policy, 6, ppo.rollout_keys).rollout()
    est = ppo.estimate(data.clone())
    assert abs(est["advantage"].mean().item()) < 1e-6
    assert abs(est["advantage"].std().item() - 1.0) < 1e-5

    calls = []
    original = ppo.loss.value_estimator.forward
    ppo.loss.value_estimator.forward = lambda td, **kw: calls.append(1) or original(td, **kw)
    metrics = ppo.update(data.clone(), 0)
    assert len(calls) == 1  # one GAE per rollout, before any step: frozen targets
    assert metrics["updates"] == 3 * math.ceil(32 * 6 / 64)


def test_log_ratio_is_zero_before_the_first_update_and_entropy_is_the_gaussians(recommender):
    """Collection and the loss evaluate the actor on different row counts, which BLAS may round
    differently (by CPU): the log-ratio is zero to float32 rounding, not bit for bit."""
    torch.manual_seed(1)
    env = make_env(EnvSpec(recommender=recommender), 64, "split", seed=4)
    ppo = make_learner({"learner": "ppo", "minibatch_size": 256}, {}, 46, HIGH)
    collector = RolloutCollector(env, ppo.collection_policy, 8, ppo.rollout_keys)
    data = ppo.estimate(collector.rollout()[0])
    flat = data.reshape(-1)
    batch = flat[torch.randperm(flat.shape[0])[:256]]

    dist = ppo.loss.actor_network.get_dist(batch)  # what ClipPPOLoss recomputes
    log_ratio = dist.log_prob(batch["latent"]) - batch["latent_log_prob"]
    assert log_ratio.abs().max().item() < 1e-5
    out = ppo.loss(batch)
    assert abs(out["max_ratio"].item() - 1.0) < 1e-5 and abs(out["kl_approx"].item()) < 1e-9
    assert out["clip_fraction"].item() == 0.0

    expected = (dist.base_dist.scale.log() + GAUSS).sum(-1).mean()
    torch.testing.assert_close(out["entropy"], expected.detach(), rtol=1e-6, atol=0)
    torch.testing.assert_close(out["loss_entropy"], -0.003 * expected, rtol=1e-6, atol=0)
    torch.manual_seed(99)  # a sampled entropy would change with the RNG; the closed form does not
    assert torch.equal(ppo.loss(batch)["entropy"], out["entropy"])


def test_critic_loss_is_half_the_squared_error():
    ppo = PPO(PPOConfig(), ModelConfig(), 46, HIGH)
    _constant_critic(ppo, (1.0, 3.0))
    td = ppo.estimate(_hand_rollout()).reshape(-1)
    # reuse the hand case: V = (1, 1, 3, 1), targets from the GAE test
    loss = ppo.loss(
        td.select(
            "observation",
            "regime",
            "latent",
            "latent_log_prob",
            "advantage",
            "value_target",
            strict=False,
        ).update({"latent": torch.zeros(4, 3), "latent_log_prob": torch.zeros(4)})
    )
    v = torch.tensor([1.0, 1.0, 3.0, 1.0])
    expected = 0.5 * (td["value_target"].squeeze(-1) - v).square().mean()
    torch.testing.assert_close(loss["loss_critic"], expected, rtol=1e-6, atol=0)


def test_learning_rate_schedule_and_its_application():
    start, end = 3_932_160, 11_796_480
    assert cosine_factor(0, start, end, 0.1) == 1.0
    assert cosine_factor(start, start, end, 0.1) == 1.0
    assert cosine_factor((start + end) // 2, start, end, 0.1) == pytest.approx(0.55, abs=1e-12)
    assert cosine_factor(end, start, end, 0.1) == 0.1
    assert cosine_factor(15_728_640, start, end, 0.1) == 0.1
    quarter = start + (end - start) // 4
    assert cosine_factor(quarter, start, end, 0.1) == pytest.approx(
        0.1 + 0.45 * (1 + math.cos(math.pi / 4))
    )
    ppo = PPO(PPOConfig(), ModelConfig(), 46, HIGH)
    ppo.set_learning_rates(end)
    assert ppo.actor_optim.param_groups[0]["lr"] == pytest.approx(3e-5)
    assert ppo.critic_optim.param_groups[0]["lr"] == pytest.approx(5e-5)


def _train_two_rollouts(seed: int, recommender) -> list[torch.Tensor]:
    torch.manual_seed(seed)
    env = make_env(EnvSpec(recommender=recommender), 16, "split", seed=seed + 10)
    ppo = make_learner({"learner": "ppo", "minibatch_size": 32, "epochs": 2}, {}, 46, HIGH)
    collector = RolloutCollector(env, ppo.collection_policy, 4, ppo.rollout_keys)
    for k in range(2):
        ppo.update(collector.rollout()[0], k * 64)
    return [p.detach().clone() for p in [*ppo.actor.parameters(), *ppo.critic.parameters()]]


def test_same_seed_gives_the_same_parameters_after_two_rollouts(recommender):
    first = _train_two_rollouts(5, recommender)
    second = _train_two_rollouts(5, recommender)
    other = _train_two_rollouts(6, recommender)
    assert all(torch.equal(a, b) for a, b in zip(first, second))
    assert not all(torch.equal(a, c) for a, c in zip(first, other))


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("actor_lr", -1.0, r"algo.actor_lr=-1.0 is out of range; allowed: \(0.0, inf\)"),
        ("clip_epsilon", 1.5, r"algo.clip_epsilon"),
        ("epochs", 0, r"algo.epochs=0 is out of range; allowed: integers in \[1, inf\)"),
        ("lr_decay_end", 10, r"algo.lr_decay_end"),
    ],
)
def test_bad_ppo_config_names_the_field(field, value, message):
    with pytest.raises(ValueError, match=message):
        PPO(PPOConfig(**{field: value}), ModelConfig(), 46, HIGH)
