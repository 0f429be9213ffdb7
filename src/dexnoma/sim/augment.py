"""Halton-sequence perturbations of successful poses (paper appendix: ×10, ≤ 2.5°,
≤ 5 mm, ≤ 0.05 rad).

A pose ``[t, rot6d, q]`` gets ``n`` perturbations from one scrambled Halton sequence in
``3 + 3 + J`` dimensions (``scipy.stats.qmc.Halton``, seeded per pose):

- rotation: angle ``u0 · max_rotation`` about the axis ``(u1, u2)`` (uniform on the
  sphere), applied in the palm frame (``R' = R · R_delta``);
- translation: length ``cbrt(u3) · max_translation`` (uniform in the ball) along
  ``(u4, u5)``;
- joints: ``q_j + (2 u_j − 1) · max_joint``, then clipped to the joint limits.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.stats import qmc

from dexnoma.errors import ConfigError


@dataclass(frozen=True)
class AugmentConfig:
    """``num_per_pose`` perturbations per success within the bounds (rad, m)."""

    num_per_pose: int = 10
    max_rotation: float = math.radians(2.5)
    max_translation: float = 0.005
    max_joint: float = 0.05
    seed: int = 0

    def validate(self) -> None:
        if self.num_per_pose < 1:
            raise ConfigError(f"num_per_pose must be >= 1, got {self.num_per_pose}")
        if min(self.max_rotation, self.max_translation, self.max_joint) < 0:
            raise ConfigError("perturbation bounds must be >= 0")

    def to_dict(self) -> dict:
        return asdict(self)


def _unit(u_z: np.ndarray, u_phi: np.ndarray) -> np.ndarray:
    z = 2.0 * u_z - 1.0
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = 2.0 * np.pi * u_phi
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


def _rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues, ``(n, 3)`` unit axes and ``(n,)`` angles → ``(n, 3, 3)``."""
    x, y, z = axis[:, 0], axis[:, 1], axis[:, 2]
    k = np.zeros((len(angle), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -z, y, -x
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = z, -y, x
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def _decode_rotation(rot6d: np.ndarray) -> np.ndarray:
    c0 = rot6d[:3] / np.linalg.norm(rot6d[:3])
    a1 = rot6d[3:6] - (c0 @ rot6d[3:6]) * c0
    c1 = a1 / np.linalg.norm(a1)
    return np.stack([c0, c1, np.cross(c0, c1)], axis=1)


def perturb_pose(
    pose: np.ndarray,
    joint_lower: np.ndarray,
    joint_upper: np.ndarray,
    config: AugmentConfig | None = None,
    stream: int = 0,
) -> np.ndarray:
    """``(n, D)`` perturbations of ``pose (D,)``; deterministic in ``(config.seed, stream)``."""
    config = AugmentConfig() if config is None else config
    config.validate()
    pose = np.asarray(pose, dtype=np.float64)
    num_joints = pose.shape[0] - 9
    rng = np.random.default_rng([config.seed, stream])
    u = qmc.Halton(d=6 + num_joints, scramble=True, seed=rng).random(config.num_per_pose)
    rot = _rotation(_unit(u[:, 1], u[:, 2]), u[:, 0] * config.max_rotation)
    R = _decode_rotation(pose[3:9]) @ rot  # (n, 3, 3)
    shift = _unit(u[:, 4], u[:, 5]) * (np.cbrt(u[:, 3]) * config.max_translation)[:, None]
    q = pose[9:] + (2.0 * u[:, 6:] - 1.0) * config.max_joint
    q = np.clip(q, joint_lower, joint_upper)
    out = np.empty((config.num_per_pose, pose.shape[0]))
    out[:, :3] = pose[:3] + shift
    out[:, 3:6] = R[:, :, 0]
    out[:, 6:9] = R[:, :, 1]
    out[:, 9:] = q
    return out
