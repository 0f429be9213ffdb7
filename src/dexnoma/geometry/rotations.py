"""Rotation representations, batched over leading dimensions, differentiable.

Conventions (also in ``dexnoma.types``):

- rotation matrices act on column vectors: ``p_a = R_a_b @ p_b``;
- quaternions are ``wxyz`` (as MuJoCo), unit norm;
- rot6d is the first two *columns* of R stacked as ``[c0 (3), c1 (3)]`` (Zhou et al. 2019);
  decoding orthonormalises them with Gram–Schmidt and takes ``c2 = c0 × c1``.

Shapes: ``(..., 3, 3)`` matrices, ``(..., 6)`` rot6d, ``(..., 4)`` quaternions,
``(..., 3)`` axis-angle vectors.
"""

from __future__ import annotations

import torch
from torch import Tensor

_EPS = 1e-12


def rot6d_to_matrix(rot6d: Tensor) -> Tensor:
    """``(..., 6)`` rot6d → ``(..., 3, 3)`` rotation matrix (Gram–Schmidt on the columns)."""
    a0, a1 = rot6d[..., 0:3], rot6d[..., 3:6]
    c0 = a0 / a0.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    a1 = a1 - (c0 * a1).sum(-1, keepdim=True) * c0
    c1 = a1 / a1.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    c2 = torch.cross(c0, c1, dim=-1)
    return torch.stack([c0, c1, c2], dim=-1)


def matrix_to_rot6d(matrix: Tensor) -> Tensor:
    """``(..., 3, 3)`` → ``(..., 6)``: the first two columns stacked ``[c0, c1]``."""
    return torch.cat([matrix[..., :, 0], matrix[..., :, 1]], dim=-1)


def normalize_rot6d(rot6d: Tensor) -> Tensor:
    """Re-orthonormalise a (possibly noisy) rot6d so that it encodes a rotation exactly."""
    return matrix_to_rot6d(rot6d_to_matrix(rot6d))


def quat_to_matrix(quat_wxyz: Tensor) -> Tensor:
    """``(..., 4)`` wxyz quaternion (normalised here) → ``(..., 3, 3)``."""
    q = quat_wxyz / quat_wxyz.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    w, x, y, z = q.unbind(-1)
    row0 = torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1)
    row1 = torch.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1)
    row2 = torch.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)
    return torch.stack([row0, row1, row2], dim=-2)


def matrix_to_quat(matrix: Tensor) -> Tensor:
    """``(..., 3, 3)`` → ``(..., 4)`` wxyz quaternion with ``w ≥ 0`` (Shepperd's method)."""
    m = matrix
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    candidates = torch.stack(
        [
            torch.stack(
                [
                    1 + m00 + m11 + m22,
                    m[..., 2, 1] - m[..., 1, 2],
                    m[..., 0, 2] - m[..., 2, 0],
                    m[..., 1, 0] - m[..., 0, 1],
                ],
                -1,
            ),
            torch.stack(
                [
                    m[..., 2, 1] - m[..., 1, 2],
                    1 + m00 - m11 - m22,
                    m[..., 0, 1] + m[..., 1, 0],
                    m[..., 0, 2] + m[..., 2, 0],
                ],
                -1,
            ),
            torch.stack(
                [
                    m[..., 0, 2] - m[..., 2, 0],
                    m[..., 0, 1] + m[..., 1, 0],
                    1 - m00 + m11 - m22,
                    m[..., 1, 2] + m[..., 2, 1],
                ],
                -1,
            ),
            torch.stack(
                [
                    m[..., 1, 0] - m[..., 0, 1],
                    m[..., 0, 2] + m[..., 2, 0],
                    m[..., 1, 2] + m[..., 2, 1],
                    1 - m00 - m11 + m22,
                ],
                -1,
            ),
        ],
        dim=-2,
    )  # (..., 4, 4): row k is 4·q·q_k, best conditioned where q_k² is largest
    diag = torch.stack(
        [1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1
    )
    best = diag.argmax(dim=-1, keepdim=True)
    q = torch.gather(candidates, -2, best[..., None].expand(*best.shape, 4)).squeeze(-2)
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(_EPS)
    return torch.where(q[..., :1] < 0, -q, q)


def axis_angle_to_matrix(axis: Tensor, angle: Tensor) -> Tensor:
    """Rodrigues: unit ``axis (..., 3)`` and ``angle (...)`` → ``(..., 3, 3)``."""
    x, y, z = axis.unbind(-1)
    zero = torch.zeros_like(x)
    k = torch.stack(
        [
            torch.stack([zero, -z, y], -1),
            torch.stack([z, zero, -x], -1),
            torch.stack([-y, x, zero], -1),
        ],
        dim=-2,
    )
    s = torch.sin(angle)[..., None, None]
    c = torch.cos(angle)[..., None, None]
    eye = torch.eye(3, dtype=axis.dtype, device=axis.device).expand(k.shape)
    return eye + s * k + (1 - c) * (k @ k)


def rotvec_to_matrix(rotvec: Tensor) -> Tensor:
    """``(..., 3)`` rotation vector (axis × angle) → ``(..., 3, 3)``; smooth at zero."""
    angle = rotvec.norm(dim=-1)
    axis = rotvec / angle[..., None].clamp_min(_EPS)
    return axis_angle_to_matrix(axis, angle)


def random_rotation_matrices(
    n: int,
    generator: torch.Generator | None = None,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str | None = None,
) -> Tensor:
    """``(n, 3, 3)`` rotations uniform on SO(3) (normalised Gaussian quaternions)."""
    q = torch.randn(n, 4, generator=generator, dtype=torch.float64)
    return quat_to_matrix(q).to(dtype=dtype, device=device)
