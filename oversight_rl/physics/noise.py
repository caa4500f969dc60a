"""Common random numbers: counter-based noise streams (docs/model.md section 5).

Every random number of the simulator is a hash of ``(seed, path id, episode, microstep, draw
slot)``. Nothing depends on the policy, on the batch size or on the order in which paths are
stepped, so two policies evaluated with the same seed see the same candidate streams, path by
path. The hash is the 32-bit MurmurHash3 finaliser applied to ``table[counter] XOR key[path]``:
the per-counter table and the per-path key are themselves hashed, so the streams of two paths
never overlap in a structured way. The arithmetic is int32 with wrap-around (PyTorch's int32
kernels are several times faster than its int64 ones on the CPU); shifts are made logical by
masking.

Draw slots per microstep (``MICROSTEP_DRAWS``): one Box-Muller pair (the normal of the exact OU
step of ``X``, which carries ``W0`` and ``W_AI`` together since both enter with frozen
coefficients, and the normal of ``W_R``), the incident candidate-count uniform of each channel,
the switch-candidate count uniform and the switch acceptance uniform. Each incident candidate has
three more uniforms: its time inside the microstep, its acceptance uniform and its mark.
Uniforms carry 24 random bits (in float32 and float64 alike).
"""

from __future__ import annotations

import functools
import math

import torch

from oversight_rl.common.checks import SEED_MAX

MICROSTEP_DRAWS = 6
CANDIDATE_DRAWS = 3
_KEY_SALT = 0x9E3779B9
_CANDIDATE_OFFSET = 0x68E31DA4
_AGENT_SALT = 0x2545F491
_M1 = -2048144789  # 0x85EBCA6B as a signed int32
_M2 = -1028477387  # 0xC2B2AE35 as a signed int32


def as_int32(x: torch.Tensor | int) -> torch.Tensor:
    """The low 32 bits of an integer tensor, as int32 (two's complement)."""
    x = torch.as_tensor(x, dtype=torch.int64)
    return (((x & 0xFFFFFFFF) ^ 0x80000000) - 0x80000000).to(torch.int32)


def fmix32(x: torch.Tensor) -> torch.Tensor:
    """MurmurHash3's 32-bit finaliser on int32 tensors (wrap-around arithmetic)."""
    x = x ^ ((x >> 16) & 0xFFFF)
    x = x * _M1
    x = x ^ ((x >> 13) & 0x7FFFF)
    x = x * _M2
    return x ^ ((x >> 16) & 0xFFFF)


