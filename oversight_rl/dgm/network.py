"""The gated DGM network of Sirignano and Spiliopoulos (2018) and the terminal-condition ansatz.

:class:`DGMNet` maps an input ``s`` to a scalar through an input layer, ``depth`` gated blocks
and a linear output::

    S_1     = tanh(W_1 s + b_1)
    Z_l     = tanh(U_z s + W_z S_l + b_z)        G_l = tanh(U_g s + W_g S_l + b_g)
    R_l     = tanh(U_r s + W_r S_l + b_r)        H_l = tanh(U_h s + W_h (S_l * R_l) + b_h)
    S_{l+1} = (1 - G_l) * H_l + Z_l * S_l
    F(s)    = w . S_{L+1} + b

:class:`DGMValue` imposes the terminal condition exactly (docs/model.md section 6):
``V(t, x, ...) = g(x) + (T - t) (c + F(t, x, ...))``, so ``V(T, x, ...) = g(x)`` for every
parameter value. Inputs are rows ``[t, x, ...]``; time enters ``F`` rescaled to ``2 t / T - 1``
(the other coordinates are O(1) already). The activation is ``tanh``, smooth enough for the
second derivatives of the HJB residual.
"""

from __future__ import annotations

import torch
from torch import nn

from oversight_rl.physics.params import ModelParams


class DGMBlock(nn.Module):
    """One gated DGM block: ``S -> (1 - G) * H + Z * S`` with the Z, G, R, H gates."""

    def __init__(self, in_features: int, width: int) -> None:
        super().__init__()
        self.input_gates = nn.Linear(in_features, 4 * width)  # U_z, U_g, U_r, U_h and biases
        self.state_gates = nn.Linear(width, 3 * width, bias=False)  # W_z, W_g, W_r
        self.state_h = nn.Linear(width, width, bias=False)  # W_h
        self.width = width

    def forward(self, s: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        u_z, u_g, u_r, u_h = self.input_gates(s).split(self.width, dim=-1)
        w_z, w_g, w_r = self.state_gates(state).split(self.width, dim=-1)
        z, g, r = torch.tanh(u_z + w_z), torch.tanh(u_g + w_g), torch.tanh(u_r + w_r)
        h = torch.tanh(u_h + self.state_h(state * r))
        return (1.0 - g) * h + z * state


class DGMNet(nn.Module):
    """Gated DGM network ``F: R^d -> R`` (input layer, ``depth`` blocks, linear output).

    Weights are Xavier-normal, biases zero; the output layer starts at zero, so ``F = 0`` at
    initialisation.

    Args:
        in_features: input dimension ``d``.
        width: hidden width (default 64).
        depth: number of gated blocks (default 1).

    Examples:
        >>> net = DGMNet(3, width=8, depth=2)
        >>> net(torch.randn(5, 3)).shape
        torch.Size([5])
    """

    def __init__(self, in_features: int, width: int = 64, depth: int = 1) -> None:
        super().__init__()
        if in_features < 1 or width < 1 or depth < 1:
            raise ValueError(
                f"DGMNet needs in_features, width and depth >= 1, got {in_features}, {width}, "
                f"{depth}"
            )
        self.in_features, self.width, self.depth = int(in_features), int(width), int(depth)
        self.input_layer = nn.Linear(in_features, width)
        self.blocks = nn.ModuleList(DGMBlock(in_features, width) for _ in range(depth))
        self.output_layer = nn.Linear(width, 1)
        for module in self.modules():
            if isinstance(module, nn.Linear):
                nn.init.xavier_normal_(module.weight)
                if module.bias is not None:
                    nn.init.zeros_(module.bias)
        nn.init.zeros_(self.output_layer.weight)

    def forward(self, s: torch.Tensor) -> torch.Tensor:
        if s.shape[-1] != self.in_features:
            raise ValueError(f"DGMNet expects {self.in_features} input features, got {s.shape[-1]}")
        state = torch.tanh(self.input_layer(s))
        for block in self.blocks:
            state = block(s, state)
        return self.output_layer(state).squeeze(-1)


class DGMValue(nn.Module):
    """Value network with the exact terminal condition ``V = g(x) + (T - t) (c + F(t, x, ...))``.

    Args:
        params: model parameters (``g`` and the horizon ``T``).
        in_features: input dimension; columns 0 and 1 are ``t`` and ``x``.
        width: hidden width of ``F``.
        depth: gated blocks of ``F``.
        offset: the constant ``c``, a rough running reward rate (spec: -8 oracle, -12 human).

    Examples:
        >>> v = DGMValue(ModelParams(), in_features=4, width=8, offset=-12.0)
        >>> s = torch.tensor([[8.0, 0.5, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
        >>> torch.allclose(v(s)[0], ModelParams().terminal_reward(torch.tensor(0.5)))
        True
        >>> round(v(s)[1].item() - float(ModelParams().terminal_reward(0.0)), 4)  # F = 0 at init
        -96.0
    """

    def __init__(
        self,
        params: ModelParams,
        in_features: int,
        width: int = 64,
        depth: int = 1,
        offset: float = 0.0,
    ) -> None:
        super().__init__()
        if in_features < 2:
            raise ValueError(f"DGMValue needs at least the inputs (t, x), got {in_features}")
        self.params = params
        self.horizon = float(params.horizon)
        self.offset = float(offset)
        self.net = DGMNet(in_features, width, depth)
        scale, shift = torch.ones(in_features), torch.zeros(in_features)
        scale[0], shift[0] = 2.0 / self.horizon, -1.0  # t -> 2 t / T - 1
        self.register_buffer("input_scale", scale)
        self.register_buffer("input_shift", shift)

    def forward(self, s: torch.Tensor) -> torch.Tensor:
        t, x = s[..., 0], s[..., 1]
        f = self.net(torch.addcmul(self.input_shift, s, self.input_scale))
        return self.params.terminal_reward(x) + (self.horizon - t) * (self.offset + f)
