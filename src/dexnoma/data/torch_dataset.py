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