def hash_to_uniform(h: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """Map 32-bit hashes to uniforms in the open interval (0, 1), from their top 24 bits."""
    return (((h >> 8) & 0xFFFFFF).to(dtype) + 0.5) * 2.0**-24


class CommonNoise:
    """Counter-based noise streams.

    The counter tables do not depend on the seed; the seed enters through the per-path keys.

    Args:
        microsteps_per_episode: length of an episode in microsteps.
        channels: number of incident channels (2: state and action).
        capacity: candidate slots per channel and microstep.
        device: where the tables live.

    Examples:
        >>> noise = CommonNoise(microsteps_per_episode=800)
        >>> keys = noise.path_keys(0, torch.arange(4), torch.zeros(4, dtype=torch.long))
        >>> noise.microstep_hashes(keys, torch.zeros(4, dtype=torch.long), 5).shape
        torch.Size([5, 4, 6])
    """

    def __init__(
        self,
        microsteps_per_episode: int,
        channels: int = 2,
        capacity: int = 10,
        device: torch.device | str = "cpu",
    ) -> None:
        self.channels = channels
        self.capacity = capacity
        self._microstep_table, self._candidate_table = _counter_tables(
            microsteps_per_episode, channels, capacity, str(torch.device(device))
        )

    @property
    def microstep_bits(self) -> torch.Tensor:
        """The per-microstep counter table as the uint32 bit patterns, in int64."""
        return self.key_bits(self._microstep_table)

    @property
    def candidate_bits(self) -> torch.Tensor:
        """The per-candidate counter table as the uint32 bit patterns, in int64."""
        return self.key_bits(self._candidate_table)

    @staticmethod
    def key_bits(keys: torch.Tensor) -> torch.Tensor:
        """int32 keys or hashes as their uint32 bit patterns, in int64 (for compiled code)."""
        return keys.to(torch.int64) & 0xFFFFFFFF

    @staticmethod
    def path_keys(seed: int, path_ids: torch.Tensor, episodes: torch.Tensor) -> torch.Tensor:
        """One 32-bit key per path from the seed, the path id and the path's episode counter.

        The hash takes every bit of a seed in ``[0, SEED_MAX]``; a seed outside raises
        ``ValueError`` (folding it would give two seeds the same paths)."""
        seed = int(seed)
        if not 0 <= seed <= SEED_MAX:
            raise ValueError(
                f"seed={seed} is out of range; allowed: integers in [0, {SEED_MAX}] (the noise "
                "streams hash 32-bit seeds)"
            )
        seed_key = fmix32(as_int32(seed ^ _KEY_SALT)).to(path_ids.device)
        key = fmix32(as_int32(path_ids) ^ seed_key)
        return fmix32(key ^ as_int32(episodes).to(path_ids.device))

    @staticmethod
    def agent_keys(keys: torch.Tensor, agents: torch.Tensor) -> torch.Tensor:
        """The keys of agent ``agents[p]`` of the paths with keys ``keys[p]``.

        Agent 0 keeps the path's key, so that its streams are the single-agent streams; agent
        ``i > 0`` hashes the key with ``i``."""
        agents = agents.to(keys.device)
        salted = fmix32(as_int32(agents.long() ^ _AGENT_SALT).to(keys.device))
        return torch.where(agents == 0, keys, fmix32(keys ^ salted))

    def microstep_hashes(
        self, keys: torch.Tensor, first_microstep: torch.Tensor, count: int
    ) -> torch.Tensor:
        """Hashes ``[count, n, MICROSTEP_DRAWS]`` for microsteps ``first_microstep[p] + j``,
        ``j = 0..count-1``, of each path ``p`` (see :func:`hash_to_uniform`)."""
        steps = first_microstep[None, :] + torch.arange(count, device=keys.device)[:, None]
        table = self._microstep_table.index_select(0, steps.view(-1)).view(*steps.shape, -1)
        return fmix32(table ^ keys[None, :, None])

    def candidate_hashes(self, keys: torch.Tensor, row: torch.Tensor) -> torch.Tensor:
        """Hashes ``[m, CANDIDATE_DRAWS]`` (time, acceptance, mark) of ``m`` candidates, each
        given by its path key and its row ``(microstep * channels + channel) * capacity + slot``
        (episode microstep, channel, candidate slot)."""
        return fmix32(self._candidate_table.index_select(0, row) ^ keys[:, None])


@functools.lru_cache(maxsize=8)
def _counter_tables(
    microsteps_per_episode: int, channels: int, capacity: int, device: str
) -> tuple[torch.Tensor, torch.Tensor]:
    """The hashed per-microstep and per-candidate counter tables (read-only; built once per
    process for each shape and device)."""
    counters = as_int32(torch.arange(microsteps_per_episode * MICROSTEP_DRAWS)).to(device)
    microstep_table = fmix32(fmix32(counters)).view(-1, MICROSTEP_DRAWS)
    n_candidate = microsteps_per_episode * channels * capacity * CANDIDATE_DRAWS
    counters = as_int32(torch.arange(n_candidate) + _CANDIDATE_OFFSET).to(device)
    return microstep_table, fmix32(fmix32(counters)).view(-1, CANDIDATE_DRAWS)


def box_muller(u1: torch.Tensor, u2: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Two independent standard normals from two independent uniforms in (0, 1)."""
    radius = torch.sqrt(-2.0 * torch.log(u1))
    angle = (2.0 * math.pi) * u2
    return radius * torch.cos(angle), radius * torch.sin(angle)
