"""Normalisation of poses (per dimension to [-1, 1]) and of the BPS (standardised).

Pose: ``x_n = 2 (x - lo) / (hi - lo) - 1`` per dimension with the training set's minimum
``lo`` and maximum ``hi``; a dimension whose range is below ``MIN_RANGE`` uses that range,
centred (so a constant dimension maps to 0 and back exactly). The diffusion scheduler
clips its x0 estimate to [-1, 1], so de-normalised samples stay inside ``[lo, hi]``.

BPS: ``b_n = (b - mean) / std`` per basis point with the training set's mean and standard
deviation (std floored at ``MIN_BPS_STD`` metres, so nearly constant basis points are not
blown up). Both sets of statistics are tensors stored inside the checkpoint.

Shapes: ``(..., 25)`` poses, ``(..., 4096)`` BPS.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

MIN_RANGE = 1e-4
MIN_BPS_STD = 1e-3


@dataclass(frozen=True)
class Normalizer:
    """``pose_lo/pose_hi (D,)``, ``bps_mean/bps_std (K,)``, float32 tensors."""

    pose_lo: Tensor
    pose_hi: Tensor
    bps_mean: Tensor
    bps_std: Tensor

    @classmethod
    def fit(cls, poses: Tensor, bps_sum: Tensor, bps_sq_sum: Tensor, count: int) -> Normalizer:
        """From all training poses ``(N, D)`` and the BPS first and second moments
        (sums over the ``count`` training poses of ``bps`` and ``bps**2``, float64)."""
        if count < 1 or poses.shape[0] < 1:
            raise ValueError("cannot fit a normaliser on an empty dataset")
        return cls.from_stats(
            poses.amin(0), poses.amax(0), bps_sum / count, bps_sq_sum / count, count
        )

    @classmethod
    def from_stats(
        cls, lo: Tensor, hi: Tensor, mean: Tensor, sq_mean: Tensor, count: int
    ) -> Normalizer:
        lo, hi = lo.double(), hi.double()
        centre = 0.5 * (lo + hi)
        half = torch.clamp(0.5 * (hi - lo), min=0.5 * MIN_RANGE)
        var = torch.clamp(sq_mean.double() - mean.double() ** 2, min=0.0)
        if count > 1:
            var = var * count / (count - 1)
        std = torch.clamp(var.sqrt(), min=MIN_BPS_STD)
        return cls((centre - half).float(), (centre + half).float(), mean.float(), std.float())

    def to(self, device: torch.device | str) -> Normalizer:
        return Normalizer(*(t.to(device) for t in self.tensors().values()))

    def tensors(self) -> dict[str, Tensor]:
        return {
            "pose_lo": self.pose_lo,
            "pose_hi": self.pose_hi,
            "bps_mean": self.bps_mean,
            "bps_std": self.bps_std,
        }

    @classmethod
    def from_tensors(cls, d: dict[str, Tensor]) -> Normalizer:
        return cls(d["pose_lo"], d["pose_hi"], d["bps_mean"], d["bps_std"])

    def normalize_pose(self, pose: Tensor) -> Tensor:
        return 2.0 * (pose - self.pose_lo) / (self.pose_hi - self.pose_lo) - 1.0

    def denormalize_pose(self, x: Tensor) -> Tensor:
        return self.pose_lo + 0.5 * (x + 1.0) * (self.pose_hi - self.pose_lo)

    def normalize_bps(self, bps: Tensor) -> Tensor:
        return (bps - self.bps_mean) / self.bps_std
