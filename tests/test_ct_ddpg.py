"""CT-DDPG (docs/model.md section 7.4): the segment loss by hand, its gradient flow, the terminal
value form ``V = g(x)/50 + (T - t) v``, the segment replay's sampling law, the initialisation
(tied regimes, zero filter weights, the Human control centres), the configuration checks and
the environment's ``running_reward``.

Every network is tiny (``hidden=[8, 8]``) and every batch a few segments, so the file runs in
seconds. The hand computation of the loss (``_hand_loss``) routes each decision through the
sub-network of its own regime *one row at a time*, with plain torch calls on
``learner.loss.{value,rate,actor}_network.module.routed.networks[r]`` under the loss's parameter
TensorDicts, independently of :class:`~oversight_rl.models.routed.RegimeRouted` and of
:class:`~oversight_rl.models.continuous_time.TerminalValue`'s ``forward``. That learner is built
in float64 (``torch.set_default_dtype``), so the package and the hand values agree to rounding
and the 1e-6 relative comparison has ample room; every plausible wrong formula (online instead
of target bootstrap, no terminal value, summing past the mask, the wrong regime's network,
an uncentred advantage, ...) is shown to miss the package's value by far more than that.
"""

from __future__ import annotations

import io
from contextlib import contextmanager

import pytest
import torch
from scipy import stats
from tensordict import TensorDict
from torchrl.envs.utils import step_mdp

from oversight_rl.algorithms.ct_ddpg import CTDDPG, SEGMENT_KEYS, CTDDPGConfig
from oversight_rl.algorithms.segments import DRAWN, MASK, SegmentReplay
from oversight_rl.envs.factory import EnvSpec, make_env
from oversight_rl.envs.transforms import filter_columns
from oversight_rl.models.actor_critic import ModelConfig
from oversight_rl.models.continuous_time import make_value_network
from oversight_rl.physics.params import REWARD_COMPONENTS, ModelParams

HIGH = (1.0, 1.0, 4.0)
OBS = 46
MODEL = ModelConfig(hidden=[8, 8])
PARAMS = ModelParams()
SCALE = 50.0  # algo.reward_scale
T = PARAMS.horizon
DELTA = PARAMS.decision_interval
FILTERS = filter_columns(40)
SMALL = {"minibatch_size": 8, "buffer_size": 256, "warmup_steps": 20}
RTOL = 1e-6  # the brief's relative tolerance on the float64 losses
P_MIN = 1e-4  # the false-alarm rate of one chi-square check
L_MAX = 20  # segment_max, the padded batch length
# the hand batch: (drawn length, index of the terminal decision or None, regimes r_0 .. r_L of
# the path's observations o_0 .. o_L; decision j is (o_j, r_j) -> (o_{j+1}, r_{j+1}))
SEGMENTS = (
    # (a) cut at a terminal: 3 of 7 drawn decisions, Vbar = g(x) / 50 on the terminal's next
    # observation; the decisions after it belong to the next episode (and its regimes)
    (7, 2, (0, 0, 0, 0) + (1,) * 17),
    # (b) crosses a Human -> AI switch at decision 2 (r_3 = 1), ends in the AI regime
    (8, None, (0, 0, 0) + (1,) * 18),
    # (c) full length, non-terminal; switches back at the last decision (r_20 != r_19), so the
    # target must use the next regime's network
    (L_MAX, None, (1,) * 12 + (0,) * 8 + (1,)),
)


# ---------------------------------------------------------------------------------- helpers
@contextmanager
def _default_dtype(dtype: torch.dtype):
    """Networks built inside get parameters of ``dtype``."""
    previous = torch.get_default_dtype()
    torch.set_default_dtype(dtype)
    try:
        yield
    finally:
        torch.set_default_dtype(previous)


def _learner(seed: int = 0, config: CTDDPGConfig | None = None, model: ModelConfig = MODEL,
             dtype: torch.dtype = torch.float32) -> CTDDPG:
    """A tiny CT-DDPG (``SMALL`` settings) built after ``manual_seed(seed)`` with parameters of
    ``dtype``."""
    torch.manual_seed(seed)
    with _default_dtype(dtype):
        return CTDDPG(config or CTDDPGConfig(**SMALL), model, OBS, HIGH, PARAMS)


