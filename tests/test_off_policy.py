"""SAC and DDPG (docs/model.md section 7.3): critic targets by hand, the temperature clamp,
exploration, regime routing, warm-up and update-to-data ratio, Polyak targets, configuration
checks and the state round trip.

Every network is tiny (``hidden=[8, 8]``) and every batch a handful of rows, so the file runs in
seconds. Hand computations route each row through the network of its regime *one row at a time*
(``_rows``), independently of :class:`~oversight_rl.models.routed.RegimeRouted`; they evaluate
the networks on other row counts than the losses do, which BLAS may round differently, so they
are compared with float32 tolerances. Wherever a hand formula is compared, the test also shows
that the plausible wrong formulas (current instead of next regime, no terminal mask, no entropy
term, online instead of target networks, ...) miss the package's value by far more than that
tolerance, so the comparison can fail.
"""

from __future__ import annotations

import math

import pytest
import torch
from helpers import Z_TEST, assert_mean_close
from scipy import stats
from tensordict import TensorDict
from torch.nn.functional import softplus
from torchrl.envs.utils import ExplorationType, set_exploration_type

from oversight_rl.algorithms import LEARNERS as REGISTRY
from oversight_rl.algorithms import make_learner
from oversight_rl.algorithms.ddpg import DDPG, DDPGConfig, noise_std
from oversight_rl.algorithms.off_policy import REPLAY_KEYS
from oversight_rl.algorithms.sac import SAC, SACConfig
from oversight_rl.models.actor_critic import ModelConfig
from oversight_rl.training.checkpoint import load_checkpoint, save_checkpoint

HIGH = (1.0, 1.0, 4.0)
OBS = 46
MODEL = ModelConfig(hidden=[8, 8])
SMALL = {"minibatch_size": 8, "buffer_size": 64, "warmup_steps": 1}
# every learner of the registry with a replay of single transitions (SAC, DDPG), found there
LEARNERS = {
    name: entry for name, entry in REGISTRY.items()
    if not entry[1].on_policy and entry[1].replay_keys == REPLAY_KEYS
}
KS_P = 6e-5  # the false-alarm rate of one Z_TEST check (seed 0 gives p = 5e-4 for v_0: chance)
TOL = {"rtol": 1e-5, "atol": 1e-5}  # float32 networks on O(1) values, other row counts
# rows of the hand batch: regime changes inside rows 1, 3, 4, 6; terminal rows 2 and 6
# (row 6 also switches regime); row 5 is truncated (done, not terminated: it bootstraps)
REGIME = (0, 0, 1, 1, 0, 1, 0, 1)
NEXT_REGIME = (0, 1, 1, 0, 1, 1, 1, 1)
TERMINATED = (0, 0, 1, 0, 0, 0, 1, 0)
DONE = (0, 0, 1, 0, 0, 1, 1, 0)


# ---------------------------------------------------------------------------------- helpers
def _learner(name: str, seed: int = 0, **overrides):
    """A tiny SAC or DDPG (``SMALL`` settings unless overridden), built after ``manual_seed``."""
    config, cls = LEARNERS[name]
    torch.manual_seed(seed)
    return cls(config(**{**SMALL, **overrides}), MODEL, OBS, HIGH)


def _column(values, dtype=torch.long) -> torch.Tensor:
    return torch.tensor(values, dtype=dtype).reshape(-1, 1)


def _batch(seed: int, regime=REGIME, next_regime=NEXT_REGIME, terminated=TERMINATED,
           done=DONE) -> TensorDict:
    """A replay minibatch (the keys the losses read) with the given regimes and episode ends."""
    g = torch.Generator().manual_seed(seed)
    n = len(regime)
    return TensorDict(
        {
            "observation": torch.randn(n, OBS, generator=g),
            "regime": _column(regime),
            "control": torch.rand(n, 3, generator=g) * 2 - 1,
            "next": {
                "observation": torch.randn(n, OBS, generator=g),
                "regime": _column(next_regime),
                "train_reward": torch.randn(n, 1, generator=g),
                "done": _column(done, torch.bool),
                "terminated": _column(terminated, torch.bool),
            },
        },
        batch_size=[n],
    )


