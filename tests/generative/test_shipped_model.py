"""The model shipped in the package loads and samples sane poses right after install."""

import numpy as np
import pytest
import torch

from dexnoma.generative.checkpoint import MODEL_FILE, load_model, shipped_model_path
from dexnoma.generative.sampling import sample
from dexnoma.geometry.rotations import rot6d_to_matrix
from dexnoma.objects.bps import bps_encode

SHIPPED = shipped_model_path() / MODEL_FILE


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped model in this checkout")
def test_shipped_model_samples_valid_poses():
    assert SHIPPED.stat().st_size <= 25 * 2**20
    model = load_model(None)
    assert model.config.preset == "small"
    rng = np.random.default_rng(0)
    cloud = rng.normal(size=(3000, 3)) * [0.03, 0.03, 0.06] + [0.0, 0.0, 0.06]
    poses = sample(model, bps_encode(cloud), 32, steps=10, seed=0)
    assert poses.shape == (32, 25) and np.isfinite(poses).all()
    rot = rot6d_to_matrix(torch.as_tensor(poses[:, 3:9], dtype=torch.float64))
    eye = torch.eye(3, dtype=torch.float64).expand_as(rot)
    assert torch.allclose(rot.transpose(-1, -2) @ rot, eye, atol=1e-5)
    # push poses in the canonical frame: the hand starts behind the object (−x side)
    assert np.median(poses[:, 0]) < 0.0
