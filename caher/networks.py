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


class MLP(nn.Sequential):
    """``mlp``'s layers (same init draws, same state-dict keys) run as the actor runs them: with ``bf16``
    the hidden layers under bfloat16 autocast and the output layer in float32 on the upcast activations."""

    def __init__(self, inp: int, out: int, hidden: int = 256, layers: int = 3, bf16: bool = False):
        super().__init__(*mlp(inp, out, hidden, layers))
        self.bf16 = bf16

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        *hidden, last = self
        with _hidden_precision(x, self.bf16):
            for m in hidden:
                x = m(x)
        return last(x.float())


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


# -- K seeds stacked --------------------------------------------------------------------------------
# K independent seeds' networks as one module each: layer l of seed k is a (n, in, out) block of one
# (K * n, in, out) weight (n = 1 for actors, the n critics of TD3 for critics; seed-major: critic j of
# seed k is member k * n + j), so a (K * n, B, in) batch goes through every seed's layer in one
# ``baddbmm``. Weights are copied in from per-seed ``Actor``/``Critics`` (caher.stacked), so they are
# built uninitialised (no draw from torch's generator).
#
# bf16, two ways: ``hidden`` replaces the hidden layers' (weight, bias) pairs by bfloat16 copies cast
# once per update (caher.stacked.StackedAgent), or ``autocast=True`` runs the hidden layers under
# autocast as the single-seed networks do (each weight cast at each use). Either way the output layer
# runs in float32 on the upcast activations.

# Elementwise CPU kernels (fused Adam, polyak's lerp) step through a tensor in whole vectors and do
# its last ``numel % width`` elements with scalar code, which rounds differently (no fused
# multiply-add). A seed's part of a stacked parameter is therefore kept as a tensor of its own when
# its size is not a multiple of VEC floats (a multiple of every vector width and unroll), so that it
# is updated bit for bit as in a run alone (the 4-element actor and 2-element critic output biases).
VEC = 64


class StackedParam(nn.Module):
    """One parameter of K seeds, each seed's part of shape ``part`` (n, ...); ``value`` is (K * n, ...):
    one tensor, or K tensors joined at each use (see VEC)."""

    def __init__(self, k: int, part: tuple[int, ...]):
        super().__init__()
        self.k, self.n = k, part[0]
        self.split = math.prod(part) % VEC != 0
        if self.split:
            self.parts = nn.ParameterList(nn.Parameter(torch.empty(part)) for _ in range(k))
        else:
            self.whole = nn.Parameter(torch.empty(k * part[0], *part[1:]))

    @property
    def value(self) -> torch.Tensor:
        return torch.cat(list(self.parts)) if self.split else self.whole

    def seed_tensors(self) -> list[tuple[torch.Tensor, slice | None]]:
        """Per seed: (the parameter holding its part, the part's rows in it or None for all)."""
        if self.split:
            return [(p, None) for p in self.parts]
        return [(self.whole, slice(j * self.n, (j + 1) * self.n)) for j in range(self.k)]


class StackedLayer(nn.Module):
    def __init__(self, k: int, n: int, inp: int, out: int):
        super().__init__()
        self.weight, self.bias = StackedParam(k, (n, inp, out)), StackedParam(k, (n, 1, out))

    def pair(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self.weight.value, self.bias.value


def stacked_mlp(x: torch.Tensor, hidden, out_w: torch.Tensor, out_b: torch.Tensor, autocast: bool = False) -> torch.Tensor:
    """ReLU hidden layers ``hidden`` [(w, b)], then the output layer in float32; ``x`` (M, B, in)."""
    with _hidden_precision(x, autocast):
        h = x.to(hidden[0][0].dtype)
        for w, b in hidden:
            h = torch.relu(torch.baddbmm(b, h, w))
    return torch.baddbmm(out_b, h.float(), out_w)


class StackedActor(nn.Module):
    """K tanh actors; ``forward`` maps (K, B, obs+goal) to (K, B, act_dim). Parameters in the order
    of ``Actor.parameters()`` (each layer's weight, then bias)."""

    def __init__(self, k: int, inp: int, act_dim: int, hidden: int = 256, layers: int = 3, autocast: bool = False):
        super().__init__()
        dims = [inp] + [hidden] * layers + [act_dim]
        self.layers = nn.ModuleList(StackedLayer(k, 1, a, b) for a, b in zip(dims[:-1], dims[1:]))
        self.autocast = autocast

    def hidden(self):
        return [layer.pair() for layer in self.layers[:-1]]

    def forward(self, x: torch.Tensor, hidden=None) -> torch.Tensor:
        w, b = self.layers[-1].pair()
        return torch.tanh(stacked_mlp(x, hidden or self.hidden(), w, b, self.autocast))


class StackedCritics(nn.Module):
    """K seeds' ``n`` critics each; ``forward`` maps (K, B, .) inputs to (K, n, B). Parameters in the
    order of ``Critics.parameters()``."""

    def __init__(self, k: int, inp: int, act_dim: int, hidden: int = 256, layers: int = 3, n: int = 2,
                 autocast: bool = False):
        super().__init__()
        self.k, self.n, self.autocast = k, n, autocast
        dims = [inp + act_dim] + [hidden] * layers + [1]
        self.layers = nn.ModuleList(StackedLayer(k, n, a, b) for a, b in zip(dims[:-1], dims[1:]))

    def hidden(self):
        return [layer.pair() for layer in self.layers[:-1]]

    def forward(self, x: torch.Tensor, a: torch.Tensor, hidden=None) -> torch.Tensor:
        k, b = x.shape[0], x.shape[1]
        h = torch.cat([x, a], -1).unsqueeze(1).expand(k, self.n, b, -1).reshape(k * self.n, b, -1)
        hidden = hidden or self.hidden()
        with _hidden_precision(h, self.autocast):
            h = h.to(hidden[0][0].dtype)
            for w, bias in hidden:
                h = torch.relu(torch.baddbmm(bias, h, w))
        # The (256 -> 1) output layer seed by seed, one baddbmm of its n critics as Critics.forward does: BLAS
        # takes other kernels for matrix-vector products of another batch count, and they round differently.
        # (split, not slices: its backward joins the K gradients in one tensor instead of K zero-filled ones)
        w, bias = self.layers[-1].pair()
        n = self.n
        q = [torch.baddbmm(*t) for t in zip(bias.split(n), h.float().split(n), w.split(n))]
        return torch.cat(q).view(k, n, b)

    def first(self, t: torch.Tensor) -> torch.Tensor:
        """The first critic of every seed in a (K * n, ...) tensor: a (K, ...) view."""
        return t.view(self.k, self.n, *t.shape[1:])[:, 0]

    def q1_hidden(self):
        return [(self.first(w), self.first(b)) for w, b in self.hidden()]

    def q1(self, x: torch.Tensor, a: torch.Tensor, hidden=None) -> torch.Tensor:
        """Each seed's first critic alone (the actor's objective): (K, B). ``hidden``: see ``q1_hidden``."""
        hidden = hidden or self.q1_hidden()
        h = torch.cat([x, a], -1)
        with _hidden_precision(h, self.autocast):
            h = h.to(hidden[0][0].dtype)
            for w, b in hidden:
                h = torch.relu(torch.baddbmm(b, h, w))
        # The (256 -> 1) output layer one seed at a time, by addmm as Critics.q1 does: BLAS takes another
        # kernel for a matrix-vector product than for a batched one, and rounds differently.
        w, b = (self.first(t) for t in self.layers[-1].pair())
        return torch.stack([torch.addmm(*t) for t in zip(b.unbind(), h.float().unbind(), w.unbind())]).squeeze(-1)
