"""The arrays of one pack: a batch of finished units encoded for git, and decoded back.

    arrays = pack_arrays([(unit_index, unit, shard), ...])   # dict of arrays for np.savez
    shards = unit_shards(arrays)                              # the units back as Shards

A pack holds, in the runner's unit order:

- per unit ``(U,)``: ``unit_id``, ``object_id``, ``path``, ``error`` (str, ``''`` if
  none), ``scale``, ``direction_angle``, ``seconds`` (float32), ``direction_index``
  (int16), ``num_poses``, ``num_success``, ``unit_index`` (int32, the unit's row in the
  recipe's unit list), ``seed`` (int64); ``bps`` ``(U, 4096)`` float16 (NaN for a unit
  with an error);
- per pose ``(N,)``: ``pose`` ``(N, 25)`` float16 (direction-canonical frame), ``unit``
  (int32 row within the pack), ``success``, ``augmented`` (bool), ``source_index``
  (int16), ``reason`` (uint8 code into ``reason_names``), ``energy`` (float16);
- ``label_<name>`` ``(N,)``: the grasp labels a model or a selection may use, kept when
  every unit of the pack has them (``LABEL_COLUMNS``: the squeeze filter's scores and
  DexGraspBench's penetration and Q1; float16 or bool);
- ``metric_columns``: ``"name:dtype"`` of the shard columns packs leave out (simulation
  metrics, energy terms); read back they are NaN (float), False (bool) or −1 (int).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from dexnoma.data.shards import Shard
from dexnoma.data.units import UnitSpec
from dexnoma.errors import ConfigError

_POSE_KEYS = ("pose", "success", "augmented", "source_index", "reason", "energy", "bps")
_FILL = {"f": np.nan, "b": False, "i": -1, "u": 0, "U": ""}
LABEL_COLUMNS = (
    "squeeze_force",
    "squeeze_min_finger_force",
    "joint_violation",
    "predicted_hold",
    "dgb_ho_pene",
    "dgb_q1",
)


def pack_arrays(batch: Iterable[tuple[int, UnitSpec, Shard]]) -> dict[str, np.ndarray]:
    """The arrays of one pack from ``(unit_index, unit, shard)`` triples (layout above)."""
    batch = list(batch)
    shards = [s for _, _, s in batch]
    good = [s for s in shards if s.error is None and "pose" in s.arrays]
    n_bps = good[0].arrays["bps"].shape[0] if good else 4096
    reasons = sorted({str(r) for s in good for r in s.arrays["reason"]})
    if len(reasons) > 256:
        raise ConfigError(
            f"{len(reasons)} failure reasons do not fit uint8 codes; pack fewer units"
        )
    code = {r: i for i, r in enumerate(reasons)}
    labels = [k for k in LABEL_COLUMNS if good and all(k in s.arrays for s in good)]
    columns = sorted(
        {
            f"{k}:{v.dtype.str}"
            for s in good
            for k, v in s.arrays.items()
            if k not in _POSE_KEYS and k not in labels
        }
    )

    def per_pose(key: str, dtype) -> np.ndarray:
        parts = [np.asarray(s.arrays[key]) for s in good]
        return np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype)

    def text(values) -> np.ndarray:
        return np.array(list(values), dtype=str).astype("U") if batch else np.zeros(0, "U1")

    pose = per_pose("pose", np.float16).reshape(-1, 25)
    rows = [np.full(len(s.arrays.get("pose", ())), i, np.int32) for i, s in enumerate(shards)]
    kept = {}
    for k in labels:
        kind = np.asarray(good[0].arrays[k]).dtype.kind
        kept[f"label_{k}"] = per_pose(k, bool if kind == "b" else np.float16)
    return {
        **kept,
        "unit_id": text(u.unit_id for _, u, _ in batch),
        "object_id": text(u.object_id for _, u, _ in batch),
        "path": text(u.path for _, u, _ in batch),
        "error": text(s.error or "" for s in shards),
        "scale": np.array([u.scale for _, u, _ in batch], np.float32),
        "direction_index": np.array([u.direction_index for _, u, _ in batch], np.int16),
        "direction_angle": np.array([u.direction_angle for _, u, _ in batch], np.float32),
        "unit_index": np.array([i for i, _, _ in batch], np.int32),
        "num_poses": np.array([len(s.arrays.get("pose", ())) for s in shards], np.int32),
        "num_success": np.array(
            [int(np.sum(s.arrays.get("success", 0))) for s in shards], np.int32
        ),
        "seconds": np.array([s.meta.get("seconds", 0.0) for s in shards], np.float32),
        "seed": np.array([s.meta.get("seed", -1) for s in shards], np.int64),
        "bps": np.stack(
            [np.asarray(s.arrays.get("bps", np.full(n_bps, np.nan))) for s in shards]
        ).astype(np.float16)
        if shards
        else np.zeros((0, n_bps), np.float16),
        "pose": pose,
        "unit": np.concatenate(rows) if rows else np.zeros(0, np.int32),
        "success": per_pose("success", bool),
        "augmented": per_pose("augmented", bool),
        "source_index": per_pose("source_index", np.int16),
        "reason": np.array([code[str(r)] for s in good for r in s.arrays["reason"]], np.uint8),
        "reason_names": np.array(reasons, dtype=str) if reasons else np.zeros(0, "U1"),
        "energy": per_pose("energy", np.float16),
        "metric_columns": np.array(columns, dtype=str) if columns else np.zeros(0, "U1"),
    }


def unit_shards(z: dict[str, np.ndarray], columns: Iterable[str] = ()) -> list[Shard]:
    """The units of one pack as ``Shard`` s for ``store.consolidate`` (float16 → float32).

    ``columns`` (``"name:dtype"``, besides the pack's own ``metric_columns``) are filled
    with NaN / False / −1 so packed and fresh shards have the same column set.
    """
    cols = sorted({*z["metric_columns"].tolist(), *columns})
    starts = np.concatenate([[0], np.cumsum(z["num_poses"])])
    out = []
    for i, uid in enumerate(z["unit_id"].tolist()):
        unit = {
            "object_id": str(z["object_id"][i]),
            "path": str(z["path"][i]),
            "scale": float(z["scale"][i]),
            "direction_index": int(z["direction_index"][i]),
            "direction_angle": float(z["direction_angle"][i]),
        }
        sl = slice(int(starts[i]), int(starts[i + 1]))
        error = str(z["error"][i])
        meta = {
            "unit": unit,
            "unit_id": uid,
            "unit_index": int(z["unit_index"][i]),
            "seed": int(z["seed"][i]),
            "seconds": float(z["seconds"][i]),
            "num_poses": sl.stop - sl.start,
            "num_success": int(z["num_success"][i]),
            "num_optimised": int((~z["augmented"][sl]).sum()),
            "num_success_optimised": int((z["success"][sl] & ~z["augmented"][sl]).sum()),
            "packed": True,
        }
        if error:
            out.append(Shard({}, {**meta, "error": error}))
            continue
        n = sl.stop - sl.start
        arrays = {
            "pose": z["pose"][sl].astype(np.float32),
            "success": z["success"][sl].copy(),
            "augmented": z["augmented"][sl].copy(),
            "source_index": z["source_index"][sl].astype(np.int32),
            "reason": z["reason_names"][z["reason"][sl]].astype("<U24")
            if n
            else np.zeros(0, "<U24"),
            "bps": z["bps"][i].astype(np.float32),
            "energy": z["energy"][sl].astype(np.float32),
        }
        for col in cols:
            name, _, dtype = col.partition(":")
            arrays[name] = np.full(n, _FILL[np.dtype(dtype).kind], dtype=dtype)
        for key in z:
            if key.startswith("label_"):
                values = z[key][sl]
                arrays[key[6:]] = values.copy() if values.dtype == bool else values.astype("<f4")
        out.append(Shard(arrays, meta))
    return out
