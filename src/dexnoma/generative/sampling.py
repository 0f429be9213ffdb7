"""Sampling hand poses from a trained model, and the direction-canonical frame maps.

``sample(model, bps, n, steps, scheduler, seed)`` returns poses in the
direction-canonical frame (the frame of ``bps``): rot6d re-orthonormalised and every
dimension (joints included) clipped to the normaliser's training range.
:func:`sample_for_cloud` does the whole object-frame job: rotate the cloud so the push
direction is +x, encode the BPS there, sample, rotate the poses back.

Shapes: ``(n, 25)`` poses, ``(4096,)`` or ``(M, 4096)`` BPS, ``(P, 3)`` clouds.
"""

from __future__ import annotations

import math
import os

import numpy as np
import torch

from dexnoma.errors import ConfigError
from dexnoma.generative.diffusion import DiffusionModel
from dexnoma.geometry.rotations import normalize_rot6d
from dexnoma.types import PushDirection

ModelRef = DiffusionModel | str | os.PathLike | None


def direction_angle(direction) -> float:
    """``atan2(y, x)`` of a push direction (``dexnoma.types.PushDirection``)."""
    return PushDirection.of(direction).angle


def rot_z(angle: float) -> np.ndarray:
    """``(3, 3)`` rotation about z by ``angle`` (rad)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def cloud_to_canonical(points: np.ndarray, angle: float) -> np.ndarray:
    """Object-frame points ``(P, 3)`` → direction-canonical frame (rotate by -angle)."""
    return np.asarray(points, np.float64) @ rot_z(-angle).T


def poses_to_object_frame(poses: np.ndarray, angle: float) -> np.ndarray:
    """Canonical-frame poses ``(n, D)`` → object frame: ``t`` and both rot6d columns are
    rotated by ``+angle`` about z; joints unchanged."""
    R = rot_z(angle)
    out = np.array(poses, dtype=np.float64, copy=True)
    out[:, 0:3] = out[:, 0:3] @ R.T
    out[:, 3:6] = out[:, 3:6] @ R.T
    out[:, 6:9] = out[:, 6:9] @ R.T
    return out.astype(np.float32)


def _as_model(model: ModelRef, device: str | torch.device | None) -> DiffusionModel:
    if isinstance(model, DiffusionModel):
        return model if device is None else model.to(device)
    from dexnoma.generative.checkpoint import load_model

    return load_model(model, device=str(device or "cpu"))


def sample(
    model: ModelRef,
    bps,
    n: int = 200,
    steps: int | None = None,
    scheduler: str = "ddim",
    seed: int = 0,
    device: str | torch.device | None = None,
) -> np.ndarray:
    """Sample ``n`` poses for ``bps (4096,)`` → ``(n, 25)`` float32, or for ``(M, 4096)``
    → ``(M, n, 25)``, in the BPS's (direction-canonical) frame.

    ``model``: a loaded :class:`DiffusionModel`, a run folder, a ``model.safetensors`` or
    ``checkpoint.safetensors`` path, or ``None`` (the shipped model). ``steps``: DDIM
    default 10, DDPM default 100 (the training steps). Same seed, same poses.
    """
    if int(n) < 1:
        raise ConfigError(f"n must be >= 1 samples, got {n}")
    dm = _as_model(model, device)
    b = torch.as_tensor(np.asarray(bps, dtype=np.float32))
    single = b.ndim == 1
    b = b[None] if single else b
    k = dm.config.model.cond_dim
    if b.ndim != 2 or b.shape[1] != k or not torch.isfinite(b).all():
        raise ConfigError(f"bps must be finite ({k},) or (M, {k}), got {tuple(b.shape)}")
    gen = torch.Generator(device=dm.device).manual_seed(int(seed))
    x = dm.sample_normalized(b, int(n), scheduler, steps, gen)
    norm = dm.normalizer
    poses = norm.denormalize_pose(x)
    poses = torch.minimum(torch.maximum(poses, norm.pose_lo), norm.pose_hi)
    poses[..., 3:9] = normalize_rot6d(poses[..., 3:9])
    out = poses.float().cpu().numpy()
    return out[0] if single else out


def sample_for_cloud(
    model: ModelRef,
    cloud_obj: np.ndarray,
    direction,
    n: int = 200,
    steps: int | None = None,
    scheduler: str = "ddim",
    seed: int = 0,
    device: str | torch.device | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Object-frame cloud ``(P, 3)`` and push direction → ``(poses_obj (n, 25),
    poses_canonical (n, 25), bps (4096,))``; the BPS is encoded in the canonical frame."""
    from dexnoma.objects.bps import bps_encode

    angle = direction_angle(direction)
    bps = bps_encode(cloud_to_canonical(cloud_obj, angle))
    canon = sample(model, bps, n=n, steps=steps, scheduler=scheduler, seed=seed, device=device)
    return poses_to_object_frame(canon, angle), canon, bps
