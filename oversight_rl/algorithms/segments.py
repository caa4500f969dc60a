"""Segment replay for CT-DDPG (docs/model.md section 7.4): vector steps in a ring, segments out.

TorchRL's replay buffers index single transitions, and its ``SliceSampler`` draws one fixed
slice length per call; CT-DDPG needs segments of consecutive decisions of one path with a length
drawn per segment. :class:`SegmentReplay` keeps the last ``capacity`` vector steps
``[steps, envs]`` in a ring (a preallocated tensordict, oldest step overwritten first) and
:meth:`SegmentReplay.sample` draws, with its own seeded generator:

1. a length ``l ~ U{min_length .. max_length}`` per segment;
2. a path uniformly, and a first step uniformly among the stored steps that leave room for
   ``l`` consecutive decisions (so a segment never runs past the newest step);
3. the segment is cut after the first terminal decision inside it (it never crosses an
   episode's end; the loss then uses the terminal value).

The batch is ``[segments, max_length]``, with ``"segment_mask"`` true on each segment's own
decisions and the drawn lengths under ``"drawn_length"``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase

from oversight_rl.common.checks import check_range

MASK = "segment_mask"
DRAWN = "drawn_length"


class SegmentReplay:
    """A ring of vector steps with per-segment random lengths.

    Args:
        capacity: transitions kept (``capacity // envs`` vector steps, set at the first write).
        min_length, max_length: segment length bounds (4 and 20).
        segments: segments per sample.
        keys: the transition entries stored.
        generator: the sampling generator (the learner saves its state).
    """

    def __init__(
        self,
        capacity: int,
        min_length: int,
        max_length: int,
        segments: int,
        keys: Sequence,
        generator: torch.Generator,
    ) -> None:
        check_range("algo.segment_min", min_length, 1, integer=True)
        check_range("algo.segment_max", max_length, min_length, integer=True)
        self.transitions, self.min_length, self.max_length = int(capacity), min_length, max_length
        self.capacity = 0  # vector steps, set at the first write
        self.segments, self.keys, self.generator = int(segments), list(keys), generator
        self._ring: TensorDictBase | None = None
        self.cursor = 0  # next slot to write
        self.steps = 0  # vector steps written in total

    def __len__(self) -> int:
        """Stored transitions."""
        return 0 if self._ring is None else min(self.steps, self.capacity) * self._ring.shape[1]

    def extend(self, rollout: TensorDictBase) -> None:
        """Append a round ``[envs, decisions]`` in decision order."""
        data = rollout.select(*self.keys).transpose(0, 1)  # [decisions, envs]
        if self._ring is None:
            self.capacity = self.transitions // data.shape[1]
            if self.capacity < self.max_length:
                raise ValueError(
                    f"algo.buffer_size={self.transitions} holds {self.capacity} vector steps of "
                    f"{data.shape[1]} paths; allowed: at least algo.segment_max="
                    f"{self.max_length} steps"
                )
            self._ring = data[0].expand(self.capacity, *data.shape[1:]).clone().zero_()
        for step in data.unbind(0):
            self._ring[self.cursor] = step
            self.cursor = (self.cursor + 1) % self.capacity
            self.steps += 1

    def sample(self) -> TensorDictBase:
        """``segments`` segments ``[segments, max_length]`` (see the module docstring)."""
        stored = min(self.steps, self.capacity)
        if stored < self.max_length:
            raise RuntimeError(
                f"the segment replay holds {stored} vector steps; sampling needs at least "
                f"algo.segment_max={self.max_length}"
            )
        g, n, envs = self.generator, self.segments, self._ring.shape[1]
        length = torch.randint(self.min_length, self.max_length + 1, (n,), generator=g)
        path = torch.randint(0, envs, (n,), generator=g)
        # first step, in age order 0 (oldest) .. stored - 1 (newest), leaving room for l steps
        room = stored - length + 1
        first = (torch.rand(n, generator=g, dtype=torch.float64) * room).long().clamp_max(room - 1)
        offsets = torch.arange(self.max_length)
        age = first[:, None] + offsets  # [n, L]
        oldest = (self.cursor - stored) % self.capacity
        slot = (oldest + age.clamp_max(stored - 1)) % self.capacity
        batch = self._ring[slot, path[:, None].expand_as(slot)]  # [n, L]
        within = offsets < length[:, None]
        terminal = batch.get(("next", "terminated")).squeeze(-1) & within
        # cut after the first terminal decision: steps after it belong to the next episode
        after_terminal = (terminal.long().cumsum(-1) - terminal.long()) > 0
        mask = within & ~after_terminal
        batch.set(MASK, mask[..., None])
        batch.set(DRAWN, length[:, None].expand_as(slot)[..., None])
        return batch

    def state_dict(self) -> dict:
        return {
            "ring": None if self._ring is None else self._ring.to_dict(),
            "capacity": self.capacity,
            "cursor": self.cursor,
            "steps": self.steps,
        }

    def load_state_dict(self, state: dict) -> None:
        ring = state["ring"]
        self._ring = (None if ring is None
                      else TensorDict(ring).auto_batch_size_(batch_dims=2).clone())
        self.cursor, self.steps = int(state["cursor"]), int(state["steps"])
        self.capacity = int(state["capacity"])

    def set_rng(self, generator: torch.Generator) -> None:
        """Sample with ``generator`` (the learner's, saved with its state)."""
        self.generator = generator