def _perturb(params, scale: float, seed: int) -> None:
    """Add ``N(0, scale^2)`` noise in place to every tensor of a parameter TensorDict."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in params.values(True, True):
            p.add_(scale * torch.randn(p.shape, generator=g, dtype=torch.float64).to(p.dtype))


def _untie(learner: CTDDPG) -> None:
    """Move every network away from its initialisation (the regimes then differ, the filter
    weights are non-zero) and the target value network away from the online one."""
    loss = learner.loss
    _perturb(loss.value_network_params, 0.3, seed=1)
    _perturb(loss.rate_network_params, 0.3, seed=2)
    _perturb(loss.actor_network_params, 0.3, seed=3)
    _perturb(loss.target_value_network_params, 0.6, seed=4)


def _segment_batch(seed: int = 5, segments=SEGMENTS, dtype=torch.float64) -> TensorDict:
    """The hand batch ``[S, L_MAX]`` of ``segments`` (see ``SEGMENTS``): each row is a path
    ``o_0 .. o_L`` with ``t`` in ``[0, 7.5]`` (the terminal's next observation too, so that the
    terminal value is not implied by ``t = T``), non-zero filter columns, random controls and
    random raw running rewards (``3 N(0, 1)``); ``segment_mask`` true on the decisions up to
    the terminal (included) or the drawn length."""
    g = torch.Generator().manual_seed(seed)
    n = len(segments)
    path = torch.randn(n, L_MAX + 1, OBS, generator=g, dtype=dtype)
    path[..., 0] = 7.5 * torch.rand(n, L_MAX + 1, generator=g, dtype=dtype)
    path[..., 1] = 2.0 * torch.randn(n, L_MAX + 1, generator=g, dtype=dtype)
    regime = torch.tensor([r for _, _, r in segments]).reshape(n, L_MAX + 1, 1)
    terminated = torch.zeros(n, L_MAX, 1, dtype=torch.bool)
    mask = torch.zeros(n, L_MAX, 1, dtype=torch.bool)
    for s, (drawn, terminal, _) in enumerate(segments):
        if terminal is not None:
            terminated[s, terminal] = True
        mask[s, : drawn if terminal is None else terminal + 1] = True
    return TensorDict(
        {
            "observation": path[:, :-1].clone(),
            "regime": regime[:, :-1].clone(),
            "control": torch.rand(n, L_MAX, 3, generator=g, dtype=dtype) * 2 - 1,
            "next": {
                "observation": path[:, 1:].clone(),
                "regime": regime[:, 1:].clone(),
                "running_reward": 3.0 * torch.randn(n, L_MAX, 1, generator=g, dtype=dtype),
                "terminated": terminated,
            },
            MASK: mask,
            DRAWN: torch.tensor([d for d, _, _ in segments]).reshape(n, 1, 1).repeat(1, L_MAX, 1),
        },
        batch_size=[n, L_MAX],
    )


def _net(module, regime: int):
    """The routed sub-network of ``regime`` inside a loss network."""
    return module.module.routed.networks[regime]


def _hand_loss(learner: CTDDPG, batch: TensorDict, bootstrap: str = "target",
               terminal: bool = True, past_mask: bool = False, routing: str = "own",
               end_regime: str = "next", centred: bool = True, actor_rows: str = "valid",
               centre: str = "policy", penalty: float = 0.0, clip: bool = True,
               antithetic: bool = True):
    """``(loss_value, loss_actor)`` of docs/model.md section 7.4 by hand, one decision at a
    time. The keyword arguments select the wrong variants: ``bootstrap="online"`` (Vbar from
    the online value network), ``terminal=False`` (Vbar from the network at a terminal),
    ``past_mask=True`` (the whole drawn length, across the terminal), ``routing="first"`` (every
    decision through the first decision's regime), ``end_regime="current"`` (Vbar through the
    last decision's own regime), ``centred=False`` (``A = q(o, v)``), ``actor_rows="all"``
    (the actor loss over the padding too); ``routing`` applies to the actor loss as well.
    ``centre="behaviour"`` measures the rate from ``(q(o, clip(mu + n)) + q(o, clip(mu - n))) / 2``
    with the batch's ``behaviour_noise`` ``n`` (wrong variants: ``clip=False``,
    ``antithetic=False`` for ``q(o, clip(mu + n))`` alone); ``centre="batch_mean"`` adds
    ``penalty (mean_j A_j)^2`` over the segments' decisions."""
    loss = learner.loss
    mask = batch[MASK].squeeze(-1)
    drawn = batch[DRAWN][:, 0, 0]
    obs, regime, control = batch["observation"], batch["regime"][..., 0], batch["control"]
    nobs, nregime = batch["next", "observation"], batch["next", "regime"][..., 0]
    reward, done = batch["next", "running_reward"][..., 0], batch["next", "terminated"][..., 0]
    vbar_params = (loss.target_value_network_params if bootstrap == "target"
                   else loss.value_network_params)

    def value(params, o, r):
        with params.to_module(loss.value_network):
            v = _net(loss.value_network, r)(o[None])[0, 0]
        return PARAMS.terminal_reward(o[1]) / SCALE + (T - o[0]) * v

    def rate(o, v, r):
        with loss.rate_network_params.to_module(loss.rate_network):
            return _net(loss.rate_network, r)(torch.cat([o, v])[None])[0, 0]

    def mu(o, r):
        with loss.actor_network_params.to_module(loss.actor_network):
            return torch.tanh(_net(loss.actor_network, r)(o[None])[0])

    def centre_of(o, v_mu, n, r):
        if centre != "behaviour":
            return rate(o, v_mu, r)
        if clip:
            up, down = (v_mu + n).clamp(-1, 1), (v_mu - n).clamp(-1, 1)
        else:
            up, down = v_mu + n, v_mu - n
        return rate(o, up, r) if not antithetic else 0.5 * (rate(o, up, r) + rate(o, down, r))

    residuals, actor_terms, advantages = [], [], []
    with torch.no_grad():
        for s in range(mask.shape[0]):
            n = int(drawn[s]) if past_mask else int(mask[s].sum())
            route = [int(regime[s, 0])] * n if routing == "first" else regime[s, :n].tolist()
            integral = 0.0
            for j in range(n):
                r = route[j]
                taken = rate(obs[s, j], control[s, j], r)
                noise = batch["behaviour_noise"][s, j] if centre == "behaviour" else None
                base = centre_of(obs[s, j], mu(obs[s, j], r), noise, r) if centred else 0.0
                advantages.append(taken - base)
                integral = integral + reward[s, j] / SCALE - DELTA * (taken - base)
            last = n - 1
            r_end = int(nregime[s, last]) if end_regime == "next" else route[last]
            if terminal and bool(done[s, last]):
                vbar = PARAMS.terminal_reward(nobs[s, last, 1]) / SCALE
            else:
                vbar = value(vbar_params, nobs[s, last], r_end)
            residuals.append(vbar - value(loss.value_network_params, obs[s, 0], route[0])
                             + integral)
            rows = range(mask.shape[1]) if actor_rows == "all" else range(int(mask[s].sum()))
            for j in rows:
                r = int(regime[s, 0]) if routing == "first" else int(regime[s, j])
                actor_terms.append(rate(obs[s, j], mu(obs[s, j], r), r))
    loss_value = torch.stack(residuals).square().mean()
    if centre == "batch_mean":
        loss_value = loss_value + penalty * torch.stack(advantages).mean().square()
    loss_actor = -DELTA * torch.stack(actor_terms).mean()
    return loss_value, loss_actor


