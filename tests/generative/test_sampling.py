"""Sampling: DDPM and DDIM give finite, in-range poses with orthonormal rot6d, seeded;
the direction-canonical frame maps; the normaliser."""

import numpy as np
import pytest
import torch

from dexnoma.errors import ConfigError
from dexnoma.generative.checkpoint import load_model
from dexnoma.generative.normalizer import Normalizer
from dexnoma.generative.sampling import (
    cloud_to_canonical,
    poses_to_object_frame,
    rot_z,
    sample,
    sample_for_cloud,
)
from dexnoma.geometry.rotations import rot6d_to_matrix


@pytest.fixture(scope="module")
def model(tiny_run):
    return load_model(tiny_run)


def _check_poses(poses, model):
    assert np.isfinite(poses).all()
    lo, hi = model.normalizer.pose_lo.numpy(), model.normalizer.pose_hi.numpy()
    keep = np.r_[0:3, 9:25]  # translation and joints clipped to the training range
    assert (poses[..., keep] >= lo[keep] - 1e-6).all()
    assert (poses[..., keep] <= hi[keep] + 1e-6).all()
    r6 = torch.as_tensor(poses[..., 3:9].reshape(-1, 6))
    c0, c1 = r6[:, :3], r6[:, 3:]
    torch.testing.assert_close(c0.norm(dim=1), torch.ones(len(r6)), atol=1e-5, rtol=0)
    torch.testing.assert_close(c1.norm(dim=1), torch.ones(len(r6)), atol=1e-5, rtol=0)
    assert (c0 * c1).sum(1).abs().max() < 1e-5


@pytest.mark.parametrize(("kind", "steps"), [("ddim", 10), ("ddim", 3), ("ddpm", None)])
def test_samples_are_finite_in_range_and_orthonormal(model, tiny_data, kind, steps):
    bps = tiny_data.bps[0].numpy()
    poses = sample(model, bps, n=20, steps=steps, scheduler=kind, seed=3)
    assert poses.shape == (20, 25) and poses.dtype == np.float32
    _check_poses(poses, model)
    again = sample(model, bps, n=20, steps=steps, scheduler=kind, seed=3)
    assert np.array_equal(poses, again)
    other = sample(model, bps, n=20, steps=steps, scheduler=kind, seed=4)
    assert not np.array_equal(poses, other)


def test_several_objects_at_once(model, tiny_data):
    bps = tiny_data.bps.numpy()
    both = sample(model, bps, n=6, steps=5, seed=0)
    assert both.shape == (2, 6, 25)
    _check_poses(both, model)
    assert np.array_equal(both, sample(model, bps, n=6, steps=5, seed=0))


def test_sample_loads_a_run_folder(tiny_run, tiny_data):
    poses = sample(tiny_run, tiny_data.bps[1].numpy(), n=4, steps=2)
    assert poses.shape == (4, 25)


def test_bad_sampling_arguments(model, tiny_data):
    bps = tiny_data.bps[0].numpy()
    with pytest.raises(ConfigError, match="unknown scheduler"):
        sample(model, bps, n=2, scheduler="euler")
    with pytest.raises(ConfigError, match="steps"):
        sample(model, bps, n=2, steps=500)
    with pytest.raises(ConfigError, match="bps"):
        sample(model, bps[:100], n=2)
    with pytest.raises(ConfigError, match="n must be"):
        sample(model, bps, n=0)


def test_canonical_frame_maps_rotate_translation_and_rotation():
    angle = 0.7
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(10, 3))
    can = cloud_to_canonical(pts, angle)
    np.testing.assert_allclose(can @ rot_z(angle).T, pts, atol=1e-12)
    # a direction (cos a, sin a) becomes +x in the canonical frame
    np.testing.assert_allclose(
        cloud_to_canonical(np.array([[np.cos(angle), np.sin(angle), 0.0]]), angle),
        [[1.0, 0.0, 0.0]],
        atol=1e-12,
    )
    pose = np.zeros((1, 25), np.float32)
    pose[0, :3] = [0.1, 0.0, 0.05]
    pose[0, 3:9] = [1, 0, 0, 0, 1, 0]
    pose[0, 9:] = np.linspace(0, 1, 16)
    obj = poses_to_object_frame(pose, angle)
    np.testing.assert_allclose(
        obj[0, :3], [0.1 * np.cos(angle), 0.1 * np.sin(angle), 0.05], atol=1e-6
    )
    R = rot6d_to_matrix(torch.as_tensor(obj[:, 3:9], dtype=torch.float64))[0].numpy()
    np.testing.assert_allclose(R, rot_z(angle), atol=1e-6)
    np.testing.assert_array_equal(obj[0, 9:], pose[0, 9:])


def test_sample_for_cloud_rotates_back(model):
    rng = np.random.default_rng(1)
    cloud = rng.uniform(-0.05, 0.05, size=(500, 3)) + [0, 0, 0.05]
    obj, canon, bps = sample_for_cloud(model, cloud, (0.0, 1.0), n=5, steps=4, seed=0)
    assert bps.shape == (4096,) and obj.shape == canon.shape == (5, 25)
    np.testing.assert_allclose(obj, poses_to_object_frame(canon, np.pi / 2), atol=1e-6)


def test_normalizer_round_trip_and_constant_dimension():
    poses = torch.randn(50, 25)
    poses[:, 7] = 0.3  # a constant dimension
    bps = torch.rand(50, 4096)
    norm = Normalizer.fit(poses, bps.double().sum(0), (bps.double() ** 2).sum(0), 50)
    x = norm.normalize_pose(poses)
    assert x.abs().max() <= 1 + 1e-5 and x[:, 7].abs().max() < 1e-6
    torch.testing.assert_close(norm.denormalize_pose(x), poses, atol=1e-5, rtol=0)
    z = norm.normalize_bps(bps)
    torch.testing.assert_close(z.mean(0), torch.zeros(4096), atol=1e-4, rtol=0)
    assert (norm.bps_std >= 1e-3).all()
