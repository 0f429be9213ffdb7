"""The consolidated dataset: one zarr group (schema in ``docs/dataset.md``).

Layout of ``DATASET/data.zarr``:

- ``units/``: one row per work unit: ``object_id``, ``unit_id``, ``path`` (the mesh) (str),
  ``scale``,
  ``direction_angle`` (float32), ``direction_index`` (int32), ``split`` (str), ``bps``
  ``(U, 4096)`` float32 (direction-canonical frame), ``num_poses``, ``num_success``
  (int32), ``seconds`` (float32), ``error`` (str, empty when fine);
- ``poses/``: one row per pose: ``pose`` ``(N, 25)`` float32 (direction-canonical frame),
  ``unit`` (int32 row of ``units``), ``success``, ``augmented`` (bool), ``source_index``
  (int32, the optimised pose an augmented one came from, −1 otherwise), ``reason`` (str),
  ``energy`` and ``energy_<term>`` (float32; an augmented pose carries its source's),
  simulation metrics (float32 / bool / int32);
- attributes: ``schema_version``, ``generator_version``, ``dexnoma_version``, ``config``,
  ``splits`` (object ids per split), ``counts``.
"""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dexnoma import __version__
from dexnoma.data.shards import Shard
from dexnoma.data.units import UnitSpec
from dexnoma.errors import DexnomaError

SCHEMA_VERSION = 1
SPLITS = ("train", "val", "test")
STORE_NAME = "data.zarr"


def assign_splits(
    object_ids: Sequence[str], fractions: tuple[float, float, float], seed: int
) -> dict[str, list[str]]:
    """Objects (never units) into train/val/test by a seeded permutation."""
    ids = sorted(set(object_ids))
    order = np.random.default_rng(seed).permutation(len(ids))
    n_train = int(round(fractions[0] * len(ids)))
    n_val = int(round(fractions[1] * len(ids)))
    if len(ids) >= 3:  # keep every split non-empty when there are enough objects
        n_train = min(max(n_train, 1), len(ids) - 2)
        n_val = min(max(n_val, 1), len(ids) - n_train - 1)
    shuffled = [ids[i] for i in order]
    return {
        "train": sorted(shuffled[:n_train]),
        "val": sorted(shuffled[n_train : n_train + n_val]),
        "test": sorted(shuffled[n_train + n_val :]),
    }


def consolidate(
    folder: Path,
    units: Sequence[UnitSpec],
    shards: Sequence[Shard],
    config: dict,
    generator_version: str,
    split_objects: Sequence[str] | None = None,
) -> Path:
    """Write ``folder/data.zarr`` from the shards of ``units`` (same order); atomic swap.
    ``split_objects``: the objects the splits are drawn over (default those of ``units``;
    a partial dataset passes its recipe's, so that every object keeps its final split)."""
    import zarr

    ids = [u.object_id for u in units] if split_objects is None else list(split_objects)
    splits = assign_splits(ids, tuple(config["split_fractions"]), config["seed"])
    split_of = {o: s for s, ids in splits.items() for o in ids}
    good = [s for s in shards if s.error is None and "pose" in s.arrays]
    # the columns every shard has (a column added by a later version of the pipeline, e.g.
    # the grasp metrics, is left out of a store that mixes shards from before it)
    common = set.intersection(*(set(s.arrays) for s in good)) if good else set()
    pose_keys = sorted(common - {"bps"})
    tmp = folder / (STORE_NAME + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    root = zarr.open_group(str(tmp), mode="w")
    n_bps = good[0].arrays["bps"].shape[0] if good else 4096
    unit_cols = {
        "object_id": np.array([u.object_id for u in units], dtype=str),
        "unit_id": np.array([u.unit_id for u in units], dtype=str),
        "path": np.array([u.path for u in units], dtype=str),
        "scale": np.array([u.scale for u in units], dtype=np.float32),
        "direction_angle": np.array([u.direction_angle for u in units], dtype=np.float32),
        "direction_index": np.array([u.direction_index for u in units], dtype=np.int32),
        "split": np.array([split_of[u.object_id] for u in units], dtype=str),
        "bps": np.stack(
            [
                s.arrays["bps"] if "bps" in s.arrays else np.full(n_bps, np.nan, np.float32)
                for s in shards
            ]
        ),
        "num_poses": np.array([len(s.arrays.get("pose", ())) for s in shards], dtype=np.int32),
        "num_success": np.array(
            [int(s.arrays["success"].sum()) if "success" in s.arrays else 0 for s in shards],
            dtype=np.int32,
        ),
        "seconds": np.array([s.meta.get("seconds", 0.0) for s in shards], dtype=np.float32),
        "error": np.array([s.error or "" for s in shards], dtype=str),
    }
    ug = root.create_group("units")
    for name, col in unit_cols.items():
        _write(ug, name, col)
    pg = root.create_group("poses")
    rows = [np.full(len(s.arrays.get("pose", ())), i, np.int32) for i, s in enumerate(shards)]
    _write(pg, "unit", np.concatenate(rows) if rows else np.zeros(0, np.int32))
    for key in pose_keys:
        _write(pg, key, np.concatenate([s.arrays[key] for s in good]))
    success = unit_cols["num_success"]
    root.attrs.update(
        {
            "schema_version": SCHEMA_VERSION,
            "generator_version": generator_version,
            "dexnoma_version": __version__,
            "config": config,
            "splits": splits,
            "counts": {
                "units": len(units),
                "units_failed": int((unit_cols["error"] != "").sum()),
                "objects": len(split_of),
                "poses": int(unit_cols["num_poses"].sum()),
                "successful_poses": int(success.sum()),
            },
        }
    )
    final = folder / STORE_NAME
    shutil.rmtree(final, ignore_errors=True)
    tmp.rename(final)
    return final


def _write(group, name: str, values: np.ndarray) -> None:
    chunks = (min(max(len(values), 1), 65536),) + values.shape[1:]
    # text as zarr's variable-length UTF-8 strings (fixed-width numpy unicode has no v3 spec)
    dtype = str if values.dtype.kind == "U" else values.dtype
    arr = group.create_array(name, shape=values.shape, dtype=dtype, chunks=chunks)
    if values.size:
        arr[...] = values


def open_store(path: str | Path):
    """Open a dataset (its folder or the ``data.zarr`` inside) read-only."""
    import zarr

    p = Path(path)
    if (p / STORE_NAME).is_dir():
        p = p / STORE_NAME
    try:
        root = zarr.open_group(str(p), mode="r")
        version = root.attrs["schema_version"]
    except Exception:
        raise DexnomaError(
            f"{path} is not a dexnoma dataset (no readable {STORE_NAME}); "
            "create one with `dexnoma generate`"
        ) from None
    if version != SCHEMA_VERSION:
        raise DexnomaError(
            f"{path}: dataset schema {version}, this dexnoma reads {SCHEMA_VERSION}; regenerate it"
        )
    return root


def read_table(path: str | Path, group: str) -> dict[str, np.ndarray]:
    """Every array of ``units`` or ``poses`` as numpy."""
    root = open_store(path)
    g = root[group]
    return {name: np.asarray(g[name][...]) for name in sorted(g.array_keys())}
