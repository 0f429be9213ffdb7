"""Embeddings of the diffusion step and of the object condition (the BPS).

Shapes: ``B`` batch, ``E`` step-embedding width, ``G`` condition width.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn


class SinusoidalPosEmb(nn.Module):
    """Transformer-style sinusoidal embedding of a (diffusion-step) scalar.

    ``forward(t (B,)) -> (B, dim)``: ``[sin(t w_k), cos(t w_k)]`` with ``w_k`` geometric from
    1 to 1/10000 (as in Diffusion Policy's ``SinusoidalPosEmb``).
    """

    def __init__(self, dim: int):
        super().__init__()
        if dim % 2 or dim < 2:
            raise ValueError(f"sinusoidal embedding width must be even and >= 2, got {dim}")
        self.dim = dim

    def forward(self, t: Tensor) -> Tensor:
        half = self.dim // 2
        scale = math.log(10000.0) / max(half - 1, 1)
        freqs = torch.exp(torch.arange(half, device=t.device, dtype=torch.float32) * -scale)
        arg = t.to(torch.float32)[:, None] * freqs[None, :]
        return torch.cat([arg.sin(), arg.cos()], dim=-1)


class TimestepEncoder(nn.Module):
    """Diffusion-step embedding: sinusoidal → Linear(E, 4E) → Mish → Linear(4E, E).

    ``forward(t (B,) int or float) -> (B, E)``.
    """

    def __init__(self, dim: int):
        super().__init__()
        self.dim = dim
        self.net = nn.Sequential(
            SinusoidalPosEmb(dim), nn.Linear(dim, 4 * dim), nn.Mish(), nn.Linear(4 * dim, dim)
        )

    def forward(self, t: Tensor) -> Tensor:
        return self.net(t)


class ConditionEncoder(nn.Module):
    """Projects the (normalised) BPS ``(B, 4096)`` to the condition ``(B, G)``.

    ``hidden = ()`` with ``out_dim = None`` is the identity (Diffusion Policy feeds the raw
    global condition to every FiLM layer); otherwise an MLP
    ``Linear → Mish → ... → Linear(out_dim)``. Its output is computed once per object and
    reused for every sample and denoising step.
    """

    def __init__(self, in_dim: int, hidden: tuple[int, ...] = (), out_dim: int | None = None):
        super().__init__()
        self.in_dim = in_dim
        if out_dim is None:
            if hidden:
                raise ValueError("a condition encoder with hidden layers needs an out_dim")
            self.out_dim = in_dim
            self.net: nn.Module = nn.Identity()
            return
        self.out_dim = out_dim
        layers: list[nn.Module] = []
        width = in_dim
        for h in hidden:
            layers += [nn.Linear(width, h), nn.Mish()]
            width = h
        layers.append(nn.Linear(width, out_dim))
        self.net = nn.Sequential(*layers)

    def forward(self, cond: Tensor) -> Tensor:
        return self.net(cond)
