"""The policy contract: what the evaluator, the maps and the commands ask of a policy.

A policy reads a tensordict of the env's observations and writes ``"action"`` (the physical
controls ``(a, e, nu)``). Besides the call, it declares, with these defaults:

* ``name``: its label in tables and run records (None: its ``repr``);
* ``filters``: whether it reads the Hawkes filter bank (True; False: the evaluator leaves the
  filter coordinates at zero);
* ``observation``: the observation vector it reads, ``"public"`` or ``"full"`` (a learned
  policy: the env must give it, :class:`~oversight_rl.envs.factory.EnvSpec`), or None (it reads
  named entries only, as the benchmarks do; the default);
* ``starts``: the initial regimes it is meaningful for (both);
* ``envs``: the envs it acts on (``("single",)``: the single-agent env's ``"action"``;
  ``"network"``: the network env's ``("agents", "action")``, whose starts ``ai_start`` and
  ``human_start`` are every agent AI and the first ``m`` agents Human);
* ``check_params(params)``: raise ``ValueError`` if its settings do not fit the model (no check);
* ``check_network(network, params)``: the same for a network (its agents, supervisors,
  multipliers) before a network run; a policy may fix there what depends on the network.

The project's policies subclass :class:`Policy`; any other callable (a TorchRL module, a user's
class) gets through :func:`as_policy` what it declares of these and the defaults for the rest.
"""

from __future__ import annotations

import abc
from typing import Any

from tensordict import TensorDictBase

from oversight_rl.common.checks import short_repr
from oversight_rl.physics.regimes import STARTS


class Policy(abc.ABC):
    """A policy of the env, with the contract's defaults (see the module docstring)."""

    name: str | None = None
    filters: bool = True
    observation: str | None = None
    starts: tuple[str, ...] = tuple(STARTS)
    envs: tuple[str, ...] = ("single",)

    def check_params(self, params: Any) -> None:
        """Raise ``ValueError`` naming the setting that does not fit ``params``."""

    def check_network(self, network: Any, params: Any) -> None:
        """Raise ``ValueError`` naming the setting that does not fit the network."""

    @abc.abstractmethod
    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Write ``"action"`` into ``tensordict`` and return it."""

    @property
    def label(self) -> str:
        """``name``, else the ``repr``."""
        return self.name or repr(self)


class _CallablePolicy(Policy):
    """Any callable as a :class:`Policy`: what it declares of the contract, else the defaults."""

    def __init__(self, function: Any) -> None:
        self.function = function
        for key in ("name", "filters", "observation", "starts", "envs"):
            if hasattr(function, key):
                setattr(self, key, getattr(function, key))

    def check_params(self, params: Any) -> None:
        check = getattr(self.function, "check_params", None)
        if check is not None:
            check(params)

    def check_network(self, network: Any, params: Any) -> None:
        check = getattr(self.function, "check_network", None)
        if check is not None:
            check(network, params)

    def __call__(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self.function(tensordict)

    def __repr__(self) -> str:
        return repr(self.function)


def as_policy(policy: Any, what: str = "policy") -> Policy:
    """``policy`` as a :class:`Policy`: itself if it is one; any other callable with what it
    declares of the contract and the defaults for the rest.

    Raises:
        TypeError: naming ``what``, for a class (not an instance) or a non-callable.

    Examples:
        >>> as_policy(lambda td: td).starts
        ('ai_start', 'human_start')
        >>> as_policy(Policy)
        Traceback (most recent call last):
        ...
        TypeError: policy is the class Policy, not a policy; allowed: an instance (e.g. ...
    """
    if isinstance(policy, Policy):
        return policy
    if isinstance(policy, type):
        raise TypeError(f"{what} is the class {policy.__name__}, not a policy; allowed: an "
                        f"instance (e.g. {policy.__name__}(...)) or another callable that "
                        'writes "action"')
    if not callable(policy):
        raise TypeError(f"{what}={short_repr(policy)} is a {type(policy).__name__}, not a "
                        'policy; allowed: a callable that reads a tensordict and writes "action"')
    return _CallablePolicy(policy)