def _rollout(seed: int, envs: int) -> TensorDict:
    """One collection round ``[envs, 1]`` with the collector's keys (raw rewards ~ 50)."""
    g = torch.Generator().manual_seed(seed)
    control = torch.rand(envs, 1, 3, generator=g) * 2 - 1
    done = torch.rand(envs, 1, 1, generator=g) < 0.25
    return TensorDict(
        {
            "observation": torch.randn(envs, 1, OBS, generator=g),
            "regime": torch.randint(0, 2, (envs, 1, 1), generator=g),
            "control": control,
            "action": (1 + control) / 2 * torch.tensor(HIGH),
            "next": {
                "observation": torch.randn(envs, 1, OBS, generator=g),
                "regime": torch.randint(0, 2, (envs, 1, 1), generator=g),
                "reward": 50 * torch.randn(envs, 1, 1, generator=g),
                "done": done,
                "terminated": done.clone(),
            },
        },
        batch_size=[envs, 1],
    )


def _observations(n: int, seed: int = 0) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    return TensorDict(
        observation=torch.randn(n, OBS, generator=g),
        regime=torch.randint(0, 2, (n, 1), generator=g),
        batch_size=[n],
    )


def _rows(routed, x: torch.Tensor, regime: torch.Tensor) -> torch.Tensor:
    """Routing by hand: row ``j`` through ``routed.networks[regime[j]]``, one row at a time."""
    rows = [routed.networks[int(r)](x[j : j + 1]) for j, r in enumerate(regime.flatten())]
    return torch.cat(rows)


def _perturb(params, scale: float, seed: int) -> None:
    """Add ``N(0, scale^2)`` noise in place to every tensor of a parameter TensorDict."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in params.values(True, True):
            p.add_(scale * torch.randn(p.shape, generator=g))


def _trained(learner):
    """The trained parameter TensorDicts of the loss (actor, critic; SAC: both twins)."""
    return {
        name: params for name, params in learner.loss.named_children()
        if name.endswith("_network_params") and not name.startswith("target_")
    }


def _targets(learner):
    """``(online, target)`` parameter pairs of the loss's Polyak targets."""
    children = dict(learner.loss.named_children())
    return [
        (children[name.removeprefix("target_")], params) for name, params in children.items()
        if name.startswith("target_")
    ]


def _snapshot(params) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in params.flatten_keys(".").items()}


def _run(learner, rounds: int, envs: int = 4, seed: int = 0) -> list[dict]:
    """``rounds`` collection rounds of a fake rollout, as the training loop drives them."""
    metrics = []
    for k in range(rounds):
        learner.before_collect(k * envs, 1000)
        metrics.append(learner.update(_rollout(seed + k, envs), k * envs))
    return metrics


def _through_file(state: dict, tmp_path) -> dict:
    """``state`` written and read back as a sealed training checkpoint (``weights_only`` load)."""
    save_checkpoint(tmp_path / "state.pt", {"learner": state})
    return load_checkpoint(tmp_path / "state.pt")["learner"]


