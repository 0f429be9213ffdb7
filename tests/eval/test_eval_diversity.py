"""Pose-set diversity: spreads of constructed sets and cluster entropy of known modes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from dexnoma.errors import ConfigError
from dexnoma.geometry.rotations import matrix_to_rot6d
from dexnoma.metrics.diversity import (
    DiversityConfig,
    entropy_bits,
    pose_diversity,
    rotation_angles,
)


def make_poses(t, rot, q) -> np.ndarray:
    """``(N, 9 + J)`` from translations ``(N, 3)``, matrices ``(N, 3, 3)``, joints ``(N, J)``."""
    r6 = matrix_to_rot6d(torch.as_tensor(np.asarray(rot, dtype=np.float64))).numpy()
    return np.concatenate([t, r6, q], axis=1)


def clustered(k: int, sizes, seed: int = 0) -> np.ndarray:
    """``k`` well-separated modes (20 cm, random rotations and joints apart), each a tight
    blob (1 mm, 0.5°, 0.01 rad) of ``sizes[i]`` poses."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(k):
        n = sizes[i]
        t = np.array([0.2 * i, 0.0, 0.1]) + 1e-3 * rng.normal(size=(n, 3))
        base = Rotation.random(random_state=seed + i)
        jitter = Rotation.from_rotvec(np.deg2rad(0.5) * rng.normal(size=(n, 3)))
        q = rng.uniform(-0.3, 1.5, 16) + 0.01 * rng.normal(size=(n, 16))
        out.append(make_poses(t, (base * jitter).as_matrix(), q))
    return np.concatenate(out)


def test_identical_poses_have_no_spread():
    one = clustered(1, [1])[0]
    d = pose_diversity(np.tile(one, (20, 1)))
    # zero up to the rounding of the mean (~1e-16)
    assert d.translation_std < 1e-12 and d.joint_std < 1e-12 and d.rotation_std < 1e-12
    assert d.cluster_entropy == 0.0 and d.cluster_sizes.tolist() == [20]
    np.testing.assert_allclose(d.joint_std_per_joint, np.zeros(16), atol=1e-12)


@pytest.mark.parametrize("k", [2, 3, 5])
def test_equal_well_separated_clusters_give_log2_k_bits(k):
    poses = clustered(k, [12] * k, seed=k)
    d = pose_diversity(poses, DiversityConfig(num_clusters=k, seed=0))
    assert d.cluster_entropy == pytest.approx(np.log2(k), abs=1e-12)
    assert sorted(d.cluster_sizes.tolist()) == [12] * k
    normalized = pose_diversity(poses, DiversityConfig(num_clusters=k, normalize=True))
    assert normalized.cluster_entropy == pytest.approx(1.0, abs=1e-12)


def test_unequal_clusters_and_determinism():
    poses = clustered(2, [30, 10], seed=7)
    cfg = DiversityConfig(num_clusters=2, seed=3)
    d = pose_diversity(poses, cfg)
    h = -(0.75 * np.log2(0.75) + 0.25 * np.log2(0.25))  # 0.811 bits
    assert d.cluster_entropy == pytest.approx(h, abs=1e-12)
    # more clusters than modes: k-means splits blobs, but a seed gives one answer
    many = DiversityConfig(num_clusters=4, seed=3)
    a, b = pose_diversity(poses, many), pose_diversity(poses, many)
    assert a.cluster_entropy == b.cluster_entropy and h < a.cluster_entropy <= 2.0
    assert entropy_bits([5, 0, 5, 0]) == 1.0


def test_known_spreads():
    """t = ±a e_x, R = Rz(±θ) (chordal mean: identity), q_j = ±b: the stds are a, θ, b."""
    a, theta, b = 0.03, 0.4, 0.2
    t = np.array([[a, 0, 0], [-a, 0, 0]] * 3)
    rot = Rotation.from_rotvec(np.array([[0, 0, theta], [0, 0, -theta]] * 3)).as_matrix()
    q = np.array([[b] * 16, [-b] * 16] * 3)
    d = pose_diversity(make_poses(t, rot, q))
    assert d.translation_std == pytest.approx(a, rel=1e-12)
    np.testing.assert_allclose(d.translation_std_xyz, [a, 0, 0], atol=1e-15)
    assert d.rotation_std == pytest.approx(theta, rel=1e-9)
    assert d.joint_std == pytest.approx(b, rel=1e-12)
    # the geodesic spread does not change when the whole set is rotated (frame change)
    g = Rotation.random(random_state=5).as_matrix()
    turned = pose_diversity(make_poses(t @ g.T, g @ rot, q))
    assert turned.rotation_std == pytest.approx(theta, rel=1e-9)
    assert turned.translation_std == pytest.approx(a, rel=1e-12)


def test_rotation_angles_are_exact_near_zero_and_pi():
    angles = np.array([1e-9, 0.3, np.pi - 1e-6])
    rot = Rotation.from_rotvec(angles[:, None] * np.array([0.0, 0.6, 0.8])).as_matrix()
    np.testing.assert_allclose(rotation_angles(rot, np.eye(3)), angles, rtol=1e-6)


def test_bad_input_is_a_config_error():
    with pytest.raises(ConfigError, match=r"\(N, 9 \+ J\)"):
        pose_diversity(np.zeros((4, 9)))
    with pytest.raises(ConfigError, match="NaN"):
        pose_diversity(np.full((4, 25), np.nan))
    with pytest.raises(ConfigError, match="num_clusters"):
        DiversityConfig(num_clusters=0)
