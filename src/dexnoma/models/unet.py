"""The pose denoiser: Diffusion Policy's conditional U-Net, made correct for one vector.

Diffusion Policy's ``ConditionalUnet1D`` (Chi et al. 2023), which DexNoMa uses with
``input_dim = 25`` and ``global_cond_dim = 4096`` (paper Table V), treats its input as a
sequence ``(B, 25 channels, horizon)``. A hand pose is a single vector (horizon 1), and at
horizon 1 that network is broken (its transposed-conv up-sampling turns length 1 into 2,
so the skip concatenation fails) or, with resampling removed, every ``Conv1d`` of kernel
``k`` only ever uses its centre tap (the others see zero padding). This module is exactly
that horizon-1 network with the dead parts removed:

- ``Conv1dBlock`` (conv → GroupNorm → Mish) becomes Linear → GroupNorm → Mish;
- ``ConditionalResidualBlock1D`` keeps its FiLM (per-channel scale and bias predicted
  from ``[step embedding, condition]``) and its residual projection;
- down/up-sampling (meaningless on one vector) is the identity; the U-Net's levels and
  skip connections are kept over feature widths ``down_dims``.

FiLM is ``Linear(Mish([s, c]))`` as in Diffusion Policy; it is split exactly into
``Linear_c(Mish(c)) + Linear_s(Mish(s))`` so the condition part is computed once per
object (:meth:`PoseUNet.condition`) and reused for every sample and denoising step.

Shapes: ``B`` samples, ``D`` pose dimension (25), ``C`` a block's width.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import asdict, dataclass, fields
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from dexnoma.models.embeddings import ConditionEncoder, TimestepEncoder


@dataclass(frozen=True)
class UnetConfig:
    """Sizes of :class:`PoseUNet`.

    ``down_dims``: widths of the U-Net levels; ``step_embed_dim``: diffusion-step embedding
    width (Diffusion Policy ``diffusion_step_embed_dim``); ``cond_hidden``/``cond_embed_dim``:
    the condition encoder (``()``/``None``: the normalised BPS itself, as Diffusion Policy
    feeds its global condition); ``n_groups``: GroupNorm groups.
    """

    input_dim: int = 25
    cond_dim: int = 4096
    down_dims: tuple[int, ...] = (256, 512, 1024)
    step_embed_dim: int = 256
    cond_hidden: tuple[int, ...] = ()
    cond_embed_dim: int | None = None
    n_groups: int = 8

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> UnetConfig:
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown model config keys {sorted(unknown)}")
        kw = dict(d)
        for key in ("down_dims", "cond_hidden"):
            if key in kw:
                kw[key] = tuple(int(v) for v in kw[key])
        return cls(**kw)


def _norm(width: int, n_groups: int) -> nn.GroupNorm:
    groups = n_groups if width % n_groups == 0 else 1
    return nn.GroupNorm(groups, width)


class FiLMResidualBlock(nn.Module):
    """``ConditionalResidualBlock1D`` at horizon 1.

    ``forward(x (B, C_in), film (B|1, 2 C_out)) -> (B, C_out)`` with
    ``film = cond_film(c) + step_film(s)`` (first half scale, second half bias).
    """

    def __init__(self, in_dim: int, out_dim: int, cond_dim: int, step_dim: int, n_groups: int):
        super().__init__()
        self.out_dim = out_dim
        self.fc1 = nn.Linear(in_dim, out_dim)
        self.norm1 = _norm(out_dim, n_groups)
        self.fc2 = nn.Linear(out_dim, out_dim)
        self.norm2 = _norm(out_dim, n_groups)
        self.cond_proj = nn.Linear(cond_dim, 2 * out_dim)
        self.step_proj = nn.Linear(step_dim, 2 * out_dim, bias=False)
        self.residual = nn.Linear(in_dim, out_dim) if in_dim != out_dim else nn.Identity()

    def cond_film(self, cond: Tensor) -> Tensor:
        """``(B, G) -> (B, 2 C_out)``: the condition's share of the FiLM parameters."""
        return self.cond_proj(F.mish(cond))

    def step_film(self, step: Tensor) -> Tensor:
        """``(B, E) -> (B, 2 C_out)``: the diffusion step's share."""
        return self.step_proj(F.mish(step))

    def forward(self, x: Tensor, film: Tensor) -> Tensor:
        h = F.mish(self.norm1(self.fc1(x)))
        scale, bias = film.chunk(2, dim=-1)
        h = scale * h + bias
        h = F.mish(self.norm2(self.fc2(h)))
        return h + self.residual(x)


