"""Every learner of the registry starts as the model says and keeps the loop's contract.

Parametrised over :data:`oversight_rl.algorithms.LEARNERS`, so that a new learner is covered
without editing a list: per-layer weight scale of every trained network (orthogonal: the mean
square of a ``[out, in]`` weight is ``gain^2 / max(out, in)``), the initial critic's values on
real observations, twin critics that differ, and the declared contract.
"""

from __future__ import annotations

import math
import re

import pytest
import torch

from oversight_rl.algorithms import LEARNERS, Learner, make_learner
from oversight_rl.envs.factory import EnvSpec, make_env, make_network_env
from oversight_rl.models.actor_critic import ModelConfig
from oversight_rl.physics.network import Network
from oversight_rl.physics.params import ModelParams
from oversight_rl.training.collector import RolloutCollector

HIGH = (1.0, 1.0, 4.0)
LAYER = re.compile(r"^(?P<net>.*)\.(?P<index>\d+)\.weight$")


def _learner(name: str, seed: int = 0) -> Learner:
    torch.manual_seed(seed)
    return make_learner({"learner": name}, {}, 46, HIGH, ModelParams(), agents=3)


def _weights(learner: Learner) -> dict[str, list[torch.Tensor]]:
    """Every trained weight matrix, by parameter name; stacked copies (SAC's twin critics,
    ``[2, out, in]``) as one matrix per copy."""
    out = {}
    for name, param in learner.loss.named_parameters():
        if name.endswith("weight"):
            out[name] = list(param.detach()) if param.dim() == 3 else [param.detach()]
    return out


def _expected_gain(name: str, is_output: bool, learner: Learner) -> float:
    model = ModelConfig()
    if not is_output or ".encoder." in name:  # a network learner's agent encodings are hidden
        return model.hidden_gain
    if name.startswith("actor"):
        return model.actor_output_gain
    if name.startswith("rate"):
        return learner.config.rate_output_gain
    return model.value_output_gain


@pytest.mark.parametrize("name", LEARNERS)
def test_every_layer_starts_orthogonal_at_its_configured_gain(name):
    """Hidden layers at ``hidden_gain``, output layers at the actor's or the critic's gain;
    columns held at zero by design (CT-DDPG's filter inputs) are left out of the scale."""
    learner = _learner(name)
    weights = _weights(learner)
    last = {}
    for key in weights:
        m = LAYER.match(key)
        last[m["net"]] = max(last.get(m["net"], -1), int(m["index"]))
    assert weights
    for key, copies in weights.items():
        m = LAYER.match(key)
        gain = _expected_gain(key, int(m["index"]) == last[m["net"]], learner)
        for w in copies:
            kept = w[:, w.abs().sum(0) > 0] if gain > 0 else w
            if gain == 0:
                assert torch.count_nonzero(w) == 0, key
                continue
            scale = math.sqrt(kept.pow(2).mean().item() * max(kept.shape))
            assert scale == pytest.approx(gain, rel=1e-3), (key, scale, gain)


@pytest.mark.parametrize("name", LEARNERS)
def test_stacked_critic_copies_differ(name):
    """Copies of a network held as one stacked parameter (SAC's twin critics) were drawn
    apart: no copy equals another."""
    for key, copies in _weights(_learner(name)).items():
        for i in range(1, len(copies)):
            assert not torch.equal(copies[0], copies[i]), key


@pytest.mark.parametrize("name", LEARNERS)
def test_initial_critic_values_are_small_on_real_observations(name):
    """On 10 decisions of 128 real paths (both starts) with the collection policy, the initial
    critic's values (training-reward units, ``r / 50``) have mean and spread below 0.2, well
    under the return-to-go scale (about 1-2): a critic that starts with an overestimate has
    to unwind it first (SAC with TorchRL's redrawn twin copies: mean +0.5, std 0.8). A network
    learner's critic is read on a network of 3 agents with one supervisor."""
    learner = _learner(name)
    if "network" in learner.envs:
        spec = EnvSpec(ModelParams(), network=Network(agents=3, supervisors=1))
        env = make_network_env(spec, 128, "split", filters=True, seed=5)
    else:
        env = make_env(EnvSpec(ModelParams()), 128, "split", filters=True, seed=5)
    collector = RolloutCollector(env, learner.collection_policy, 10, learner.rollout_keys)
    data, _ = collector.rollout()
    with torch.no_grad():
        values = learner.critic_value(data)
    assert values.shape[:2] == data.shape
    assert abs(values.mean().item()) < 0.2 and values.std().item() < 0.2, (
        values.mean().item(), values.std().item()
    )


@pytest.mark.parametrize("name", LEARNERS)
def test_every_learner_declares_the_contract(name):
    """Each learner class is a :class:`Learner` with its kind and parameter use declared as
    class attributes, and every hook implemented (the class instantiates)."""
    cls = LEARNERS[name][1]
    assert issubclass(cls, Learner) and not getattr(cls, "__abstractmethods__", None)
    assert isinstance(cls.on_policy, bool) and isinstance(cls.uses_params, bool)
    assert isinstance(_learner(name), cls)