def _assert_same_state(a, b, where: str = "state") -> None:
    """Two nested state dicts are equal, tensors bit for bit (generator states included)."""
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and torch.equal(a, b), where
    elif isinstance(a, dict):
        assert set(a) == set(b), where
        for key in a:
            _assert_same_state(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same_state(x, y, f"{where}[{i}]")
    else:
        assert a == b, where


def _assert_same_resumable_state(a, b) -> None:
    """Same ``state_dict`` (the replay by its stored transitions: the storage rows past its
    length are uninitialised memory; the replay generator by the buffer's own ``_rng``, see
    :func:`test_replay_generator_entry_stays_the_buffers_after_a_resume`) and the same replay
    contents."""
    sa, sb = a.state_dict(), b.state_dict()
    replay_a, replay_b = sa.pop("replay"), sb.pop("replay")
    sa.pop("replay_generator"), sb.pop("replay_generator")
    _assert_same_state(sa, sb)
    for key in ("_rng", "_writer", "_sampler", "_batch_size"):
        _assert_same_state(replay_a[key], replay_b[key], f"replay.{key}")
    assert bool((a.buffer[:] == b.buffer[:]).all())


def _deterministic_controls(learner, td: TensorDict) -> torch.Tensor:
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        return learner.actor(td.clone())["control"]


# ---------------------------------------------------------------------------------- SAC target
def _bootstrap(batch: TensorDict, gamma: float, next_value: torch.Tensor, mask: bool = True):
    """``r + gamma (1 - terminated) next_value`` per row (``mask=False``: no terminal mask)."""
    live = (~batch["next", "terminated"]).flatten() if mask else torch.ones_like(next_value)
    return batch["next", "train_reward"].flatten() + gamma * live * next_value


def _sac_target(sac: SAC, batch: TensorDict, seed: int, route=("next", "regime"), mask=True,
                entropy=True, critics="target", reduce="min") -> torch.Tensor:
    """``r + gamma (1 - terminated) (min_i Qbar_i(o', v') - alpha log pi(v'|o'))`` by hand, with
    ``v' = tanh(loc + scale eps)`` and ``eps`` the first ``randn`` after ``manual_seed(seed)``
    (the loss's first draw). The keyword arguments select the wrong variants."""
    obs, regime = batch["next", "observation"], batch[route]
    gaussian = sac.actor.module[0].module  # RoutedGaussianParams
    torch.manual_seed(seed)
    with torch.no_grad():
        loc, log_std = _rows(gaussian.routed, obs, regime).chunk(2, dim=-1)
        scale = log_std.clamp(MODEL.log_std_min, MODEL.log_std_max).exp()
        y = loc + scale * torch.randn(loc.shape)
        v = torch.tanh(y)
        log_jacobian = 2.0 * (math.log(2.0) - y - softplus(-2.0 * y))  # log(1 - tanh(y)^2)
        log_pi = (torch.distributions.Normal(loc, scale).log_prob(y) - log_jacobian).sum(-1)
        params = (sac.loss.target_qvalue_network_params if critics == "target"
                  else sac.loss.qvalue_network_params)
        q = torch.stack([_q(sac, params[i], obs, regime, v) for i in range(2)])
        q = q.min(0).values if reduce == "min" else q.mean(0)
        soft = q - (sac.alpha * log_pi if entropy else 0.0)
        return _bootstrap(batch, sac.config.gamma, soft, mask)


def _q(sac: SAC, params, obs, regime, control) -> torch.Tensor:
    """One twin critic's ``Q(o, v)`` with the given parameters, routed by hand."""
    with params.to_module(sac.loss.qvalue_network):
        routed = sac.loss.qvalue_network.module.routed
        return _rows(routed, torch.cat([obs, control], dim=-1), regime).flatten()


def _sac_predictions(sac: SAC, batch: TensorDict) -> torch.Tensor:
    """``[2, n]``: both online twin critics on ``(o, v)``, routed by the current regime."""
    with torch.no_grad():
        return torch.stack([
            _q(sac, sac.loss.qvalue_network_params[i], batch["observation"], batch["regime"],
               batch["control"])
            for i in range(2)
        ])


def test_sac_critic_target_by_hand_bootstraps_with_the_next_regime_and_masks_terminals():
    """Pins SACLoss's critic target and its reduction on a batch with regime switches, terminal
    and truncated rows, gamma = 0.9 and alpha = 0.2: the per-row ``td_error`` is
    ``max_i |Q_i(o, v) - target|`` and ``loss_qvalue = sum_i mean((Q_i(o, v) - target)^2)``,
    the next control drawn from the *current* actor on the next observation (no target actor)
    and scored by the target critics, all routed by the *next* regime. The target critics are
    moved away from the online ones, so using the online critics would show."""
    sac = _learner("sac", gamma=0.9, alpha_init=0.2)
    _perturb(sac.loss.target_qvalue_network_params, 0.3, seed=1)
    _perturb(sac.loss.actor_network_params, 0.3, seed=2)  # make the two regimes' actors differ
    batch = _batch(seed=3)
    td = batch.clone()
    torch.manual_seed(11)  # the loss's first draw is the next control
    out = sac.loss(td)

    target = _sac_target(sac, batch, seed=11)
    pred = _sac_predictions(sac, batch)
    expected_loss = (pred - target).square().mean(1).sum()
    torch.testing.assert_close(out["loss_qvalue"].detach(), expected_loss, **TOL)
    td_error = (pred - target).abs().max(0).values
    torch.testing.assert_close(td["td_error"].flatten(), td_error, **TOL)
    terminal = batch["next", "terminated"].flatten()
    torch.testing.assert_close(target[terminal], batch["next", "train_reward"].flatten()[terminal])

    wrong = {
        "current regime": {"route": "regime"},
        "no terminal mask": {"mask": False},
        "no alpha log pi": {"entropy": False},
        "online critics": {"critics": "online"},
        "mean of the twins": {"reduce": "mean"},
    }
    for what, kwargs in wrong.items():
        loss = (pred - _sac_target(sac, batch, seed=11, **kwargs)).square().mean(1).sum()
        assert abs(loss - expected_loss) > 1e3 * TOL["atol"], what
    other_seed = (pred - _sac_target(sac, batch, seed=12)).square().mean(1).sum()
    assert abs(other_seed - expected_loss) > 1e3 * TOL["atol"]  # the seeding is what matches


# ---------------------------------------------------------------------------------- DDPG target
def _ddpg_target(ddpg: DDPG, batch: TensorDict, route=("next", "regime"), mask=True,
                 targets=True) -> torch.Tensor:
    """``r + gamma (1 - terminated) Qbar(o', mubar(o'))`` by hand (``targets=False``: the online
    networks; ``route``/``mask``: the wrong variants)."""
    loss = ddpg.loss
    actor = loss.target_actor_network_params if targets else loss.actor_network_params
    critic = loss.target_value_network_params if targets else loss.value_network_params
    obs, regime = batch["next", "observation"], batch[route]
    with torch.no_grad(), actor.to_module(loss.actor_network), critic.to_module(loss.value_network):
        mu = torch.tanh(_rows(loss.actor_network.module.routed, obs, regime))
        q = _rows(loss.value_network.module.routed, torch.cat([obs, mu], -1), regime).flatten()
    return _bootstrap(batch, ddpg.config.gamma, q, mask)


def test_ddpg_critic_target_by_hand_uses_the_target_networks_of_the_next_regime():
    """Pins DDPGLoss's per-row ``target_value`` and ``loss_value = mean((Q(o, v) - target)^2)``
    (gamma = 0.9): target actor and target critic on the next observation, routed by the next
    regime; terminal rows are the reward alone, the truncated row bootstraps. Both targets are
    moved away from the online networks."""
    ddpg = _learner("ddpg", gamma=0.9)
    _perturb(ddpg.loss.target_actor_network_params, 0.3, seed=1)
    _perturb(ddpg.loss.target_value_network_params, 0.3, seed=2)
    batch = _batch(seed=3)
    out = ddpg.loss(batch.clone())

    target = _ddpg_target(ddpg, batch)
    torch.testing.assert_close(out["target_value"], target, **TOL)
    loss = ddpg.loss
    with torch.no_grad(), loss.value_network_params.to_module(loss.value_network):
        pred = _rows(loss.value_network.module.routed,
                     torch.cat([batch["observation"], batch["control"]], -1),
                     batch["regime"]).flatten()
    torch.testing.assert_close(out["pred_value"], pred, **TOL)
    torch.testing.assert_close(out["loss_value"].detach(), (pred - target).square().mean(), **TOL)
    terminal = batch["next", "terminated"].flatten()
    torch.testing.assert_close(target[terminal], batch["next", "train_reward"].flatten()[terminal])

    wrong = {"current regime": {"route": "regime"}, "no terminal mask": {"mask": False},
             "online networks": {"targets": False}}
    for what, kwargs in wrong.items():
        gap = (_ddpg_target(ddpg, batch, **kwargs) - target).abs().max()
        assert gap > 1e3 * TOL["atol"], what


# ---------------------------------------------------------------------------------- temperature
@pytest.mark.parametrize(
    ("target_entropy", "alpha_init", "bound"),
    [(100.0, 0.2, "alpha_max"), (-100.0, 0.01, "alpha_min")],
    ids=["pushed-up", "pushed-down"],
)
def test_temperature_is_clamped_after_every_update(target_entropy, alpha_init, bound):
    """With ``alpha_lr = 10`` one Adam step moves ``log alpha`` by about 10, far past the bound
    the target entropy pushes it to (``+100``: up, ``-100``: down); after every gradient step
    ``sac.alpha`` (and the logged ``alpha``) stays in ``[alpha_min, alpha_max]`` and sits on
    that bound (float32 exp/log rounding: rtol 1e-6)."""
    sac = _learner("sac", alpha_init=alpha_init, alpha_min=1e-3, alpha_max=0.2, alpha_lr=10.0,
                   target_entropy=target_entropy)
    low, high = sac.config.alpha_min, sac.config.alpha_max
    for k in range(3):
        metrics = sac.gradient_step(_batch(seed=k))
        for alpha in (sac.alpha, metrics["alpha"]):
            assert low * (1 - 1e-6) <= alpha <= high * (1 + 1e-6)
        assert sac.alpha == pytest.approx(getattr(sac.config, bound), rel=1e-6)


# ---------------------------------------------------------------------------------- exploration
def test_ddpg_noise_schedule_is_linear_over_80_percent_of_the_budget_then_constant():
    """``noise_std`` is 0.25 -> 0.05 linear over the first 80% of the budget, then 0.05 (beyond
    the budget too); DDPG's ``before_collect`` uses uniform controls during the 2 warm-up vector
    steps and the noise mode with exactly that std afterwards."""
    total = 1000
    points = {0: 0.25, 100: 0.225, 400: 0.15, 700: 0.075, 799: 0.05 + 0.2 / 800, 800: 0.05,
              900: 0.05, 1000: 0.05, 1500: 0.05}
    for n, std in points.items():
        assert noise_std(n, total, 0.25, 0.05, 0.8) == pytest.approx(std, abs=1e-12), n

    ddpg = _learner("ddpg", warmup_steps=2)
    policy = ddpg.collection_policy
    for k in range(2):
        ddpg.before_collect(4 * k, total)
        assert (policy.mode, policy.std) == ("uniform", 0.0)
        ddpg.update(_rollout(k, 4), 4 * k)
    for n, std in points.items():
        ddpg.before_collect(n, total)
        assert policy.mode == "noise" and policy.std == pytest.approx(std, abs=1e-12), n


@pytest.mark.parametrize("name", LEARNERS)
def test_warmup_controls_are_uniform_in_the_box(name):
    """20,000 warm-up draws (seed 0): ``v`` is ``U[-1, 1]`` per component (Kolmogorov-Smirnov,
    p above ``KS_P``), the physical action is ``high (1 + v) / 2`` inside ``[0, high]``, with
    means within ``Z_TEST`` standard errors of ``high / 2``."""
    learner = _learner(name, warmup_steps=5)
    learner.before_collect(0, 1000)
    torch.manual_seed(0)
    out = learner.collection_policy(_observations(20_000))
    v, u = out["control"], out["action"]
    high = torch.tensor(HIGH)
    torch.testing.assert_close(u, high * (1 + v) / 2, rtol=0, atol=1e-6)
    assert bool((u >= 0).all()) and bool((u <= high).all())
    for j in range(3):
        assert_mean_close(u[:, j], HIGH[j] / 2, what=f"mean of u_{j}")
        ks = stats.kstest(v[:, j].double().numpy(), "uniform", args=(-1.0, 2.0))
        assert ks.pvalue > KS_P, (j, ks)


def test_ddpg_noise_is_gaussian_around_the_actor_and_clipped():
    """In the noise mode at 40% of the budget (std 0.15, seed 0, 20,000 rows) the controls are
    ``clip(mu(o) + 0.15 N(0, 1), -1, 1)``: the first two components (``mu`` near 0, never
    clipped) deviate from the deterministic actor with a standard deviation within ``Z_TEST``
    standard errors (``std / sqrt(2 n)``) of 0.15; the third (``mu`` near -0.95) is clipped at
    -1 in the Gaussian's expected share of rows (binomial, ``Z_TEST`` standard errors) and never
    below; every action is inside ``[0, high]``."""
    ddpg = _learner("ddpg")
    ddpg.update(_rollout(0, 4), 0)  # past the single warm-up step
    ddpg.before_collect(400, 1000)
    td = _observations(20_000)
    mu = _deterministic_controls(ddpg, td)
    torch.manual_seed(0)
    with torch.no_grad():
        out = ddpg.collection_policy(td.clone())
    v, u, n = out["control"], out["action"], td.shape[0]
    assert ddpg.collection_policy.std == pytest.approx(0.15)
    assert bool((v.abs() <= 1).all())
    assert bool((u >= 0).all()) and bool((u <= torch.tensor(HIGH)).all())
    deviation = (v - mu)[:, :2]
    assert bool((v[:, :2].abs() < 1).all())
    assert abs(deviation.std().item() - 0.15) <= Z_TEST * 0.15 / math.sqrt(2 * 2 * n)
    assert_mean_close(deviation.flatten(), 0.0, what="noise mean")
    clipped = (v[:, 2] == -1.0).double()
    share = torch.distributions.Normal(0.0, 1.0).cdf((-1 - mu[:, 2].double()) / 0.15)
    p = share.mean().item()
    assert 0.2 < p < 0.5  # the check below is about a real clipping mass
    assert abs(clipped.mean().item() - p) <= Z_TEST * math.sqrt(p * (1 - p) / n)


# ---------------------------------------------------------------------------------- routing
@pytest.mark.parametrize("regime", [0, 1])
@pytest.mark.parametrize("name", LEARNERS)
def test_a_single_regime_batch_only_moves_that_regimes_networks(name, regime):
    """After a mixed-regime step (so Adam holds momentum for both regimes), a step on a batch
    whose current and next regimes are all ``regime`` changes that regime's actor and critics
    (SAC: each twin) and leaves every parameter of the other regime bit-identical: routing gives
    it no gradient at all (a zero gradient would still move it through Adam's momentum). The
    deployed ``learner.actor`` shows the same. Targets are not stepped here (no Polyak)."""
    learner = _learner(name, actor_lr=1e-2, critic_lr=1e-2)
    learner.gradient_step(_batch(seed=0))
    before = {k: _snapshot(p) for k, p in _trained(learner).items()}
    actor_before = {k: v.clone() for k, v in learner.actor.state_dict().items()}
    same = (regime,) * 8
    learner.gradient_step(_batch(seed=1, regime=same, next_regime=same))
    mine, other = f"routed.networks.{regime}.", f"routed.networks.{1 - regime}."
    for what, params in _trained(learner).items():
        after = _snapshot(params)
        for key in after:
            if other in key:
                assert torch.equal(after[key], before[what][key]), (what, key)
        moved = torch.stack([  # per weight tensor, per twin (SAC critics are stacked [2, ...])
            (after[k] - before[what][k]).abs().flatten(-2).amax(-1)
            for k in after if mine in k and k.endswith("weight")
        ]).amax(0)
        assert bool((moved > 0).all()), (what, moved)
    for key, value in learner.actor.state_dict().items():
        assert torch.equal(value, actor_before[key]) == (other in key), key


# ---------------------------------------------------------------------------------- replay loop
@pytest.mark.parametrize("name", LEARNERS)
def test_warmup_and_update_to_data_ratio(name):
    """``warmup_steps = 3``, ``updates_per_step = 2``, 4 environments, a replay of 12: no update
    (and no loss metric) in the 3 uniform warm-up rounds, then exactly 2 updates per round; the
    replay grows by 4 per round up to 12 and then keeps the newest 12 transitions, with the
    training reward ``reward / 50``."""
    learner = _learner(name, warmup_steps=3, updates_per_step=2, buffer_size=12, minibatch_size=4)
    explore = learner.exploration(0, 1000)[0]
    rollouts = [_rollout(k, 4) for k in range(5)]
    for k, rollout in enumerate(rollouts):
        learner.before_collect(4 * k, 1000)
        assert learner.collection_policy.mode == ("uniform" if k < 3 else explore), k
        metrics = learner.update(rollout.clone(), 4 * k)
        assert learner.updates == 2 * max(0, k - 2), k
        critic_losses = [key for key in metrics if key.startswith("loss_") and key != "loss_actor"]
        assert ("loss_actor" in metrics) == bool(critic_losses) == (k >= 3), (k, metrics)
        assert metrics["replay_size"] == len(learner.buffer) == min(4 * (k + 1), 12)
        if k >= 3:
            assert metrics["updates"] == 2
    stored = learner.buffer[:]
    newest = torch.cat([r.reshape(-1) for r in rollouts[2:]])
    mine = stored["observation"][:, 0].argsort()  # the storage order is not the point
    theirs = newest["observation"][:, 0].argsort()
    torch.testing.assert_close(stored["observation"][mine], newest["observation"][theirs],
                               rtol=0, atol=0)
    torch.testing.assert_close(stored["next", "train_reward"][mine],
                               newest["next", "reward"][theirs] / 50.0)


@pytest.mark.parametrize("name", LEARNERS)
def test_targets_follow_polyak_with_tau(name):
    """With ``tau = 0.25`` and one update per vector step, each target after the update is
    ``(1 - tau) target + tau online`` (targets start as copies of the online networks); the
    online networks moved by much more than the tolerance, so ``tau <-> 1 - tau`` would show."""
    learner = _learner(name, tau=0.25, updates_per_step=1, actor_lr=1e-2, critic_lr=1e-2)
    learner.update(_rollout(0, 8), 0)  # warm-up: no update
    pairs = _targets(learner)
    old = [_snapshot(target) for _, target in pairs]
    for (online, target), start in zip(pairs, old):
        for key, value in _snapshot(online).items():
            assert torch.equal(value, start[key]), key
    learner.update(_rollout(1, 8), 8)
    for (online, target), start in zip(pairs, old):
        new_online, new_target = _snapshot(online), _snapshot(target)
        assert max((new_online[k] - start[k]).abs().max().item() for k in start) > 1e-3
        for key in start:
            torch.testing.assert_close(new_target[key], 0.75 * start[key] + 0.25 * new_online[key],
                                       rtol=0, atol=1e-6)


# ---------------------------------------------------------------------------------- configs
@pytest.mark.parametrize(
    ("config", "kwargs", "field"),
    [
        (SACConfig, {"buffer_size": 4, "minibatch_size": 8}, "algo.buffer_size"),
        (SACConfig, {"tau": 0.0}, "algo.tau"),
        (SACConfig, {"tau": 1.5}, "algo.tau"),
        (SACConfig, {"alpha_init": 0.5}, "algo.alpha_init"),
        (DDPGConfig, {"noise_decay_fraction": 0.0}, "algo.noise_decay_fraction"),
        (DDPGConfig, {"warmup_steps": 0}, "algo.warmup_steps"),
    ],
)
def test_bad_off_policy_config_names_the_field(config, kwargs, field):
    """Out-of-range settings raise ``ValueError`` naming the field, from the dataclass and from
    ``make_learner``'s plain-dict path."""
    with pytest.raises(ValueError, match=rf"^{field}="):
        config(**kwargs)
    with pytest.raises(ValueError, match=rf"^{field}="):
        make_learner({"learner": config().learner, **kwargs}, {"hidden": [8]}, OBS, HIGH)


def test_unknown_learner_is_refused():
    """``make_learner`` refuses an unknown ``algo.learner`` and says which are allowed."""
    allowed = (r"algo.learner='nope' is unknown; allowed: \['ct_ddpg', 'ddpg', 'marl_ppo', "
               r"'network_ppo', 'ppo', 'sac'\]")
    with pytest.raises(ValueError, match=allowed):
        make_learner({"learner": "nope"}, {}, OBS, HIGH)


# ---------------------------------------------------------------------------------- state
@pytest.mark.parametrize("name", LEARNERS)
def test_state_round_trip_resumes_exactly(name, tmp_path):
    """``state_dict`` -> a sealed checkpoint file -> a learner built under another seed ->
    ``load_state_dict``: same actor outputs, replay contents, counters and (SAC) alpha, the
    same next replay minibatch whatever the global generator does, and one more round of
    updates on the same data and global seed gives bit-identical networks, targets and
    optimiser states as the uninterrupted learner (same process, same computation) -- also
    after a second resume. (The file matters: an in-process ``state_dict`` shares the Adam
    state tensors, which ``Optimizer.load_state_dict`` does not copy.)"""
    first = _learner(name, seed=0)
    _run(first, 3)
    td = _observations(16, seed=5)
    learner = first
    for k in range(2):  # resume twice
        resumed = _learner(name, seed=1 + k)
        expected = _deterministic_controls(first, td)
        assert not torch.equal(_deterministic_controls(resumed, td), expected)
        resumed.load_state_dict(_through_file(learner.state_dict(), tmp_path))

        assert torch.equal(_deterministic_controls(resumed, td), expected)
        assert (resumed.vector_steps, resumed.updates) == (first.vector_steps, first.updates)
        if hasattr(first, "alpha"):  # SAC's temperature
            assert resumed.alpha == first.alpha
        assert bool((first.buffer[:] == resumed.buffer[:]).all())
        torch.manual_seed(100)
        batch = first.buffer.sample()
        torch.manual_seed(200)
        assert bool((batch == resumed.buffer.sample()).all())

        for one in (first, resumed):
            torch.manual_seed(7 + k)
            one.update(_rollout(9 + k, 4), 12 + 4 * k)
        _assert_same_resumable_state(first, resumed)
        learner = resumed
    assert first.updates == 4 + 2 * 2


@pytest.mark.parametrize("name", LEARNERS)
def test_replay_generator_entry_stays_the_buffers_after_a_resume(name, tmp_path):
    """``state_dict()["replay_generator"]`` is documented as the state of the replay's own
    generator: it equals the buffer's generator state (``["replay"]["_rng"]``) before a resume
    and must still do so after one (and a few more minibatch draws)."""
    first = _learner(name, seed=0)
    _run(first, 2)
    state = first.state_dict()
    assert torch.equal(state["replay_generator"], state["replay"]["_rng"][0])
    resumed = _learner(name, seed=1)
    resumed.load_state_dict(_through_file(state, tmp_path))
    resumed.buffer.sample()
    state = resumed.state_dict()
    assert torch.equal(state["replay_generator"], state["replay"]["_rng"][0])


@pytest.mark.parametrize("name", LEARNERS)
def test_policy_state_holds_the_actor_and_reproduces_deployment(name, tmp_path):
    """``policy_state_dict`` holds only the actor; loaded into a fresh learner it reproduces the
    trained learner's deterministic physical actions (SAC: ``high (1 + tanh(loc)) / 2``, the
    squashed mean) and restores nothing else (empty replay, no updates)."""
    trained = _learner(name, seed=0, actor_lr=1e-2)
    _run(trained, 3)
    state = trained.policy_state_dict()
    assert set(state) == {"actor"}
    assert set(state["actor"]) == set(trained.actor.state_dict())
    fresh = _learner(name, seed=1)
    td = _observations(16, seed=5)
    before = fresh.deploy_policy()(td.clone())["action"]
    fresh.load_state_dict(_through_file(state, tmp_path))
    expected = trained.deploy_policy()(td.clone())["action"]
    assert not torch.equal(before, expected)
    assert torch.equal(fresh.deploy_policy()(td.clone())["action"], expected)
    assert (len(fresh.buffer), fresh.updates, fresh.vector_steps) == (0, 0, 0)
    if isinstance(trained, SAC):
        with torch.no_grad():
            loc = trained.actor.module[0](td.clone())["loc"]
        torch.testing.assert_close(expected, torch.tensor(HIGH) * (1 + torch.tanh(loc)) / 2)
