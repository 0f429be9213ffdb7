"""Readers over a consolidated dataset: a torch ``Dataset`` for training and the BPS table
for retrieval (the nearest-neighbour baseline)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from dexnoma.data.store import SPLITS, read_table
from dexnoma.errors import ConfigError


def _check_split(split: str) -> None:
    if split not in SPLITS:
        raise ConfigError(f"unknown split {split!r}; valid: {', '.join(SPLITS)}")


class PoseDataset(Dataset):
    """Successful poses of one split with their unit's BPS.

    Items are ``{"pose": (25,) float32, "bps": (4096,) float32, "unit": int}`` in the
    direction-canonical frame. Arrays are read into memory once.
    """

    def __init__(self, path: str | Path, split: str = "train", successful_only: bool = True):
        _check_split(split)
        units = read_table(path, "units")
        poses = read_table(path, "poses")
        in_split = units["split"] == split
        keep = in_split[poses["unit"]] if len(poses.get("unit", ())) else np.zeros(0, bool)
        if successful_only and len(keep):
            keep &= poses["success"]
        self.poses = torch.as_tensor(poses["pose"][keep]) if keep.any() else torch.zeros(0, 25)
        self.unit = torch.as_tensor(poses["unit"][keep].astype(np.int64))
        self.bps = torch.as_tensor(units["bps"])
        self.object_ids = units["object_id"]

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    def __getitem__(self, i: int) -> dict:
        u = int(self.unit[i])
        return {"pose": self.poses[i], "bps": self.bps[u], "unit": u}


@dataclass
class RetrievalIndex:
    """Per unit of a split: ``object_id``, ``direction_angle``, ``bps (U, 4096)`` and the
    unit's successful poses ``poses[u] (n_u, 25)`` (direction-canonical frame)."""

    object_id: np.ndarray
    direction_angle: np.ndarray
    bps: np.ndarray
    poses: list[np.ndarray]

    def nearest(self, bps: np.ndarray) -> int:
        """Row of the unit whose BPS is closest (Euclidean) to ``bps (4096,)``."""
        return int(np.argmin(np.linalg.norm(self.bps - bps[None], axis=1)))


def retrieval_index(path: str | Path, split: str = "train") -> RetrievalIndex:
    _check_split(split)
    units = read_table(path, "units")
    poses = read_table(path, "poses")
    rows = np.flatnonzero((units["split"] == split) & (units["error"] == ""))
    ok = poses["success"] if len(poses.get("unit", ())) else np.zeros(0, bool)
    per_unit = [poses["pose"][(poses["unit"] == r) & ok] for r in rows]
    return RetrievalIndex(
        units["object_id"][rows], units["direction_angle"][rows], units["bps"][rows], per_unit
    )


class PartialViewDataset(Dataset):
    """A ``PoseDataset`` of which a seeded ``fraction`` of the poses is conditioned on one
    of its unit's partial camera views (``data/partial_views.py``) instead of the full
    cloud: the view's BPS, and the pose moved into the view's frame (the reconstruction's,
    where a robot would plan it). Which poses and which view is fixed per pose by ``seed``
    (every epoch the same: a resumed run trains on the same items); a unit without a valid
    view keeps the full cloud. Items as ``PoseDataset``'s."""

    def __init__(self, base: PoseDataset, views, fraction: float, seed: int = 0):
        from dexnoma.data.partial_views import poses_into_view

        if not 0.0 <= fraction <= 1.0:
            raise ConfigError(f"--partial-fraction must be in [0, 1], got {fraction}")
        n, n_views = len(base), views.bps.shape[1]
        rng = np.random.default_rng(seed)
        unit = base.unit.numpy()
        pick = rng.random(n) < fraction
        view = rng.integers(0, n_views, n)
        use = pick & views.valid[unit, view]
        self.view = torch.as_tensor(np.where(use, view, -1))
        poses = base.poses.numpy().astype(np.float64)
        idx = np.flatnonzero(use)
        poses[idx] = poses_into_view(poses[idx], views.T[unit[idx], view[idx]])
        self.poses = torch.as_tensor(poses.astype(np.float32))
        self.unit = base.unit
        self.bps = base.bps
        self.bps_view = torch.as_tensor(views.bps)
        self.object_ids = base.object_ids
        self.num_partial = int(use.sum())

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    def get_batch(self, idx) -> dict:
        idx = torch.as_tensor(idx, dtype=torch.int64)
        u, v = self.unit[idx], self.view[idx]
        bps = self.bps[u].clone()
        partial = v >= 0
        bps[partial] = self.bps_view[u[partial], v[partial]]
        return {"pose": self.poses[idx], "bps": bps}

    def __getitem__(self, i: int) -> dict:
        batch = self.get_batch([i])
        return {"pose": batch["pose"][0], "bps": batch["bps"][0], "unit": int(self.unit[i])}
