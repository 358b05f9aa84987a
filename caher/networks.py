"""Actor and twin critic MLPs (hidden ReLU layers, tanh actor output).

The critics of TD3 are one module: an ensemble of ``n`` MLPs evaluated with batched matmuls, so
both critics cost one call.

``bf16=True`` is mixed precision: hidden layers run under bfloat16 autocast (weights stay float32,
so Adam and polyak work on float32 masters) and the output layer runs in float32 on the upcast
activations, so Q-values and actions keep float32 resolution.
"""

from __future__ import annotations

import math
from contextlib import nullcontext

import torch
from torch import nn


def mlp(inp: int, out: int, hidden: int, layers: int) -> nn.Sequential:
    mods, d = [], inp
    for _ in range(layers):
        mods += [nn.Linear(d, hidden), nn.ReLU()]
        d = hidden
    mods.append(nn.Linear(d, out))
    return nn.Sequential(*mods)


def _hidden_precision(x: torch.Tensor, bf16: bool):
    """bfloat16 autocast for the hidden layers when ``bf16``, else nothing."""
    return torch.autocast(x.device.type, dtype=torch.bfloat16) if bf16 else nullcontext()


class Actor(nn.Module):
    """Deterministic policy ``tanh(MLP(obs||goal))`` with outputs in ``[-1, 1]``."""

    def __init__(self, inp: int, act_dim: int, hidden: int = 256, layers: int = 3, bf16: bool = False):
        super().__init__()
        self.net = mlp(inp, act_dim, hidden, layers)
        self.bf16 = bf16

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        with _hidden_precision(x, self.bf16):
            h = self.net[:-1](x)
        return torch.tanh(self.net[-1](h.float()))


class EnsembleLinear(nn.Module):
    """``n`` independent linear layers applied to a (n, B, in) batch in one ``baddbmm``."""

    def __init__(self, n: int, inp: int, out: int):
        super().__init__()
        self.weight = nn.Parameter(torch.empty(n, inp, out))
        self.bias = nn.Parameter(torch.empty(n, 1, out))
        bound = 1.0 / math.sqrt(inp)  # same init as nn.Linear
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class Critics(nn.Module):
    """``n`` Q-networks on (obs||goal, action); ``forward`` returns (n, B)."""

    def __init__(self, inp: int, act_dim: int, hidden: int = 256, layers: int = 3, n: int = 2, bf16: bool = False):
        super().__init__()
        self.n, self.bf16 = n, bf16
        dims = [inp + act_dim] + [hidden] * layers
        self.layers = nn.ModuleList(EnsembleLinear(n, a, b) for a, b in zip(dims[:-1], dims[1:]))
        self.out = EnsembleLinear(n, hidden, 1)

    def forward(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        h = torch.cat([x, a], -1).unsqueeze(0).expand(self.n, -1, -1)
        with _hidden_precision(h, self.bf16):
            for layer in self.layers:
                h = torch.relu(layer(h))
        return self.out(h.float()).squeeze(-1)

    def q1(self, x: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """The first critic alone (the actor's objective), without computing the others."""
        h = torch.cat([x, a], -1)
        with _hidden_precision(h, self.bf16):
            for layer in self.layers:
                h = torch.relu(torch.addmm(layer.bias[0], h, layer.weight[0]))
        return torch.addmm(self.out.bias[0], h.float(), self.out.weight[0]).squeeze(-1)