def _grads(loss: torch.Tensor, params) -> dict[str, torch.Tensor | None]:
    """The gradient of ``loss`` for every tensor of a parameter TensorDict (None: not in the
    graph, or a tensor that does not require a gradient)."""
    flat = params.flatten_keys(".")
    names = list(flat.keys())  # (iterating a TensorDict runs over its batch, not its keys)
    keys = [k for k in names if flat[k].requires_grad]
    grads = torch.autograd.grad(loss, [flat[k] for k in keys], retain_graph=True,
                                allow_unused=True)
    return {**dict.fromkeys(names), **dict(zip(keys, grads))}


def _moved(grads: dict, regime: int) -> bool:
    """Whether some gradient of regime ``regime``'s network is non-zero."""
    return any(g is not None and bool(g.abs().gt(0).any())
               for k, g in grads.items() if f"networks.{regime}." in k)


def _silent(grads: dict) -> bool:
    return all(g is None or not bool(g.any()) for g in grads.values())


def _routed(learner: CTDDPG):
    """The routed networks of the actor, the value and the rate network."""
    loss = learner.loss
    return {
        "actor": learner.actor.module.routed,
        "value": loss.value_network.module.routed,
        "rate": loss.rate_network.module.routed,
    }


def _first_layer(net: torch.nn.Module) -> torch.nn.Linear:
    return next(m for m in net.modules() if isinstance(m, torch.nn.Linear))


