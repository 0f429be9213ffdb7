"""Basis point set (BPS) encoding of object point clouds (Prokudin et al., ICCV 2019).

The basis is ``BPS_NUM_POINTS = 4096`` points drawn uniformly in volume from a ball of
radius ``BPS_RADIUS = 0.25`` m centred at ``BPS_CENTER = (0, 0, 0.1)`` m in the object (or
direction-canonical) frame — objects rest on the table at z >= 0 and are 3-30 cm, so the
ball contains them with room to spare. The feature of a cloud is, for each basis point,
the Euclidean distance to its nearest cloud point: a fixed-length ``(4096,)`` float32
vector, the model's global condition (paper Table V).

The basis is generated once by :func:`generate_basis` with ``BPS_SEED`` and shipped as
``dexnoma/resources/bps_basis_4096.npy`` (float32, 4096 x 3), so encodings never depend on
global random state or on the numpy version. Generation: a ``numpy.random.Generator
(PCG64(seed))`` draws uniform doubles ``u (n, 5)``; directions are standard normals from
Box-Muller on ``u[:, 0:4]``, normalised; radii are ``r * u[:, 4] ** (1/3)`` (uniform in
volume); points ``center + radius * direction``, cast to float32.
"""

from __future__ import annotations

import functools
from importlib import resources

import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import Tensor

from dexnoma.errors import AssetError, MeshError

BPS_NUM_POINTS = 4096
BPS_RADIUS = 0.25  # m
BPS_CENTER = (0.0, 0.0, 0.1)  # m, object frame
BPS_SEED = 20190401
BASIS_FILE = "bps_basis_4096.npy"


def generate_basis(
    n: int = BPS_NUM_POINTS,
    radius: float = BPS_RADIUS,
    center: tuple[float, float, float] = BPS_CENTER,
    seed: int = BPS_SEED,
) -> np.ndarray:
    """``(n, 3)`` float32 points uniform in the ball (see the module docstring)."""
    u = np.random.Generator(np.random.PCG64(seed)).random((n, 5))
    r1, r2 = np.sqrt(-2.0 * np.log1p(-u[:, 0:2])), 2.0 * np.pi * u[:, 2:4]
    gauss = np.concatenate([r1 * np.cos(r2), r1 * np.sin(r2)], axis=1)[:, :3]
    direction = gauss / np.linalg.norm(gauss, axis=1, keepdims=True)
    rad = radius * np.cbrt(u[:, 4])
    return (np.asarray(center, dtype=np.float64) + direction * rad[:, None]).astype(np.float32)


@functools.lru_cache(maxsize=1)
def _basis() -> np.ndarray:
    try:
        ref = resources.files("dexnoma").joinpath("resources", BASIS_FILE)
        with ref.open("rb") as f:
            basis = np.load(f, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise AssetError(f"BPS basis {BASIS_FILE} unreadable; reinstall dexnoma") from exc
    if basis.shape != (BPS_NUM_POINTS, 3) or basis.dtype != np.float32:
        raise AssetError(f"BPS basis has shape {basis.shape} {basis.dtype}; reinstall dexnoma")
    basis.setflags(write=False)
    return basis


def load_basis() -> np.ndarray:
    """The shipped basis ``(4096, 3)`` float32 (read-only)."""
    return _basis()


def _check_cloud(points) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise MeshError(f"BPS needs a non-empty (N, 3) point cloud; got shape {pts.shape}")
    if not np.isfinite(pts).all():
        raise MeshError("BPS point cloud contains NaN or infinite values; remove those points")
    return pts


def bps_encode(points, basis: np.ndarray | None = None, workers: int = 1) -> np.ndarray:
    """BPS feature ``(B,)`` float32 of a cloud ``(N, 3)`` (m): distance from each basis
    point ``(B, 3)`` (default: the shipped 4096) to its nearest cloud point.

    ``workers`` is passed to ``cKDTree.query`` (1 = one core, -1 = all)."""
    pts = _check_cloud(points)
    b = load_basis() if basis is None else np.asarray(basis)
    dist, _ = cKDTree(pts).query(b.astype(np.float64), k=1, workers=workers)
    return dist.astype(np.float32)


def bps_encode_batch(clouds, basis: np.ndarray | None = None, workers: int = 1) -> np.ndarray:
    """BPS features ``(M, B)`` float32 of a sequence of ``M`` clouds, each ``(N_i, 3)``."""
    return np.stack([bps_encode(c, basis, workers) for c in clouds])


def bps_encode_torch(points: Tensor, basis: Tensor | None = None, chunk: int = 1024) -> Tensor:
    """Batched, differentiable BPS ``(..., B)`` of clouds ``(..., N, 3)`` on any device, by
    brute force (``torch.cdist`` over ``chunk`` basis points at a time); same values as
    :func:`bps_encode` up to floating point, in the dtype of ``points``."""
    if points.ndim < 2 or points.shape[-1] != 3 or points.shape[-2] == 0:
        raise MeshError(f"BPS needs (..., N, 3) point clouds; got shape {tuple(points.shape)}")
    if basis is None:
        basis = torch.from_numpy(load_basis().copy())
    basis = basis.to(device=points.device, dtype=points.dtype)
    flat = points.reshape(-1, *points.shape[-2:])
    out = [
        torch.cdist(basis[None, s : s + chunk].expand(len(flat), -1, -1), flat).amin(dim=-1)
        for s in range(0, len(basis), chunk)
    ]
    return torch.cat(out, dim=-1).reshape(*points.shape[:-2], len(basis))
