"""Diversity of a set of hand poses (survey §2.3).

Input: ``poses (N, 9 + J)`` = ``[t (3), rot6d (6), q (J)]`` in the object frame (Allegro:
J = 16, 25 values; see :mod:`dexnoma.types`). All spreads are population statistics
(divide by N):

- ``translation_std`` (m) = sqrt(1/N Σ |t_i − t̄|²), the RMS distance from the mean
  position (``translation_std_xyz (3,)``: per axis).
- ``rotation_std`` (rad): geodesic spread, sqrt(1/N Σ θ_i²) with θ_i the rotation angle of
  R̄ᵀ R_i, where R̄ is the chordal L2 mean (Σ R_i projected onto SO(3) by SVD).
- ``joint_std`` (rad): mean over joints of the per-joint std (``joint_std_per_joint (J,)``).
- ``cluster_entropy``: k-means on the standardised pose vectors (each of the 9 + J
  dimensions shifted to mean 0 and divided by its std; constant dimensions stay 0), then
  H = −Σ_k (n_k/N) log2(n_k/N) in bits over cluster occupancies; with ``normalize`` divided
  by log2(min(K, N)) to lie in [0, 1]. When the set has at most K distinct vectors, each
  distinct vector is its own cluster (the k-means optimum). Otherwise
  ``scipy.cluster.vq.kmeans2`` (k-means++ seeding, generator from ``seed``) is run
  ``num_restarts`` times and the lowest-inertia labelling is kept.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import torch
from scipy.cluster.vq import kmeans2

from dexnoma.errors import ConfigError
from dexnoma.geometry.rotations import rot6d_to_matrix
from dexnoma.metrics._inputs import integer


@dataclass(frozen=True)
class DiversityConfig:
    """``num_clusters`` K, ``seed`` of the k-means generator, ``num_restarts`` k-means runs,
    ``iterations`` per run, ``normalize`` the entropy by log2(min(K, N))."""

    num_clusters: int = 8
    seed: int = 0
    num_restarts: int = 5
    iterations: int = 50
    normalize: bool = False

    def __post_init__(self) -> None:
        integer(self.num_clusters, "num_clusters", 1)
        integer(self.seed, "seed", 0)
        integer(self.num_restarts, "num_restarts", 1)
        integer(self.iterations, "iterations", 1)


@dataclass(frozen=True)
class Diversity:
    """Spreads of a pose set (module docstring): m, rad, rad, and bits (or [0, 1]);
    ``cluster_sizes`` the occupancy of each cluster (sums to N)."""

    translation_std: float
    translation_std_xyz: np.ndarray
    rotation_std: float
    joint_std: float
    joint_std_per_joint: np.ndarray
    cluster_entropy: float
    cluster_sizes: np.ndarray


def _poses(poses) -> np.ndarray:
    if isinstance(poses, torch.Tensor):
        poses = poses.detach().cpu().numpy()
    x = np.asarray(poses, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] < 10 or len(x) == 0:
        raise ConfigError(f"poses must be (N, 9 + J) [t, rot6d, q] with N >= 1; got {x.shape}")
    if not np.isfinite(x).all():
        raise ConfigError("poses have NaN or infinite values; pass finite poses")
    return x


def rotation_angles(rotations: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Geodesic angles ``(N,)`` (rad, in [0, π]) between ``rotations (N, 3, 3)`` and
    ``reference (3, 3)``: the angle of ``referenceᵀ R_i`` (atan2 form, exact near 0)."""
    rel = np.einsum("ji,njk->nik", reference, rotations)
    skew = rel - np.swapaxes(rel, 1, 2)
    sin2 = np.linalg.norm(skew[:, [2, 0, 1], [1, 2, 0]], axis=1)  # 2 sin θ
    cos2 = np.trace(rel, axis1=1, axis2=2) - 1.0  # 2 cos θ
    return np.arctan2(sin2, cos2)


def chordal_mean(rotations: np.ndarray) -> np.ndarray:
    """The rotation ``(3, 3)`` nearest (Frobenius) to the mean of ``rotations (N, 3, 3)``."""
    u, _, vt = np.linalg.svd(rotations.mean(axis=0))
    fix = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt)) or 1.0])
    return u @ fix @ vt


def entropy_bits(counts) -> float:
    """Shannon entropy (bits) of the occupancy ``counts (K,)``; empty clusters add 0."""
    c = np.asarray(counts, dtype=np.float64)
    p = c[c > 0] / c.sum()
    return float(-(p * np.log2(p)).sum()) if len(p) > 1 else 0.0


def standardize(x: np.ndarray) -> np.ndarray:
    """Columns shifted to mean 0 and scaled to std 1; constant columns become 0."""
    std = x.std(axis=0)
    return np.where(std > 1e-12, (x - x.mean(axis=0)) / np.where(std > 1e-12, std, 1.0), 0.0)


def cluster_labels(features: np.ndarray, config: DiversityConfig = DiversityConfig()):
    """K-means labels ``(N,)`` of ``features (N, F)`` (module docstring for the rule)."""
    uniq, inverse = np.unique(features, axis=0, return_inverse=True)
    if len(uniq) <= config.num_clusters:
        return inverse.reshape(-1)
    rng = np.random.default_rng(config.seed)
    best, best_inertia = None, np.inf
    for _ in range(config.num_restarts):
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="One of the clusters is empty")
            centers, labels = kmeans2(
                features, config.num_clusters, iter=config.iterations, minit="++", seed=rng
            )
        inertia = float(((features - centers[labels]) ** 2).sum())
        if inertia < best_inertia:
            best, best_inertia = labels, inertia
    return best


def cluster_entropy(
    features, config: DiversityConfig = DiversityConfig()
) -> tuple[float, np.ndarray]:
    """``(entropy, cluster_sizes)`` of the k-means clustering of ``features (N, F)`` (used
    as given; :func:`pose_diversity` standardises the poses first)."""
    x = np.asarray(features, dtype=np.float64)
    labels = cluster_labels(x, config)
    sizes = np.bincount(labels, minlength=1)
    h = entropy_bits(sizes)
    if config.normalize:
        top = np.log2(min(config.num_clusters, len(x)))
        h = h / top if top > 0 else 0.0
    return h, sizes


def pose_diversity(poses, config: DiversityConfig = DiversityConfig()) -> Diversity:
    """Diversity of ``poses (N, 9 + J)`` (array or tensor, object frame)."""
    x = _poses(poses)
    t, q = x[:, :3], x[:, 9:]
    rot = rot6d_to_matrix(torch.as_tensor(x[:, 3:9])).numpy()
    theta = rotation_angles(rot, chordal_mean(rot))
    per_joint = q.std(axis=0)
    h, sizes = cluster_entropy(standardize(x), config)
    return Diversity(
        translation_std=float(np.sqrt(((t - t.mean(axis=0)) ** 2).sum(axis=1).mean())),
        translation_std_xyz=t.std(axis=0),
        rotation_std=float(np.sqrt((theta**2).mean())),
        joint_std=float(per_joint.mean()),
        joint_std_per_joint=per_joint,
        cluster_entropy=float(h),
        cluster_sizes=sizes,
    )