class PoseUNet(nn.Module):
    """Noise predictor ``eps(x_t, t, bps)`` for one pose vector per sample.

    ``forward(sample (B, D), timestep (B,) or scalar, cond (B, cond_dim)) -> (B, D)``.
    For sampling, :meth:`condition` (once per object), :meth:`step` (once per denoising
    step) and :meth:`denoise` avoid recomputing the condition's projections.
    """

    def __init__(self, config: UnetConfig):
        super().__init__()
        self.config = config
        c = config
        self.cond_encoder = ConditionEncoder(c.cond_dim, c.cond_hidden, c.cond_embed_dim)
        self.step_encoder = TimestepEncoder(c.step_embed_dim)
        g, e, ng = self.cond_encoder.out_dim, c.step_embed_dim, c.n_groups
        dims = [c.input_dim, *c.down_dims]
        in_out = list(zip(dims[:-1], dims[1:], strict=True))
        self.down = nn.ModuleList(
            nn.ModuleList([FiLMResidualBlock(a, b, g, e, ng), FiLMResidualBlock(b, b, g, e, ng)])
            for a, b in in_out
        )
        mid = c.down_dims[-1]
        self.mid = nn.ModuleList(
            [FiLMResidualBlock(mid, mid, g, e, ng), FiLMResidualBlock(mid, mid, g, e, ng)]
        )
        self.up = nn.ModuleList(
            nn.ModuleList(
                [FiLMResidualBlock(2 * b, a, g, e, ng), FiLMResidualBlock(a, a, g, e, ng)]
            )
            for a, b in reversed(in_out[1:])
        )
        start = c.down_dims[0]
        self.final_fc = nn.Linear(start, start)
        self.final_norm = _norm(start, ng)
        self.out = nn.Linear(start, c.input_dim)

    def _blocks(self) -> Iterator[FiLMResidualBlock]:
        for level in self.down:
            yield from level
        yield from self.mid
        for level in self.up:
            yield from level

    def condition(self, cond: Tensor) -> list[Tensor]:
        """Per-block condition FiLM terms ``[(B_c, 2 C_l)]`` from ``cond (B_c, cond_dim)``."""
        g = self.cond_encoder(cond)
        return [blk.cond_film(g) for blk in self._blocks()]

    def step(self, timestep: Tensor | int) -> list[Tensor]:
        """Per-block step FiLM terms ``[(B_s, 2 C_l)]``; a scalar timestep gives ``B_s = 1``."""
        t = torch.as_tensor(timestep, device=self.out.weight.device)
        if t.ndim == 0:
            t = t[None]
        s = self.step_encoder(t)
        return [blk.step_film(s) for blk in self._blocks()]

    def denoise(self, sample: Tensor, cond_films: list[Tensor], step_films: list[Tensor]) -> Tensor:
        """``(B, D) -> (B, D)``; FiLM terms broadcast over the batch (leading size 1 or B)."""
        films = iter([c + s for c, s in zip(cond_films, step_films, strict=True)])
        x = sample
        skips = []
        for blk1, blk2 in self.down:
            x = blk2(blk1(x, next(films)), next(films))
            skips.append(x)
        for blk in self.mid:
            x = blk(x, next(films))
        for blk1, blk2 in self.up:
            x = torch.cat([x, skips.pop()], dim=-1)
            x = blk2(blk1(x, next(films)), next(films))
        x = F.mish(self.final_norm(self.final_fc(x)))
        return self.out(x)

    def forward(self, sample: Tensor, timestep: Tensor | int, cond: Tensor) -> Tensor:
        return self.denoise(sample, self.condition(cond), self.step(timestep))


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