def _same_networks(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


# fake rollouts for the segment replay: 64 paths of 30-decision episodes, path p's episodes end
# at the global vector steps s with (s + offset_p) % 30 == 29; observation column 0 holds s,
# column 2 the path
PATHS, EPISODE = 64, 30
OFFSETS = (torch.arange(PATHS) * 7) % EPISODE
ROUNDS = (1, 7, 13, 20, 9, 50)  # decisions per extend, 100 vector steps in all


def _replay_rollout(start: int, decisions: int, seed: int) -> TensorDict:
    """Vector steps ``start .. start + decisions - 1`` as a round ``[PATHS, decisions]``."""
    g = torch.Generator().manual_seed(seed)
    step = torch.arange(start, start + decisions).expand(PATHS, decisions)
    terminated = ((step + OFFSETS[:, None]) % EPISODE == EPISODE - 1)[..., None]

    def observation(counter):
        o = torch.randn(PATHS, decisions, OBS, generator=g)
        o[..., 0] = counter.float()
        o[..., 2] = torch.arange(PATHS, dtype=torch.float32)[:, None]
        return o

    return TensorDict(
        {
            "observation": observation(step),
            "regime": torch.randint(0, 2, (PATHS, decisions, 1), generator=g),
            "control": torch.rand(PATHS, decisions, 3, generator=g) * 2 - 1,
            "next": {
                "observation": observation(step + 1),
                "regime": torch.randint(0, 2, (PATHS, decisions, 1), generator=g),
                "running_reward": torch.randn(PATHS, decisions, 1, generator=g),
                "terminated": terminated,
                "done": terminated.clone(),
            },
        },
        batch_size=[PATHS, decisions],
    )


def _filled_replay(capacity_steps: int, segments: int, seed: int = 0,
                   rounds=ROUNDS) -> SegmentReplay:
    replay = SegmentReplay(PATHS * capacity_steps, 4, L_MAX, segments, SEGMENT_KEYS,
                           torch.Generator().manual_seed(seed))
    start = 0
    for k, decisions in enumerate(rounds):
        replay.extend(_replay_rollout(start, decisions, seed=100 + k))
        start += decisions
    return replay


def _chi2_uniform_p(counts: torch.Tensor, expected: torch.Tensor | None = None) -> float:
    counts = counts.double()
    if expected is None:
        expected = torch.full_like(counts, counts.sum() / counts.numel())
    return float(stats.chisquare(counts.numpy(), expected.double().numpy()).pvalue)


def _through_bytes(state):
    """A state written by ``torch.save`` and read back (``weights_only``): no shared memory."""
    buffer = io.BytesIO()
    torch.save(state, buffer)
    buffer.seek(0)
    return torch.load(buffer, weights_only=True)


def _same_batches(a: TensorDict, b: TensorDict) -> bool:
    return set(a.keys(True, True)) == set(b.keys(True, True)) and all(
        torch.equal(a[k], b[k]) for k in a.keys(True, True)
    )


# ---------------------------------------------------------------------------------- the loss
def test_loss_by_hand_on_terminal_regime_switch_and_full_segments():
    """Pins ``loss_value = mean_s (Vbar(o_{k+l}) - V(o_k) + sum_j (r_j/50 - delta A_j))^2`` and
    ``loss_actor = -delta mean_j q(o_j, mu(o_j))`` on three segments: (a) cut at a terminal
    (Vbar = g(x)/50 of the terminal's next observation, nothing after it counted), (b) across a
    Human -> AI switch (every decision through its own regime's networks), (c) full length
    with a non-terminal end (the *target* value network, routed by the next regime). All
    networks are moved off their (regime-tied) initialisation and the target off the online
    value network, so the hand value is sharp."""
    learner = _learner(dtype=torch.float64)
    _untie(learner)
    batch = _segment_batch()
    out = learner.loss(batch.clone())
    loss_value, loss_actor = _hand_loss(learner, batch)
    torch.testing.assert_close(out["loss_value"].detach(), loss_value, rtol=RTOL, atol=0.0)
    torch.testing.assert_close(out["loss_actor"].detach(), loss_actor, rtol=RTOL, atol=0.0)
    assert float(out["segment_length"]) == pytest.approx((3 + 8 + 20) / 3)
    # the terminal's next observation is before T: its bootstrap is not implied by V's form
    assert float(batch["next", "observation"][0, 2, 0]) < T


WRONG_VALUE = {
    "online bootstrap": {"bootstrap": "online"},
    "no terminal value": {"terminal": False},
    "summing past the mask": {"past_mask": True},
    "first decision's regime for every step": {"routing": "first"},
    "current regime for the bootstrap": {"end_regime": "current"},
    "advantage not centred": {"centred": False},
}


@pytest.mark.parametrize("kwargs", WRONG_VALUE.values(), ids=WRONG_VALUE.keys())
def test_wrong_value_losses_miss_the_package_value(kwargs):
    """Each plausible wrong formula of ``loss_value`` misses the package's value by more than
    1e3 times the comparison's tolerance, so the hand comparison above can fail."""
    learner = _learner(dtype=torch.float64)
    _untie(learner)
    batch = _segment_batch()
    value = learner.loss(batch.clone())["loss_value"].detach()
    wrong, _ = _hand_loss(learner, batch, **kwargs)
    assert abs(float(wrong - value)) > 1e3 * RTOL * abs(float(value))


@pytest.mark.parametrize("kwargs", [{"actor_rows": "all"}, {"routing": "first"}],
                         ids=["over the padding", "first decision's regime for every step"])
def test_wrong_actor_losses_miss_the_package_value(kwargs):
    """The actor loss over the padded rows, or through the first decision's regime at every
    decision, misses the package's ``loss_actor`` by more than 1e3 times the tolerance."""
    learner = _learner(dtype=torch.float64)
    _untie(learner)
    batch = _segment_batch()
    actor = learner.loss(batch.clone())["loss_actor"].detach()
    _, wrong = _hand_loss(learner, batch, **kwargs)
    assert abs(float(wrong - actor)) > 1e3 * RTOL * abs(float(actor))


def _variant(centre: str, penalty: float = 0.0) -> tuple[CTDDPG, TensorDict]:
    """A float64 learner with ``centre`` moved off its initialisation, and the hand batch with
    a ``behaviour_noise`` of std 0.8 (large enough that the box clips many of the pairs)."""
    learner = _learner(config=CTDDPGConfig(**SMALL, centre=centre, penalty=penalty),
                       dtype=torch.float64)
    _untie(learner)
    batch = _segment_batch()
    g = torch.Generator().manual_seed(9)
    batch["behaviour_noise"] = 0.8 * torch.randn(*batch.shape, 3, generator=g,
                                                 dtype=torch.float64)
    return learner, batch


@pytest.mark.parametrize("centre, penalty", [("behaviour", 0.0), ("batch_mean", 500.0)])
def test_centred_variants_by_hand(centre, penalty):
    """The variants' ``loss_value``: the advantage measured from the antithetic pair of the
    behaviour noise, clipped to the box (``behaviour``), or the source's loss plus
    ``penalty (mean_j A_j)^2`` (``batch_mean``); the actor loss is the source's in both."""
    learner, batch = _variant(centre, penalty)
    out = learner.loss(batch.clone())
    loss_value, loss_actor = _hand_loss(learner, batch, centre=centre, penalty=penalty)
    torch.testing.assert_close(out["loss_value"].detach(), loss_value, rtol=RTOL, atol=0.0)
    torch.testing.assert_close(out["loss_actor"].detach(), loss_actor, rtol=RTOL, atol=0.0)
    source, _ = _hand_loss(learner, batch)
    assert abs(float(source - loss_value)) > 1e3 * RTOL * abs(float(loss_value))


@pytest.mark.parametrize("kwargs", [{"clip": False}, {"antithetic": False}],
                         ids=["unclipped pair", "one draw"])
def test_wrong_behaviour_centres_miss_the_package_value(kwargs):
    """The pair left outside the control box, or one draw instead of the antithetic pair,
    misses the package's behaviour-centred value by more than 1e3 times the tolerance."""
    learner, batch = _variant("behaviour")
    value = learner.loss(batch.clone())["loss_value"].detach()
    wrong, _ = _hand_loss(learner, batch, centre="behaviour", **kwargs)
    assert abs(float(wrong - value)) > 1e3 * RTOL * abs(float(value))


def test_behaviour_noise_has_the_exploration_std_and_comes_from_the_learner_generator():
    """``gradient_step`` draws the batch's ``behaviour_noise`` as the collecting policy's
    current std times standard normals from the learner's own generator: its sample std is
    the exploration std within four standard errors, and a learner rebuilt from the same seed
    draws the same noise."""
    draws = []
    for _ in range(2):
        learner = _learner(config=CTDDPGConfig(**SMALL, centre="behaviour"))
        learner.collection_policy.std = 0.3
        batch = _segment_batch(dtype=torch.float32).repeat(8, 1)
        learner.gradient_step(batch)
        draws.append(batch["behaviour_noise"])
    noise = draws[0]
    se = 0.3 / (2 * noise.numel()) ** 0.5
    assert abs(float(noise.std()) - 0.3) < 4 * se
    assert abs(float(noise.mean())) < 4 * 0.3 / noise.numel() ** 0.5
    assert torch.equal(draws[0], draws[1])


@pytest.mark.parametrize("kwargs, field", [
    ({"centre": "mean"}, "algo.centre"),
    ({"centre": "batch_mean"}, "algo.penalty"),
    ({"centre": "batch_mean", "penalty": -1.0}, "algo.penalty"),
    ({"centre": "behaviour", "penalty": 1.0}, "algo.penalty"),
])
def test_bad_centre_settings_name_the_field(kwargs, field):
    """An unknown centre, a batch-mean centre without a positive penalty, or a penalty that
    its centre would ignore: one error naming the field."""
    with pytest.raises(ValueError, match=f"^{field}="):
        CTDDPGConfig(**kwargs)


def test_padding_after_the_mask_does_not_change_the_loss():
    """Rewriting every entry of the batch outside ``segment_mask`` (observations, regimes,
    controls, rewards, terminal flags) leaves both losses unchanged bit for bit."""
    learner = _learner(dtype=torch.float64)
    _untie(learner)
    batch = _segment_batch()
    other = _segment_batch(seed=99)
    mask = batch[MASK].squeeze(-1)
    mixed = batch.clone()
    for key in mixed.keys(True, True):
        if key in (MASK, DRAWN):
            continue
        value = mixed[key]
        value[~mask] = other[key][~mask]
    assert not _same_batches(batch, mixed)
    a, b = learner.loss(batch.clone()), learner.loss(mixed)
    assert torch.equal(a["loss_value"], b["loss_value"])
    assert torch.equal(a["loss_actor"], b["loss_actor"])


def test_gradients_flow_only_where_the_losses_say():
    """``loss_value`` moves the value and the rate networks of both regimes and gives no
    gradient to the actor (held fixed) nor to the target value network; ``loss_actor`` moves
    the actor of both regimes and gives no gradient to the rate (q held fixed) or value
    networks."""
    learner = _learner()
    _untie(learner)
    loss = learner.loss
    out = loss(_segment_batch(dtype=torch.float32))

    value = {name: _grads(out["loss_value"], getattr(loss, f"{name}_network_params"))
             for name in ("actor", "value", "rate", "target_value")}
    assert _silent(value["actor"]) and _silent(value["target_value"])
    for name in ("value", "rate"):
        assert _moved(value[name], 0) and _moved(value[name], 1), name

    actor = {name: _grads(out["loss_actor"], getattr(loss, f"{name}_network_params"))
             for name in ("actor", "value", "rate")}
    assert _silent(actor["value"]) and _silent(actor["rate"])
    assert _moved(actor["actor"], 0) and _moved(actor["actor"], 1)


def test_only_the_value_network_has_a_polyak_target():
    """``target_updater.step()`` moves the target value network to
    ``(1 - tau) target + tau online`` (tau = 0.1 here) and leaves the online actor, value and
    rate networks untouched (the actor and rate "targets" are the online parameters, so their
    Polyak update must be the identity)."""
    learner = _learner(config=CTDDPGConfig(**SMALL, tau=0.1))
    loss = learner.loss
    _perturb(loss.target_value_network_params, 0.5, seed=1)
    before = {name: getattr(loss, f"{name}_network_params").clone()
              for name in ("actor", "value", "rate", "target_value")}
    learner.target_updater.step()
    for name in ("actor", "value", "rate"):
        now = getattr(loss, f"{name}_network_params")
        assert all(torch.equal(now[k], before[name][k]) for k in now.keys(True, True)), name
    target = loss.target_value_network_params
    for k in target.keys(True, True):
        expected = 0.9 * before["target_value"][k] + 0.1 * before["value"][k]
        torch.testing.assert_close(target[k], expected, rtol=1e-6, atol=1e-6)


def test_updates_start_after_the_warmup_on_segments():
    """Fed one vector step of 4 paths per round, the learner stores the rounds, makes no update
    during the 20-step warm-up, then ``updates_per_step`` (2) updates per round on segments of
    1 to 20 valid decisions (at least 1; fewer than the drawn 4 when cut at a terminal), with
    finite losses."""
    learner = _learner()
    for k in range(24):
        rollout = _replay_rollout(k, 1, seed=k)[:4]
        rollout.set(("next", "reward"), rollout["next", "running_reward"].clone())
        learner.before_collect(4 * k, 10_000)
        metrics = learner.update(rollout, 4 * k)
        assert metrics["replay_size"] == 4 * (k + 1)
        if k < SMALL["warmup_steps"]:
            assert "loss_value" not in metrics
        else:
            assert metrics["updates"] == 2
            assert 1 <= metrics["segment_length"] <= L_MAX
            assert all(torch.isfinite(torch.tensor(metrics[key]))
                       for key in ("loss_value", "loss_actor", "residual_abs"))
    assert learner.updates == 2 * (24 - SMALL["warmup_steps"])


# ---------------------------------------------------------------------------------- V's form
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_value_is_the_terminal_reward_at_the_horizon_for_any_weights(seed):
    """With every weight drawn at random, ``V(o) = g(x)/50`` at ``t = T`` for x in [-3, 3] and
    both regimes; at ``t < T`` ``V - g(x)/50 = (T - t) v_r(o)`` by hand and is away from 0
    (float64 networks, so the hand comparison is to rounding)."""
    torch.manual_seed(seed)
    with _default_dtype(torch.float64):
        value = make_value_network(MODEL, OBS, PARAMS.terminal_reward, T, SCALE, 40)
    _perturb(TensorDict.from_module(value), 1.0, seed=seed + 10)
    g = torch.Generator().manual_seed(seed)
    n = 24
    obs = torch.randn(n, OBS, generator=g, dtype=torch.float64)
    obs[:, 1] = torch.linspace(-3.0, 3.0, n)
    regime = (torch.arange(n) % 2)[:, None]
    terminal = PARAMS.terminal_reward(obs[:, 1:2]) / SCALE
    with torch.no_grad():
        at_t = obs.clone()
        at_t[:, 0] = T
        v_end = value(TensorDict(observation=at_t, regime=regime, batch_size=[n]))["state_value"]
        torch.testing.assert_close(v_end, terminal, rtol=0.0, atol=1e-12)

        before = obs.clone()
        before[:, 0] = 7.0 * torch.rand(n, generator=g, dtype=torch.float64)
        v = value(TensorDict(observation=before, regime=regime, batch_size=[n]))["state_value"]
        routed = value.module.routed
        by_hand = torch.cat([(T - before[j, 0]) * routed.networks[int(regime[j])](before[j:j + 1])
                             for j in range(n)])
        torch.testing.assert_close(v - terminal, by_hand, rtol=1e-9, atol=1e-12)
        assert bool(((v - terminal).abs() > 1e-3).all())


# ---------------------------------------------------------------------------------- replay
@pytest.mark.parametrize("capacity", [128, 40], ids=["no wrap", "ring wrapped"])
def test_segment_replay_draws_uniform_lengths_of_consecutive_steps_of_one_path(capacity):
    """Pins the sampling law of :class:`SegmentReplay` (100 vector steps of 64 paths, 30-step
    episodes ending at different steps per path, 3,400 segments): drawn lengths uniform on
    4..20, paths uniform, first steps uniform among those leaving room for the drawn length
    (chi-square, p > 1e-4 each); every segment's valid decisions are consecutive vector steps
    of one path in storage order, never before the oldest stored step nor past the newest,
    cut exactly after the first terminal (included) and never after it. With a capacity of
    40 steps the ring has wrapped and segments across its seam (steps 79 -> 80) stay
    consecutive."""
    segments = 17 * 200
    replay = _filled_replay(capacity, segments)
    written = sum(ROUNDS)
    stored = min(written, capacity)
    oldest = written - stored
    assert len(replay) == stored * PATHS
    batch = replay.sample()
    assert batch.shape == (segments, L_MAX)
    mask = batch[MASK][..., 0]
    drawn = batch[DRAWN][..., 0]
    assert bool((drawn == drawn[:, :1]).all())
    drawn = drawn[:, 0]
    step = batch["observation"][..., 0].round().long()
    path = batch["observation"][..., 2].round().long()
    done = batch["next", "terminated"][..., 0]
    valid = mask.sum(-1)
    offsets = torch.arange(L_MAX)

    # the laws: lengths, paths and first steps (exact discrete expectation of the binned
    # first-step fraction, since first ~ U{0 .. room - 1})
    assert int(drawn.min()) >= 4 and int(drawn.max()) <= L_MAX
    assert _chi2_uniform_p(torch.bincount(drawn - 4, minlength=17)) > P_MIN
    assert _chi2_uniform_p(torch.bincount(path[:, 0], minlength=PATHS)) > P_MIN
    first = step[:, 0] - oldest
    room = stored - drawn + 1
    bins = 10
    observed = torch.bincount((bins * first // room).clamp_max(bins - 1), minlength=bins)
    expected = torch.zeros(bins, dtype=torch.float64)
    for r, count in zip(*torch.unique(room, return_counts=True)):
        share = torch.bincount(bins * torch.arange(int(r)) // r, minlength=bins).double() / r
        expected += count * share
    assert _chi2_uniform_p(observed, expected) > P_MIN

    # the segments: a prefix mask of consecutive steps of one path inside the stored window
    assert bool(mask[:, 0].all())
    assert bool((mask == (offsets < valid[:, None])).all())
    assert bool(((step == step[:, :1] + offsets) | ~mask).all())
    assert bool(((path == path[:, :1]) | ~mask).all())
    next_step = batch["next", "observation"][..., 0].round().long()
    assert bool(((next_step == step + 1) | ~mask).all())
    assert int(step[:, 0].min()) >= oldest
    assert int((step[:, 0] + drawn - 1).max()) <= written - 1  # room for the drawn length
    # cut exactly after the first terminal: independently from the episode schedule
    to_end = (EPISODE - 1 - (step[:, 0] + OFFSETS[path[:, 0]]) % EPISODE)
    assert bool((valid == torch.minimum(drawn, to_end + 1)).all())
    assert not bool((done & mask & (offsets < valid[:, None] - 1)).any())
    cut = valid < drawn
    assert bool(cut.any()) and bool(done[cut, valid[cut] - 1].all())
    if written > capacity:
        seam = ((step == 79) & mask).any(-1) & ((step == 80) & mask).any(-1)
        assert bool(seam.any())


def test_segment_replay_state_round_trip_reproduces_the_next_samples():
    """``load_state_dict(state_dict())`` (through ``torch.save``, so no memory is shared) into a
    fresh replay, with the generator state restored, gives the same next sample, and after the
    same further writes (which wrap the ring) the same sample again."""
    replay = _filled_replay(40, segments=64, rounds=(30, 45))
    state = _through_bytes(replay.state_dict())
    generator_state = replay.generator.get_state()
    copy = SegmentReplay(PATHS * 40, 4, L_MAX, 64, SEGMENT_KEYS, torch.Generator().manual_seed(9))
    copy.load_state_dict(state)
    copy.generator.set_state(generator_state)
    assert len(copy) == len(replay)
    assert _same_batches(replay.sample(), copy.sample())
    for r in (replay, copy):
        r.extend(_replay_rollout(75, 25, seed=7))
    assert _same_batches(replay.sample(), copy.sample())


def test_segment_replay_refuses_too_small_a_ring_and_early_samples():
    """A ring of fewer than ``segment_max`` vector steps raises ``ValueError`` naming
    ``algo.segment_max`` at the first write (exactly ``segment_max`` steps is accepted);
    sampling before ``segment_max`` steps are stored raises ``RuntimeError``."""
    small = SegmentReplay(PATHS * (L_MAX - 1), 4, L_MAX, 8, SEGMENT_KEYS,
                          torch.Generator().manual_seed(0))
    with pytest.raises(ValueError, match=r"algo\.segment_max=20"):
        small.extend(_replay_rollout(0, 1, seed=0))
    enough = SegmentReplay(PATHS * L_MAX, 4, L_MAX, 8, SEGMENT_KEYS,
                           torch.Generator().manual_seed(0))
    enough.extend(_replay_rollout(0, L_MAX - 1, seed=0))
    with pytest.raises(RuntimeError, match=r"algo\.segment_max=20"):
        enough.sample()
    enough.extend(_replay_rollout(L_MAX - 1, 1, seed=1))
    assert enough.sample().shape == (8, L_MAX)


# ---------------------------------------------------------------------------------- init
def test_regime_networks_start_tied_with_zero_filter_weights_then_train_apart():
    """At initialisation the two regime networks of the actor, the value and the rate network
    are identical copies whose first-layer weights on the 40 filter columns are zero (and only
    there); after three gradient steps on segments of both regimes with non-zero filter
    columns, every filter weight of every network has moved and the regimes differ (the actor
    without its default wait for the critic)."""
    learner = _learner(config=CTDDPGConfig(**SMALL, actor_delay_updates=0))
    for name, routed in _routed(learner).items():
        first = _first_layer(routed.networks[0])
        assert _same_networks(routed.networks[0], routed.networks[1]), name
        assert not bool(first.weight[:, FILTERS].any()), name
        outside = torch.cat([first.weight[:, :FILTERS.start], first.weight[:, FILTERS.stop:]], 1)
        assert bool(outside.ne(0).all()), name

    batch = _segment_batch(dtype=torch.float32)
    for _ in range(3):
        learner.gradient_step(batch.clone())
        learner.target_updater.step()
    for name, routed in _routed(learner).items():
        for r, net in enumerate(routed.networks):
            assert bool(_first_layer(net).weight[:, FILTERS].ne(0).all()), (name, r)
        assert not _same_networks(routed.networks[0], routed.networks[1]), name


def _snapshot(params) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in params.flatten_keys(".").items()}


def test_the_rate_starts_flat_and_the_actor_waits_for_the_critic():
    """Defaults: the rate network's output layer is zero, so every advantage of the first batch
    is zero; for ``actor_delay_updates`` updates the actor stays bit-identical while value and
    rate move; the update after them moves the actor."""
    learner = _learner(config=CTDDPGConfig(**SMALL, actor_delay_updates=3))
    assert CTDDPGConfig().rate_output_gain == 0.0 and CTDDPGConfig().actor_delay_updates == 1536
    batch = _segment_batch(dtype=torch.float32)
    assert learner.loss(batch.clone())["advantage"].item() == 0.0
    actor = _snapshot(learner.loss.actor_network_params)
    critic = _snapshot(learner.loss.rate_network_params)
    for k in range(4):
        learner.gradient_step(batch.clone())
        learner.updates += 1  # as OffPolicyLearner.update counts them
        moved = any(not torch.equal(v, actor[key])
                    for key, v in _snapshot(learner.loss.actor_network_params).items())
        assert moved == (k == 3), k
    assert any(not torch.equal(v, critic[key])
               for key, v in _snapshot(learner.loss.rate_network_params).items())


@pytest.mark.parametrize(("action", "effort"), [(0.35, 0.45), (0.2, 0.7)])
def test_initial_deterministic_controls_are_the_configured_human_centres(action, effort):
    """The deployed policy starts at ``(algo.action_init, algo.effort_init,
    model.switch_rate_init = 0.1)`` physically: exactly on a zero observation, and within the
    actor's small output gain (0.01) elsewhere, in both regimes."""
    learner = _learner(config=CTDDPGConfig(**SMALL, action_init=action, effort_init=effort))
    centre = torch.tensor([action, effort, 0.1])
    policy = learner.deploy_policy()
    regime = torch.tensor([[0], [1]])
    zero = policy(TensorDict(observation=torch.zeros(2, OBS), regime=regime, batch_size=[2]))
    torch.testing.assert_close(zero["action"], centre.expand(2, 3), rtol=0.0, atol=1e-6)
    g = torch.Generator().manual_seed(0)
    obs = torch.randn(64, OBS, generator=g)
    obs[:, 0] = T * torch.rand(64, generator=g)
    regime = (torch.arange(64) % 2)[:, None]
    out = policy(TensorDict(observation=obs, regime=regime, batch_size=[64]))["action"]
    assert float((out - centre).abs().max()) < 0.02


# ---------------------------------------------------------------------------------- config
@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"segment_min": 10, "segment_max": 5}, "algo.segment_max=5"),
        ({"segment_max": 40}, "algo.segment_max=40"),
        ({"segment_min": 0}, "algo.segment_min=0"),
    ],
)
def test_bad_segment_config_names_the_field(kwargs, field):
    """Segment bounds out of order, ``segment_max`` beyond the 32-step warm-up and a zero
    ``segment_min`` raise ``ValueError`` naming the field."""
    with pytest.raises(ValueError, match=field):
        CTDDPGConfig(**kwargs)


