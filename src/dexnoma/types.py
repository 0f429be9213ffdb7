"""Pose containers and the shape glossary.

Hand pose vector (written once, here)
-------------------------------------
A hand pose is ``[t (3), rot6d (6), q (J)]`` (Allegro and LEAP: J = 16, so 25 values):

- ``t`` and ``rot6d`` give ``T_frame_root``: the pose of the hand's *root body* frame (for
  Allegro the Menagerie ``palm`` body) in the pose's frame (the object frame unless stated);
  ``p_frame = R @ p_root + t``.
- ``rot6d`` is the first two columns of ``R`` stacked ``[c0, c1]``; decode with
  :func:`dexnoma.geometry.rotations.rot6d_to_matrix` (Gram–Schmidt).
- ``q`` are the hand's joint angles (rad) in the MuJoCo model's joint order.

Shape glossary: ``B`` poses in a batch, ``L`` links (bodies) of the hand, ``P`` points,
``J`` hand joints, ``D = 9 + J`` pose dimension.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from dexnoma.geometry.rotations import matrix_to_rot6d, rot6d_to_matrix

TRANSLATION_SLICE = slice(0, 3)
ROT6D_SLICE = slice(3, 9)
JOINTS_START = 9


@dataclass(frozen=True)
class HandPose:
    """A batch of hand poses. ``t (B, 3)``, ``rot6d (B, 6)``, ``q (B, J)``."""

    t: Tensor
    rot6d: Tensor
    q: Tensor

    @classmethod
    def from_vector(cls, pose: Tensor) -> HandPose:
        """Split a ``(B, 9 + J)`` pose vector (a single ``(9 + J,)`` vector is batched)."""
        if pose.ndim == 1:
            pose = pose[None]
        if pose.shape[-1] <= JOINTS_START:
            raise ValueError(f"pose vectors need 9 + J values, got {pose.shape[-1]}")
        return cls(pose[:, TRANSLATION_SLICE], pose[:, ROT6D_SLICE], pose[:, JOINTS_START:])

    @classmethod
    def from_matrix(cls, t: Tensor, rotation: Tensor, q: Tensor) -> HandPose:
        """From ``t (B, 3)``, ``rotation (B, 3, 3)`` and ``q (B, J)``."""
        return cls(t, matrix_to_rot6d(rotation), q)

    def to_vector(self) -> Tensor:
        """``(B, 9 + J)``."""
        return torch.cat([self.t, self.rot6d, self.q], dim=-1)

    @property
    def rotation(self) -> Tensor:
        """``(B, 3, 3)`` orthonormal ``R_frame_root``."""
        return rot6d_to_matrix(self.rot6d)

    @property
    def batch_size(self) -> int:
        return int(self.t.shape[0])


@dataclass(frozen=True)
class PushDirection:
    """A unit push direction ``u_dir`` in the table plane (z = 0), made once from what a
    user or a file gives: ``(x, y)``, ``(x, y, 0)``, an array, the string ``"x,y"`` or
    ``"x,y,0"``, or a ``PushDirection``. A z component other than 0, a zero, non-finite or
    non-numeric vector is a ``ConfigError``. The frame is the caller's: the object frame
    for synthesis, sampling and validation, the world (table) frame for push and eval.
    """

    x: float
    y: float

    @classmethod
    def of(cls, value) -> PushDirection:
        from dexnoma.errors import ConfigError

        if isinstance(value, PushDirection):
            return value
        if isinstance(value, str):
            try:
                value = [float(v) for v in value.split(",")]
            except ValueError:
                raise ConfigError(f"direction {value!r} is not numbers; use X,Y like 1,0") from None
        try:
            vals = [float(v) for v in np.asarray(value, dtype=np.float64).reshape(-1)]
        except (TypeError, ValueError):
            raise ConfigError(f"direction {value!r} is not numbers; use X,Y like 1,0") from None
        if len(vals) not in (2, 3):
            raise ConfigError(f"direction needs 2 values X,Y (got {len(vals)}); e.g. 1,0")
        if len(vals) == 3 and abs(vals[2]) > 1e-9:
            raise ConfigError(
                f"direction must lie in the table plane (z = 0), got z = {vals[2]}; give X,Y only"
            )
        x, y = vals[0], vals[1]
        norm = math.hypot(x, y)
        if not (math.isfinite(norm) and norm > 1e-9):
            raise ConfigError("direction must be a non-zero finite vector X,Y; e.g. 1,0")
        return cls(x / norm, y / norm)

    @property
    def vector(self) -> np.ndarray:
        """``(3,)`` float64 ``[x, y, 0]``."""
        return np.array([self.x, self.y, 0.0])

    @property
    def angle(self) -> float:
        """``atan2(y, x)`` (rad): the rotation about z that takes +x to this direction."""
        return math.atan2(self.y, self.x)

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.x, self.y, 0.0)


def push_direction(values) -> tuple[float, float, float]:
    """``PushDirection.of(values)`` as a tuple ``(x, y, 0)``."""
    return PushDirection.of(values).as_tuple()


def pose_matrix(pose) -> np.ndarray:
    """``(4, 4)`` ``T_frame_root`` of one pose ``(9 + J,)`` ``[t, rot6d, q]`` in numpy
    (the same Gram–Schmidt decoding as ``rot6d_to_matrix``)."""
    pose = np.asarray(pose, dtype=np.float64)
    a0, a1 = pose[3:6], pose[6:9]
    c0 = a0 / max(np.linalg.norm(a0), 1e-12)
    a1 = a1 - (c0 @ a1) * c0
    c1 = a1 / max(np.linalg.norm(a1), 1e-12)
    T = np.eye(4)
    T[:3, :3] = np.stack([c0, c1, np.cross(c0, c1)], axis=1)
    T[:3, 3] = pose[:3]
    return T
