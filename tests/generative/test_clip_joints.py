"""Clipping the training poses' joints to the hand's limits (``dexnoma train --clip-joints``)."""

import json

import numpy as np
import pytest
import torch

from dexnoma.cli import main
from dexnoma.generative.data import TensorPoseDataset, clip_training_joints
from dexnoma.generative.errors import TrainingDataError
from dexnoma.hand import load_hand


def _out_of_limits(poses: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    q = poses[:, 9:]
    return ((q < lo) | (q > hi)).any(axis=1)


def test_clip_training_joints_clips_only_the_joints_and_counts_the_changed_poses():
    hand = load_hand("allegro")
    lo, hi = hand.joint_lower.float(), hand.joint_upper.float()
    g = torch.Generator().manual_seed(0)
    poses = torch.rand(50, 25, generator=g) * 4 - 2  # joints well beyond the limits
    poses[:10, 9:] = (lo + hi) / 2  # 10 poses inside
    before = poses.clone()
    train = TensorPoseDataset(poses[:30], torch.zeros(30, 4096))
    val = TensorPoseDataset(poses[30:], torch.zeros(20, 4096))
    expected = int(_out_of_limits(before.numpy(), lo.numpy(), hi.numpy()).sum())
    assert clip_training_joints([train, val, None], lo, hi) == expected == 40
    after = torch.cat([train.poses, val.poses])
    assert torch.equal(after[:, :9], before[:, :9])  # position and rotation untouched
    assert ((after[:, 9:] >= lo) & (after[:, 9:] <= hi)).all()
    inside = (before[:, 9:] >= lo) & (before[:, 9:] <= hi)
    assert torch.equal(after[:, 9:][inside], before[:, 9:][inside])
    assert clip_training_joints([train, val], lo, hi) == 0  # idempotent


def test_clip_training_joints_refuses_a_dataset_without_a_poses_tensor():
    class Items(torch.utils.data.Dataset):
        def __len__(self):
            return 1

        def __getitem__(self, i):
            return {"pose": torch.zeros(25), "bps": torch.zeros(4096)}

    hand = load_hand("allegro")
    with pytest.raises(TrainingDataError, match="no \\(N, 25\\) poses tensor"):
        clip_training_joints([Items()], hand.joint_lower, hand.joint_upper)


def test_train_cli_clip_joints_records_the_changed_poses(tiny_npz, tmp_path, capsys):
    hand = load_hand("allegro")
    with np.load(tiny_npz) as z:
        poses = z["poses"]
    lo, hi = hand.joint_lower.numpy(), hand.joint_upper.numpy()
    expected = int(_out_of_limits(poses.astype(np.float32), lo.astype(np.float32),
                                  hi.astype(np.float32)).sum())  # fmt: skip
    out = tmp_path / "run"
    args = ["train", "--data", str(tiny_npz), "--preset", "compact", "--out", str(out)]
    fast = ["--epochs", "1", "--batch-size", "64", "--device", "cpu", "--no-tensorboard"]
    assert main([*args, *fast, "--clip-joints", "--json"]) == 0
    capsys.readouterr()
    info = json.loads((out / "config.json").read_text())["data"]
    assert info["clipped_joints"] == {"hand": "allegro", "poses_changed": expected}