@pytest.mark.parametrize("name", ["action_init", "effort_init"])
def test_model_control_centres_are_refused_in_favour_of_the_algo_ones(name):
    """``model.action_init`` / ``model.effort_init`` away from their defaults raise, naming both
    the model field and the ``algo`` field that replaces it."""
    with pytest.raises(ValueError, match=rf"model\.{name}=0\.3.*algo\.{name}"):
        CTDDPG(CTDDPGConfig(**SMALL), ModelConfig(hidden=[8, 8], **{name: 0.3}), OBS, HIGH,
               PARAMS)


@pytest.mark.parametrize(("name", "value"), [("action_init", 1.5), ("effort_init", 0.0)])
def test_out_of_box_algo_control_centres_name_the_algo_field(name, value):
    """An ``algo.action_init`` / ``algo.effort_init`` outside ``(0, max)`` raises ``ValueError``
    naming the ``algo`` field (at the config or at the learner, which knows the control box)."""
    with pytest.raises(ValueError, match=rf"algo\.{name}={value}"):
        CTDDPG(CTDDPGConfig(**SMALL, **{name: value}), MODEL, OBS, HIGH, PARAMS)


def test_learner_with_too_small_a_buffer_raises_at_the_first_update():
    """``buffer_size = 64`` transitions of 4 paths is 16 vector steps < ``segment_max``: the
    first stored round raises ``ValueError`` naming ``algo.buffer_size`` and
    ``algo.segment_max``."""
    learner = _learner(config=CTDDPGConfig(**{**SMALL, "buffer_size": 64}))
    rollout = _replay_rollout(0, 1, seed=0)[:4]
    rollout.set(("next", "reward"), rollout["next", "running_reward"].clone())
    with pytest.raises(ValueError, match=r"algo\.buffer_size=64.*algo\.segment_max=20"):
        learner.update(rollout, 0)


