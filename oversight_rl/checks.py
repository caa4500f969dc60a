"""Range checks of configuration values, with the message shape every setting uses:
``<dotted.field>=<value> is out of range; allowed: <range>``.

The config dataclasses call these from ``__post_init__``; keys and types are Hydra's and
OmegaConf's job (structured configs).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import TypeVar

from omegaconf import OmegaConf

T = TypeVar("T")


def structured(schema: type[T], values: Mapping | T | None, group: str = "") -> T:
    """A ``schema`` object from a mapping (a Hydra node, a saved config dict), with OmegaConf's
    key and type checks and the dataclass's own range checks.

    Args:
        schema: the config dataclass.
        values: the settings (missing ones take the dataclass defaults).
        group: the config group, for messages (``eval.pathz is not a setting of eval``).

    Examples:
        >>> from oversight_rl.models.actor_critic import ModelConfig
        >>> structured(ModelConfig, {"hidden": [64]}).hidden
        [64]
        >>> structured(ModelConfig, {"hiden": [64]}, "model")
        Traceback (most recent call last):
        ...
        ValueError: model.hiden is not a setting of model; allowed: hidden, activation, ...
    """
    if isinstance(values, schema):
        return values
    node = OmegaConf.structured(schema)
    if values is not None:
        unknown = [k for k in values if k not in node]
        if unknown:
            names = ", ".join(f.name for f in dataclasses.fields(schema))
            where = f"{group}." if group else ""
            raise ValueError(
                f"{where}{unknown[0]} is not a setting of {group or schema.__name__}; "
                f"allowed: {names}"
            )
        node = OmegaConf.merge(node, values)
    return OmegaConf.to_object(node)


def check_range(
    name: str,
    value,
    low=None,
    high=None,
    low_open: bool = False,
    high_open: bool = False,
    integer: bool = False,
) -> None:
    """Raise ``ValueError("name=value is out of range; allowed: [low, high)")`` if needed.

    Examples:
        >>> check_range("algo.actor_lr", -1.0, 0.0, low_open=True)
        Traceback (most recent call last):
        ...
        ValueError: algo.actor_lr=-1.0 is out of range; allowed: (0.0, inf)
        >>> check_range("collector.envs", 2.5, 2, integer=True)
        Traceback (most recent call last):
        ...
        ValueError: collector.envs=2.5 is out of range; allowed: integers in [2, inf)
    """
    ok = isinstance(value, int if integer else (int, float)) and not isinstance(value, bool)
    if ok and low is not None:
        ok = value > low if low_open else value >= low
    if ok and high is not None:
        ok = value < high if high_open else value <= high
    if not ok:
        left = "(" if low_open or low is None else "["
        right = ")" if high_open or high is None else "]"
        lo = "-inf" if low is None else low
        hi = "inf" if high is None else high
        kind = "integers in " if integer else ""
        raise ValueError(f"{name}={value!r} is out of range; allowed: {kind}{left}{lo}, {hi}{right}")
