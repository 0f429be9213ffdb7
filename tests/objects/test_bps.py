"""The shipped BPS basis and the encoders, against regeneration and brute force."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from dexnoma.errors import MeshError
from dexnoma.objects.bps import (
    BPS_CENTER,
    BPS_NUM_POINTS,
    BPS_RADIUS,
    bps_encode,
    bps_encode_batch,
    bps_encode_torch,
    generate_basis,
    load_basis,
)
from dexnoma.objects.pointcloud import to_point_cloud


def cloud(n: int = 3000, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform([-0.1, -0.05, 0], [0.1, 0.05, 0.2], (n, 3))


def brute_force(points: np.ndarray) -> np.ndarray:
    basis = torch.from_numpy(load_basis().astype(np.float64))
    d = torch.cdist(basis, torch.from_numpy(points), compute_mode="donot_use_mm_for_euclid_dist")
    return d.min(dim=1).values.numpy().astype(np.float32)


def test_shipped_basis_is_the_documented_regeneration():
    basis = load_basis()
    assert basis.shape == (BPS_NUM_POINTS, 3) and basis.dtype == np.float32
    np.testing.assert_array_equal(basis, generate_basis())
    assert not basis.flags.writeable


def test_basis_uniform_in_the_ball():
    basis = load_basis().astype(np.float64)
    r = np.linalg.norm(basis - np.array(BPS_CENTER), axis=1)
    assert r.max() <= BPS_RADIUS
    # uniform in volume: P(r < R/2) = 1/8, the centre of mass is the centre
    assert abs((r < BPS_RADIUS / 2).mean() - 1 / 8) < 0.02
    np.testing.assert_allclose(basis.mean(axis=0), BPS_CENTER, atol=0.01)
    other = generate_basis(n=100, radius=0.5, center=(1.0, 0, 0), seed=1)
    assert np.linalg.norm(other - [1.0, 0, 0], axis=1).max() <= 0.5


def test_encode_equals_brute_force_exactly():
    for seed in range(3):
        pts = cloud(seed=seed)
        feat = bps_encode(pts)
        assert feat.shape == (BPS_NUM_POINTS,) and feat.dtype == np.float32
        np.testing.assert_array_equal(feat, brute_force(pts))


def test_encode_is_deterministic_and_order_free():
    pts = cloud()
    ref = bps_encode(pts)
    np.random.seed(123)  # global state must not matter  # noqa: NPY002
    perm = np.random.default_rng(1).permutation(len(pts))
    np.testing.assert_array_equal(bps_encode(pts[perm]), ref)
    np.testing.assert_array_equal(bps_encode(pts, workers=-1), ref)
    np.testing.assert_array_equal(bps_encode_batch([pts, pts[:10]])[0], ref)


def test_torch_encoder_matches_and_is_differentiable():
    clouds = np.stack([cloud(seed=4), cloud(seed=5)])
    t = torch.tensor(clouds, requires_grad=True)
    feat = bps_encode_torch(t)
    assert feat.shape == (2, BPS_NUM_POINTS) and feat.dtype == torch.float64
    expected = np.stack([bps_encode(c) for c in clouds])
    np.testing.assert_allclose(feat.detach().numpy(), expected, atol=1e-6)
    feat.sum().backward()
    assert torch.isfinite(t.grad).all() and t.grad.abs().sum() > 0
    f32 = bps_encode_torch(torch.tensor(clouds[0], dtype=torch.float32))
    assert f32.shape == (BPS_NUM_POINTS,) and f32.dtype == torch.float32


def test_encode_geometry_from_mesh_or_cloud():
    mesh = trimesh.creation.box((0.1, 0.06, 0.04))
    mesh.apply_translation([0, 0, 0.02])  # resting on the table
    from_mesh = bps_encode(to_point_cloud(mesh, 4096, seed=0))
    from_cloud = bps_encode(
        to_point_cloud(trimesh.sample.sample_surface(mesh, 8000, seed=1)[0], 4096, seed=0)
    )
    # the same object, given two ways, encodes to nearly the same feature
    assert np.abs(from_mesh - from_cloud).max() < 5e-3
    assert from_mesh.min() >= 0 and from_mesh.max() < 2 * BPS_RADIUS + 0.1


@pytest.mark.parametrize("bad", [np.zeros((0, 3)), np.zeros((10, 2)), np.full((5, 3), np.inf)])
def test_bad_clouds(bad):
    with pytest.raises(MeshError):
        bps_encode(bad)
    with pytest.raises(MeshError):
        bps_encode_torch(torch.zeros(4, 2))
