"""One policy contract (oversight_rl.envs.policy): the project's policies declare it, any other
callable gets the same defaults everywhere (evaluator, maps, shortfall)."""

from __future__ import annotations

import pytest
import torch

from oversight_rl.analysis.maps import MapConfig, load_states
from oversight_rl.analysis.shortfall import LoadRecorder
from oversight_rl.dgm.greedy import GreedyHJBPolicy
from oversight_rl.envs.factory import EnvSpec
from oversight_rl.envs.policy import Policy, as_policy
from oversight_rl.envs.sb3 import SB3Policy
from oversight_rl.evaluation import ConstantPolicy, Evaluator, PureAIPolicy
from oversight_rl.models.actor_critic import DeterministicPolicy
from oversight_rl.physics.regimes import STARTS


@pytest.mark.parametrize("cls", [ConstantPolicy, PureAIPolicy, DeterministicPolicy,
                                 GreedyHJBPolicy, SB3Policy, LoadRecorder])
def test_the_projects_policies_declare_the_contract(cls):
    assert issubclass(cls, Policy)


def test_a_plain_callable_gets_the_contracts_defaults_everywhere():
    def policy(td):
        return td.set("action", torch.zeros(*td.batch_size, 3, dtype=td.get("quality").dtype))

    wrapped = as_policy(policy)
    assert (wrapped.name, wrapped.filters, wrapped.starts) == (None, True, tuple(STARTS))
    assert wrapped.label == repr(policy)
    wrapped.check_params(None)  # no check by default
    spec = EnvSpec()
    loads = load_states(spec, MapConfig(qualities=[0.0], loads=2, times=[4.0]))
    recorder = LoadRecorder(policy, None, loads, simulator=None, threshold=1.0)
    assert recorder.starts == tuple(STARTS)  # the recorder once defaulted to no starts
    assert Evaluator(spec, paths=2).check_policy(policy) == list(STARTS)


def test_the_declared_starts_and_check_are_honoured():
    evaluator = Evaluator(EnvSpec(), paths=2)
    assert evaluator.check_policy(PureAIPolicy()) == ["ai_start"]
    with pytest.raises(ValueError, match=r"policy.switch_rate=9.0 is out of range"):
        evaluator.check_policy(ConstantPolicy(switch_rate=9.0))


def test_a_callable_keeps_what_it_declares_of_the_contract():
    class Declared:
        name, filters, starts = "rule", False, ("ai_start",)

        def check_params(self, params):
            raise ValueError("policy.threshold=9 is out of range")

        def __call__(self, td):
            return td

    wrapped = as_policy(Declared())
    assert (wrapped.label, wrapped.filters, wrapped.starts) == ("rule", False, ("ai_start",))
    with pytest.raises(ValueError, match="policy.threshold=9"):
        Evaluator(EnvSpec(), paths=2).check_policy(Declared())


@pytest.mark.parametrize("bad, message", [
    (PureAIPolicy, r"policy is the class PureAIPolicy, not a policy; allowed: an instance"),
    ("pure_ai", r"policy='pure_ai' is a str, not a policy; allowed: a callable"),
    (None, r"policy=None is a NoneType, not a policy"),
])
def test_a_class_or_a_non_callable_is_refused_naming_the_argument(bad, message):
    with pytest.raises(TypeError, match=message):
        Evaluator(EnvSpec(), paths=2).run(bad)


def test_the_evaluator_names_a_spec_a_policy_result_or_records_of_the_wrong_type():
    from oversight_rl.physics.params import ModelParams

    for spec, shown in (("baseline", "str"), (ModelParams(), r"ModelParams \(wrap it"),
                        (None, "NoneType")):
        with pytest.raises(TypeError, match=rf"Evaluator: spec= is a {shown}"):
            Evaluator(spec)
    evaluator = Evaluator(EnvSpec(ModelParams(horizon=0.5)), paths=2, progress=False)
    with pytest.raises(TypeError, match=r"returned a NoneType; allowed: the tensordict"):
        evaluator.run(lambda td: None)
    with pytest.raises(TypeError, match=r"records='records' is a str; allowed: the"):
        evaluator.summarise("records")
