"""Helpers shared by the generative tests: a tiny config and a tiny synthetic task."""

from __future__ import annotations

import torch

from dexnoma.generative.config import RunConfig, SchedulerConfig, TrainConfig
from dexnoma.models.unet import UnetConfig

TINY_MODEL = UnetConfig(down_dims=(64, 128), step_embed_dim=16, cond_embed_dim=16)


def tiny_config(**train) -> RunConfig:
    base = dict(
        epochs=4,
        batch_size=16,
        lr=1e-3,
        warmup_steps=5,
        checkpoint_every=2,
        log_every=5,
        val_batch_size=64,
    )
    base.update(train)
    return RunConfig("tiny", TINY_MODEL, SchedulerConfig(), TrainConfig(**base))


def synthetic(n: int = 96, seed: int = 0):
    """Two objects; each pose is a deterministic function of a scalar s in [0, 1]:
    ``pose = a_k + s b_k``, joints-like values in a realistic range."""
    g = torch.Generator().manual_seed(seed)
    bps = 0.05 + 0.2 * torch.rand(2, 4096, generator=g)
    obj = torch.arange(n) % 2
    s = torch.rand(n, generator=g)
    a = 0.3 * torch.randn(2, 25, generator=g)
    b = 0.3 * torch.randn(2, 25, generator=g)
    poses = a[obj] + s[:, None] * b[obj]
    return poses, bps, obj
