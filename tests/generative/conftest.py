"""A tiny synthetic task and one trained tiny run shared by the generative tests."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from generative_fixtures import synthetic, tiny_config

from dexnoma.generative.data import TensorPoseDataset


@pytest.fixture(scope="session")
def tiny_data():
    poses, bps, obj = synthetic()
    return TensorPoseDataset(poses, bps, obj)


@pytest.fixture(scope="session")
def tiny_npz(tmp_path_factory):
    poses, bps, obj = synthetic(n=120)
    path = tmp_path_factory.mktemp("data") / "tiny.npz"
    np.savez(path, poses=poses.numpy(), bps=bps.numpy(), object_index=obj.numpy())
    return path


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory, tiny_data):
    """A finished 4-epoch tiny run folder."""
    from dexnoma.generative.train import train

    out = tmp_path_factory.mktemp("run") / "tiny"
    before = torch.get_num_threads()
    torch.set_num_threads(1)  # session fixtures run before the per-test thread fixture
    try:
        train(
            tiny_config(),
            tiny_data,
            tiny_data.subset(torch.arange(8)),
            out,
            device="cpu",
            progress=False,
            tensorboard=False,
        )
    finally:
        torch.set_num_threads(before)
    return out


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """One intra-op thread: on a shared 2-core machine, 2 OpenMP threads competing with
    other processes make these tiny models ~10x slower. Restored afterwards."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
