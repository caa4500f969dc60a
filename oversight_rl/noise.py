"""Common random numbers: counter-based noise streams (spec section 5).

Every random number of the simulator is a hash of ``(seed, path id, episode, microstep, draw
slot)``. Nothing depends on the policy, on the batch size or on the order in which paths are
stepped, so two policies evaluated with the same seed see the same candidate streams, path by
path. The hash is the 32-bit MurmurHash3 finaliser applied to ``table[counter] XOR key[path]``:
the per-counter table and the per-path key are themselves hashed, so the streams of two paths
never overlap in a structured way.

Draw slots per microstep (``MICROSTEP_DRAWS``): one Box-Muller pair (the normal of the exact OU
step of ``X``, which carries ``W0`` and ``W_AI`` together since both enter with frozen
coefficients, and the normal of ``W_R``), the incident candidate-count uniform of each channel,
the switch-candidate count uniform and the switch acceptance uniform. Each incident candidate has three more
uniforms: its time inside the microstep, its acceptance uniform and its mark.
"""

from __future__ import annotations

import math

import torch

MASK32 = 0xFFFFFFFF
MICROSTEP_DRAWS = 6
CANDIDATE_DRAWS = 3
_KEY_SALT = 0x9E3779B9
_CANDIDATE_OFFSET = 0x68E31DA4


def fmix32(x: torch.Tensor) -> torch.Tensor:
    """MurmurHash3's 32-bit finaliser on int64 tensors holding values in ``[0, 2^32)``."""
    x = x ^ (x >> 16)
    x = (x * 0x85EBCA6B) & MASK32
    x = x ^ (x >> 13)
    x = (x * 0xC2B2AE35) & MASK32
    return x ^ (x >> 16)


def hash_to_uniform(h: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """Map 32-bit hashes to uniforms in the open interval (0, 1) (24 bits in float32)."""
    if dtype == torch.float32:
        return ((h >> 8).to(dtype) + 0.5) * 2.0**-24
    return (h.to(dtype) + 0.5) * 2.0**-32


class CommonNoise:
    """Counter-based noise streams for a fixed seed.

    The counter tables do not depend on the seed; the seed enters through the per-path keys.

    Args:
        microsteps_per_episode: length of an episode in microsteps.
        channels: number of incident channels (2: state and action).
        capacity: candidate slots per channel and microstep.
        device: where the tables live.

    Examples:
        >>> noise = CommonNoise(microsteps_per_episode=800)
        >>> keys = noise.path_keys(0, torch.arange(4), torch.zeros(4, dtype=torch.long))
        >>> noise.microstep_uniforms(keys, torch.zeros(4, dtype=torch.long), 5).shape
        torch.Size([4, 5, 6])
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
        counters = torch.arange(microsteps_per_episode * MICROSTEP_DRAWS, device=device)
        self._microstep_table = fmix32(fmix32(counters)).view(-1, MICROSTEP_DRAWS)
        n_candidate = microsteps_per_episode * channels * capacity * CANDIDATE_DRAWS
        counters = torch.arange(n_candidate, device=device) + _CANDIDATE_OFFSET
        self._candidate_table = fmix32(fmix32(counters)).view(
            microsteps_per_episode, channels, capacity, CANDIDATE_DRAWS
        )

    @staticmethod
    def path_keys(seed: int, path_ids: torch.Tensor, episodes: torch.Tensor) -> torch.Tensor:
        """One 32-bit key per path from the seed, the path id and the path's episode counter."""
        folded = (int(seed) & MASK32) ^ ((int(seed) >> 32) & MASK32)
        seed_key = fmix32(torch.tensor(folded ^ _KEY_SALT, device=path_ids.device))
        key = fmix32((path_ids.long() & MASK32) ^ seed_key)
        return fmix32(key ^ (episodes.long() & MASK32))

    def microstep_uniforms(
        self, keys: torch.Tensor, first_microstep: torch.Tensor, count: int
    ) -> torch.Tensor:
        """Uniform hashes of shape ``[n, count, MICROSTEP_DRAWS]`` for microsteps
        ``first_microstep[p] + 0..count-1`` of each path (as int64 hashes, see
        :func:`hash_to_uniform`)."""
        steps = first_microstep[:, None] + torch.arange(count, device=keys.device)
        return fmix32(self._microstep_table[steps] ^ keys[:, None, None])

    def candidate_uniforms(
        self,
        keys: torch.Tensor,
        microstep: torch.Tensor,
        channel: torch.Tensor,
        slot: torch.Tensor,
    ) -> torch.Tensor:
        """Hashes ``[m, CANDIDATE_DRAWS]`` (time, acceptance, mark) of ``m`` candidates, each
        given by its path key, episode microstep, channel and slot."""
        return fmix32(self._candidate_table[microstep, channel, slot] ^ keys[:, None])


def box_muller(u1: torch.Tensor, u2: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Two independent standard normals from two independent uniforms in (0, 1)."""
    radius = torch.sqrt(-2.0 * torch.log(u1))
    angle = (2.0 * math.pi) * u2
    return radius * torch.cos(angle), radius * torch.sin(angle)
