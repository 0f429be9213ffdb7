"""Input checks shared by the metric modules: arrays and hand poses, with one-line
``ConfigError`` messages that name the fix."""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from dexnoma.errors import ConfigError


def float_array(x, name: str, tail: tuple[int, ...], min_rows: int = 0) -> np.ndarray:
    """``x`` as a finite float64 array of shape ``(N, *tail)``, ``N >= min_rows``."""
    if isinstance(x, Tensor):
        x = x.detach().cpu().numpy()
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a numeric array of shape (N, {tail})") from None
    if a.ndim != 1 + len(tail) or a.shape[1:] != tail:
        want = ", ".join(["N", *(str(t) for t in tail)])
        raise ConfigError(f"{name} must have shape ({want}); got {a.shape}")
    if len(a) < min_rows:
        raise ConfigError(f"{name} needs at least {min_rows} rows; got {len(a)}")
    if not np.isfinite(a).all():
        raise ConfigError(f"{name} has NaN or infinite values; pass finite numbers")
    return a


def positive(value: float, name: str, allow_zero: bool = False) -> float:
    """A finite positive (or non-negative) float, else a ``ConfigError``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a number; got {value!r}") from None
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{name} must be finite and {bound}; got {value!r}")
    return v


def integer(value, name: str, low: int) -> int:
    """An integer ``>= low`` (bools refused), else a ``ConfigError``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ConfigError(f"{name} must be an integer >= {low}; got {value!r}")
    return int(value)


def pose_batch(hand, pose) -> Tensor:
    """``pose (B, D)`` or ``(D,)`` (tensor or array) → ``(B, D)`` in the hand's dtype/device."""
    p = torch.as_tensor(pose, dtype=hand.dtype, device=hand.device)
    if p.ndim == 1:
        p = p[None]
    if p.ndim != 2 or p.shape[-1] != hand.pose_dim or p.shape[0] == 0:
        raise ConfigError(
            f"poses must have shape (B, {hand.pose_dim}) [t, rot6d, q] for {hand.name}; "
            f"got {tuple(p.shape)}"
        )
    if not torch.isfinite(p).all():
        raise ConfigError("poses have NaN or infinite values; pass finite poses")
    return p
