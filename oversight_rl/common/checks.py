"""Range checks of configuration values, with the message shape every setting uses:
``<dotted.field>=<value> is out of range; allowed: <range>``.

The config dataclasses call these from ``__post_init__``; keys and types are Hydra's and
OmegaConf's job (structured configs).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import TypeVar

from omegaconf import OmegaConf

T = TypeVar("T")

SEED_MAX = 2**32 - 1  # the seeds the noise streams' hash tells apart (physics/noise.py)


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
        check_keys(schema, values, group)
        node = OmegaConf.merge(node, values)
    return OmegaConf.to_object(node)


def check_keys(schema: type, values: Mapping, group: str = "") -> None:
    """Raise ``ValueError`` naming the first key of ``values`` (at any depth of nested config
    dataclasses) that ``schema`` does not know.

    Examples:
        >>> from oversight_rl.envs.factory import EnvConfig
        >>> check_keys(EnvConfig, {"params": {"excitaton_scale": 1.5}}, "env")
        Traceback (most recent call last):
        ...
        ValueError: env.params.excitaton_scale is not a setting of env.params; allowed: horizon, ...
    """
    known = {f.name: f for f in dataclasses.fields(schema)}
    hints = typing.get_type_hints(schema)
    where = f"{group}." if group else ""
    for key in values:
        if key not in known:
            names = ", ".join(known)
            raise ValueError(
                f"{where}{key} is not a setting of {group or schema.__name__}; allowed: {names}"
            )
        sub, inner = values[key], hints.get(key)
        if isinstance(sub, Mapping) and dataclasses.is_dataclass(inner):
            check_keys(inner, sub, f"{where}{key}")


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
    ok = ok and (integer or math.isfinite(value))  # inf and nan are never a setting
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
        raise ValueError(
            f"{name}={value!r} is out of range; allowed: {kind}{left}{lo}, {hi}{right}")


def check_seed(name: str, value) -> int:
    """A seed of the noise streams as an ``int``, or ``ValueError`` naming the 32-bit range
    that they hash (a larger seed would share its paths with a smaller one).

    Examples:
        >>> check_seed("eval.seed", 2**32)
        Traceback (most recent call last):
        ...
        ValueError: eval.seed=4294967296 is out of range; allowed: integers in [0, 4294967295] ...
    """
    try:
        return check_integer(name, value, 0, SEED_MAX)
    except ValueError as err:
        raise ValueError(f"{err} (the noise streams hash 32-bit seeds)") from None


def check_integer(name: str, value, low=None, high=None) -> int:
    """``value`` as an ``int`` (any integral number, NumPy's too, not a bool), or
    ``ValueError`` naming the range (:func:`check_range`).

    Examples:
        >>> check_integer("num_envs", 4.0, 1)
        Traceback (most recent call last):
        ...
        ValueError: num_envs=4.0 is out of range; allowed: integers in [1, inf)
    """
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        value = int(value)
    check_range(name, value, low, high, integer=True)
    return value


def check_writable(name: str, path: str | os.PathLike | None) -> None:
    """Raise ``ValueError`` naming the option unless a file can be written at ``path`` (its
    folder exists and is writable, and the path is not a folder); None passes. Checked at a
    command's start, so that a long job does not fail at its end."""
    if path is None:
        return
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise ValueError(f"{name} {path} is a folder; allowed: a file path")
    if not folder.is_dir():
        raise ValueError(f"{name} {path}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise ValueError(f"{name} {path} cannot be written (no permission)")


def short_repr(value, limit: int = 40) -> str:
    """``repr(value)`` cut to ``limit`` characters for a message (``...`` where cut)."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."
