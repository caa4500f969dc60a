"""Regime-routed networks: one independent network per regime (docs/model.md section 7.1).

:class:`RegimeRouted` holds one network per regime and sends each sample through the network
of its *current* regime. Nothing is shared between the networks, and a sample only reaches the
parameters of its own network, so a minibatch without any regime-``r`` sample leaves network
``r`` without a gradient. Actors and critics of every learner are built from it;
:func:`orthogonal_mlp` builds the spec's ``46 -> 128 -> 128 -> out`` SiLU networks with
orthogonal initialisation.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import torch
from torch import nn
from torchrl.modules import MLP


def orthogonal_mlp(
    in_features: int,
    out_features: int,
    hidden: Sequence[int] = (128, 128),
    activation: type[nn.Module] = nn.SiLU,
    hidden_gain: float = math.sqrt(2.0),
    output_gain: float = 1.0,
    output_bias: float | Sequence[float] | torch.Tensor = 0.0,
) -> MLP:
    """A TorchRL :class:`~torchrl.modules.MLP` with orthogonal weights and chosen biases.

    Hidden layers get orthogonal weights of gain ``hidden_gain`` and zero biases; the output
    layer gets orthogonal weights of gain ``output_gain`` and the bias ``output_bias`` (a scalar
    or one number per output).

    Args:
        in_features: input size.
        out_features: output size.
        hidden: widths of the hidden layers.
        activation: activation class between layers (none after the output layer).
        hidden_gain: orthogonal gain of the hidden layers.
        output_gain: orthogonal gain of the output layer.
        output_bias: initial output bias.

    Examples:
        >>> net = orthogonal_mlp(46, 1)
        >>> net(torch.zeros(5, 46)).shape
        torch.Size([5, 1])
    """
    net = MLP(
        in_features=in_features,
        out_features=out_features,
        num_cells=list(hidden),
        activation_class=activation,
    )
    linears = [m for m in net.modules() if isinstance(m, nn.Linear)]
    for layer in linears[:-1]:
        nn.init.orthogonal_(layer.weight, gain=hidden_gain)
        nn.init.zeros_(layer.bias)
    last = linears[-1]
    nn.init.orthogonal_(last.weight, gain=output_gain)
    with torch.no_grad():
        bias = torch.as_tensor(output_bias, dtype=last.bias.dtype)
        last.bias.copy_(bias.expand_as(last.bias))
    return net


class RegimeRouted(nn.Module):
    """Routes each sample through the network of its regime.

    ``forward(x, regime)`` evaluates network ``r`` only on the rows whose regime is ``r``
    (no shared parameters, no gradient into another regime's network) and scatters the results
    back into the batch order. Any leading batch shape is accepted; ``regime`` is an integer (or
    integer-valued) tensor of the batch shape, optionally with a trailing 1.

    Args:
        networks: one network per regime, regime ``r`` at position ``r``; all map
            ``[m, in_features]`` to ``[m, out_features]``.

    Examples:
        >>> routed = RegimeRouted([orthogonal_mlp(3, 2), orthogonal_mlp(3, 2)])
        >>> x, regime = torch.randn(4, 3), torch.tensor([[0], [1], [1], [0]])
        >>> torch.allclose(routed(x, regime)[1], routed.networks[1](x[1:3])[0])
        True
    """

    def __init__(self, networks: Sequence[nn.Module]) -> None:
        super().__init__()
        if len(networks) < 1:
            raise ValueError("RegimeRouted needs at least one network")
        self.networks = nn.ModuleList(networks)

    @classmethod
    def build(cls, n_regimes: int, factory: Callable[[], nn.Module]) -> RegimeRouted:
        """``n_regimes`` independent networks from ``factory`` (called once per regime)."""
        return cls([factory() for _ in range(n_regimes)])

    @property
    def n_regimes(self) -> int:
        return len(self.networks)

    def forward(self, x: torch.Tensor, regime: torch.Tensor) -> torch.Tensor:
        batch = x.shape[:-1]
        if regime.shape not in (batch, (*batch, 1)):
            raise ValueError(
                f"regime has shape {tuple(regime.shape)}; expected {tuple(batch)} or "
                f"{(*batch, 1)} for inputs of shape {tuple(x.shape)}"
            )
        flat_x = x.reshape(-1, x.shape[-1])
        flat_r = regime.reshape(-1).long()
        if flat_r.numel() and (int(flat_r.min()) < 0 or int(flat_r.max()) >= self.n_regimes):
            raise ValueError(
                f"regime values must lie in [0, {self.n_regimes - 1}], got "
                f"{flat_r.unique().tolist()}"
            )
        out = None
        for r, net in enumerate(self.networks):
            rows = (flat_r == r).nonzero().squeeze(1)
            if rows.numel() == 0:
                continue  # no sample of this regime: its network is not touched
            values = net(flat_x.index_select(0, rows))
            if out is None:
                out = values.new_zeros(flat_x.shape[0], values.shape[-1])
            out = out.index_copy(0, rows, values)
        if out is None:  # empty batch: run regime 0 on nothing to learn the output width
            out = self.networks[0](flat_x)
        return out.reshape(*batch, out.shape[-1])