# ---------------------------------------------------------------------------------- env
def test_env_running_reward_is_the_reward_without_the_terminal_payoff(recommender):
    """Over a whole episode (160 decisions, constant controls, 4 paths of both regimes)
    ``("next", "running_reward") = reward - terminal_benefit`` at every step; it equals the
    reward before the last decision and differs from it by ``g(X_T)`` on the last (the only
    terminated one); it is 0 at the reset."""
    env = make_env(EnvSpec(PARAMS, recommender=recommender), 4, "split", seed=0)
    terminal_index = REWARD_COMPONENTS.index("terminal_benefit")
    td = env.reset()
    assert not bool(td["running_reward"].any())
    action = torch.tensor([0.5, 0.5, 0.1]).expand(4, 3).clone()
    decisions = PARAMS.decisions_per_episode
    assert decisions == 160
    tol = {"rtol": 1e-5, "atol": 1e-5}
    for k in range(decisions):
        td.set("action", action)
        td = env.step(td)
        nxt = td["next"]
        running, reward = nxt["running_reward"], nxt["reward"]
        terminal = nxt["info", "reward_components"][..., terminal_index : terminal_index + 1]
        torch.testing.assert_close(running, reward - terminal, **tol)
        assert bool(nxt["terminated"].all()) == (k == decisions - 1)
        if k < decisions - 1:
            torch.testing.assert_close(running, reward, **tol)
        else:
            g_end = PARAMS.terminal_reward(nxt["quality"])
            assert bool((g_end.abs() > 1e-2).all())
            torch.testing.assert_close(reward - running, g_end, **tol)
            torch.testing.assert_close(nxt["observation"][..., 1:2], nxt["quality"])
        td = step_mdp(td)
