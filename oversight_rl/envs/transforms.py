"""TorchRL transforms: the public Hawkes filter bank and the 46-number policy observation.

:class:`HawkesFilterBank` rebuilds the exponential filters
``Z^{k,j}_t = sum_{type-j incidents s < t} exp(-beta_k (t - s))`` from the incident ages an
environment reports at each step, so it works on any environment that reports incident times
(padded ages plus a mask). :class:`PolicyObservation` assembles the observation vector
``O = (t, X, I, Z (S first), N^S, N^A, 1{I=1} a_raw)`` of docs/model.md section 5.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import Transform
from torchrl.envs.transforms.utils import _get_reset

from oversight_rl.common.masks import rows_with_any
from oversight_rl.physics.params import ModelParams

_LOCKSTEP_ROWS = 32  # rows of the shared decay block (a multiple of every SIMD loop's width)


def _decay(elapsed: torch.Tensor, rates: torch.Tensor) -> torch.Tensor:
    """``exp(-elapsed * rates)``, ``[..., 1, K]``.

    Paths in lockstep (one elapsed time for all, as the env steps them) share one row. It is
    computed on a block of identical rows whose length is a multiple of the SIMD loop width, so
    torch's vectorised ``exp`` makes it, as on the full tensor: the same numbers bit for bit
    (tested at the batch sizes of the committed runs), without one ``exp`` per path.
    """
    if elapsed.numel() > _LOCKSTEP_ROWS:
        low, high = torch.aminmax(elapsed)
        if bool(low == high):  # NaN compares unequal: such a batch takes the general path
            block = torch.exp(-low.expand(_LOCKSTEP_ROWS)[:, None] * rates)
            return block[0].expand(*elapsed.shape[:-1], 1, rates.numel())
    return torch.exp(-elapsed[..., None] * rates)


def filter_update(
    filters: torch.Tensor,
    elapsed: torch.Tensor,
    ages: torch.Tensor,
    mask: torch.Tensor,
    rates: torch.Tensor,
) -> torch.Tensor:
    """One step of the filter recursion ``Z <- Z e^{-beta dt} + sum_s e^{-beta age_s}``.

    Args:
        filters: ``[..., C, K]`` filters at the previous epoch.
        elapsed: ``[..., 1]`` time since the previous epoch.
        ages: ``[..., C, S]`` ages (at the new epoch) of the incidents since the previous one.
        mask: ``[..., C, S]`` which age slots hold an incident.
        rates: ``[K]`` filter rates.
    """
    out = (filters * _decay(elapsed, rates)).contiguous()
    flat_mask = mask.reshape(-1, *mask.shape[-2:])
    rows = rows_with_any(flat_mask)  # most paths saw no incident
    if rows.numel():
        row, channel, slot = flat_mask.index_select(0, rows).nonzero(as_tuple=True)
        row = rows[row]
        gains = torch.exp(-ages.reshape(flat_mask.shape)[row, channel, slot][:, None] * rates)
        # ``out`` is a new tensor of its own: the gains go in in place
        out.view(-1, *out.shape[-2:]).index_put_((row, channel), gains, accumulate=True)
    return out


class HawkesFilterBank(Transform):
    """Exponential filter bank of observed incident times, as a TorchRL transform.

    At each step the filters decay over the elapsed time (read from ``time_key`` in the current
    and the next tensordict) and gain ``exp(-beta_k age)`` for each reported incident. A reset
    path starts again from zero filters. With ``enabled=False`` the output keeps its shape and
    stays zero (the "unfiltered" learners).

    Args:
        rates: the filter rates ``beta_k`` (default: the spec's grid ``k / 4``, ``k = 1..20``).
        ages_key: padded incident ages ``[..., C, S]`` reported by the environment.
        mask_key: which age slots hold an incident.
        time_key: the decision time ``[..., 1]``.
        out_key: where the ``[..., C, K]`` filters are written.
        enabled: compute the filters (True) or keep them at zero (False).

    Examples:
        >>> from torchrl.envs import TransformedEnv
        >>> from oversight_rl.envs import TurbulentOversightEnv
        >>> env = TransformedEnv(TurbulentOversightEnv(batch_size=4), HawkesFilterBank())
        >>> env.reset()["filters"].shape
        torch.Size([4, 2, 20])
    """

    def __init__(
        self,
        rates: Sequence[float] | torch.Tensor | None = None,
        ages_key: str = "incident_ages",
        mask_key: str = "incident_mask",
        time_key: str = "t",
        out_key: str = "filters",
        enabled: bool = True,
    ) -> None:
        super().__init__(in_keys=[ages_key, mask_key, time_key], out_keys=[out_key])
        if rates is None:
            rates = ModelParams().filter_rates
        rates = torch.as_tensor(rates, dtype=torch.float64)
        if rates.ndim != 1 or rates.numel() == 0 or not bool((rates > 0).all()):
            raise ValueError(
                f"rates must be a non-empty 1-D sequence of positive numbers, got {rates}"
            )
        self.register_buffer("rates", rates)
        self.ages_key, self.mask_key, self.time_key, self.out_key = (
            ages_key, mask_key, time_key, out_key,
        )
        self.enabled = bool(enabled)

    def _shape(self, ages: torch.Tensor) -> tuple[int, ...]:
        return (*ages.shape[:-1], self.rates.numel())

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        ages = next_tensordict.get(self.ages_key)
        previous = tensordict.get(self.out_key, default=None)
        if previous is None:
            previous = torch.zeros(self._shape(ages), dtype=ages.dtype, device=ages.device)
        if not self.enabled:
            return next_tensordict.set(self.out_key, torch.zeros_like(previous))
        before = tensordict.get(self.time_key, default=None)
        if before is None:
            raise ValueError(
                f"the tensordict given to step has no {self.time_key!r}; allowed: the one the "
                "env returned (from reset or the previous step) with an 'action' set in it"
            )
        elapsed = next_tensordict.get(self.time_key) - before
        filters = filter_update(
            previous, elapsed, ages, next_tensordict.get(self.mask_key),
            self.rates.to(ages.dtype),
        )
        return next_tensordict.set(self.out_key, filters)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        ages = tensordict_reset.get(self.ages_key)
        zeros = torch.zeros(self._shape(ages), dtype=ages.dtype, device=ages.device)
        previous = tensordict.get(self.out_key, default=None) if tensordict is not None else None
        if previous is None or not self.enabled:
            return tensordict_reset.set(self.out_key, zeros)
        reset = _get_reset("_reset", tensordict)
        keep = ~reset.reshape(*reset.shape, *([1] * (ages.dim() - reset.dim())))
        return tensordict_reset.set(self.out_key, torch.where(keep, previous, zeros))

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        ages_spec = observation_spec[self.ages_key]
        observation_spec[self.out_key] = Unbounded(
            shape=self._shape(ages_spec), dtype=ages_spec.dtype, device=ages_spec.device
        )
        return observation_spec

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError(
            "HawkesFilterBank is a recursion over a trajectory: use it inside a TransformedEnv "
            "(or call filter_update on stored trajectories)"
        )


def filter_columns(filters: int) -> slice:
    """The columns of the ``filters`` filter coordinates ``Z`` (two channels times the
    filters per channel) in a :class:`PolicyObservation` vector: right after ``(t, X, I)``.

    >>> filter_columns(40)
    slice(3, 43, None)
    """
    return slice(3, 3 + filters)


OBSERVATIONS = {  # env.observation -> the pieces of the policy's observation, in order
    "public": ("t", "quality", "regime", "filters", "incident_counts", "recommendation"),
    "full": ("t", "quality", "regime", "filters", "incident_counts", "recommendation",
             ("info", "recommendation_error"), ("info", "raw_recommendation")),
}


class PolicyObservation(Transform):
    """Concatenates the public observation pieces into the policy's observation vector.

    The order is the spec's: ``(t, X, I, filters (C x K, channel S first), N^S, N^A,
    masked raw recommendation)``, 46 numbers at baseline (:data:`OBSERVATIONS` ``"public"``);
    the full observation (``"full"``) appends what only the oracle sees, the AI's error ``R``
    and the raw recommendation ``a* + R`` in both regimes (48 numbers).

    Args:
        in_keys: the pieces, in order (the defaults match :class:`TurbulentOversightEnv` with a
            :class:`HawkesFilterBank` in front).
        out_key: the observation key.
        group: a sub-tensordict that holds the pieces and receives the observation, with its
            own batch dimensions (``"agents"``: one observation per agent of a network env).
    """

    DEFAULT_KEYS = OBSERVATIONS["public"]

    def __init__(
        self,
        in_keys: Sequence[str] = DEFAULT_KEYS,
        out_key: str = "observation",
        group: str | None = None,
    ):
        def key(name):
            return name if group is None else (group, *((name,) if isinstance(name, str)
                                                        else name))

        super().__init__(in_keys=[key(k) for k in in_keys], out_keys=[key(out_key)])
        self.group = group

    def _pieces(self, tensordict: TensorDictBase) -> torch.Tensor:
        batch_dims = (tensordict if self.group is None else tensordict.get(self.group)).batch_dims
        values = [tensordict.get(key) for key in self.in_keys]
        dtype = next(v.dtype for v in values if v.is_floating_point())
        return torch.cat([v.flatten(batch_dims).to(dtype) for v in values], dim=-1)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return next_tensordict.set(self.out_keys[0], self._pieces(next_tensordict))

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._call(tensordict_reset)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The observation of a tensordict that holds the pieces (outside an env: states built
        by hand, stored trajectories)."""
        return self._call(tensordict)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        batch = (observation_spec if self.group is None else observation_spec[self.group]).shape
        size, dtype = 0, None
        for key in self.in_keys:
            spec = observation_spec[key]
            size += int(torch.Size(spec.shape[len(batch):]).numel())
            if spec.dtype.is_floating_point:
                dtype = dtype or spec.dtype
        observation_spec[self.out_keys[0]] = Unbounded(
            shape=(*batch, size), dtype=dtype, device=observation_spec.device
        )
        return observation_spec
