"""The store keeps the pose columns that every shard has."""

from __future__ import annotations

import numpy as np

from dexnoma.data.shards import Shard
from dexnoma.data.store import consolidate, read_table
from dexnoma.data.units import UnitSpec


def _unit_and_shard(object_id: str, extra: dict) -> tuple[UnitSpec, Shard]:
    unit = UnitSpec(object_id, f"{object_id}.obj", 1.0, 0, 0.0)
    arrays = {
        "pose": np.zeros((2, 25), np.float32),
        "success": np.array([True, False]),
        "bps": np.zeros(4096, np.float32),
        **extra,
    }
    return unit, Shard(arrays, {"unit": {}, "unit_id": unit.unit_id})


def test_a_column_missing_from_older_shards_is_left_out(tmp_path):
    old = _unit_and_shard("a", {})
    new = _unit_and_shard("b", {"dgb_q1": np.array([0.1, 0.0], np.float32)})
    units, shards = zip(old, new, strict=True)
    consolidate(tmp_path, units, shards, {"split_fractions": [1.0, 0.0, 0.0], "seed": 0}, "1")
    poses = read_table(tmp_path, "poses")
    assert "dgb_q1" not in poses and len(poses["pose"]) == 4
    assert poses["success"].tolist() == [True, False, True, False]
    both = _unit_and_shard("c", {"dgb_q1": np.array([0.2, 0.3], np.float32)})
    units, shards = zip(new, both, strict=True)
    consolidate(tmp_path, units, shards, {"split_fractions": [1.0, 0.0, 0.0], "seed": 0}, "1")
    assert read_table(tmp_path, "poses")["dgb_q1"].tolist() == [
        np.float32(0.1),
        0.0,
        np.float32(0.2),
        np.float32(0.3),
    ]
