"""Packs: a dataset's finished units as compact, checksummed ``.npz`` files for git.

    pack_units("datasets/big", "data/packs/big")        # ship what is finished
    generate_packed("procedural:1000", "datasets/big", config, "data/packs/big")  # resume

A pack ``PACKS/pack_00000.npz`` (``np.savez_compressed``) holds up to ``units_per_pack``
units (or about 15 MB) in the runner's unit order; its arrays are laid out as
``data/pack_arrays.py`` says.

``PACKS/manifest.json`` holds the format version, the recipe (the dataset's
``config.json`` less ``dexnoma_version`` and ``versions``), the recipe's number of units,
its objects and their final train/val/test splits (``objects_planned``, ``splits``), and
per pack its file name, SHA-256, size, counts and unit ids, plus totals. It is rewritten
(atomically) after each pack, so a pack file not in it is an interrupted write and is
overwritten.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from dexnoma.atomic import atomic_path, atomic_write_text
from dexnoma.data.pack_arrays import pack_arrays, unit_shards
from dexnoma.data.pipeline import GenerateConfig
from dexnoma.data.shards import Shard, read_shard, shard_path
from dexnoma.data.store import assign_splits
from dexnoma.data.units import UnitSpec, list_objects, list_units
from dexnoma.errors import ConfigError

PACKS_VERSION = 1
MANIFEST = "manifest.json"
UNITS_PER_PACK = 200
PACK_BYTES = 15_000_000  # estimated (float16 bytes) size at which a pack is closed


def dataset_recipe(dataset_dir: str | os.PathLike) -> dict:
    """``DATASET/config.json`` less ``dexnoma_version`` and ``versions``."""
    path = Path(dataset_dir) / "config.json"
    if not path.is_file():
        raise ConfigError(f"{path} not found; DATASET must be a `dexnoma generate --out` folder")
    recipe = json.loads(path.read_text())
    recipe.pop("dexnoma_version", None)
    recipe.pop("versions", None)
    return recipe


def read_manifest(packs_dir: str | os.PathLike, recipe: dict | None = None) -> dict | None:
    """The manifest of ``packs_dir`` (``None`` if it has none); refuses another recipe."""
    path = Path(packs_dir) / MANIFEST
    if not path.is_file():
        return None
    manifest = json.loads(path.read_text())
    if manifest.get("format_version") != PACKS_VERSION:
        raise ConfigError(
            f"{path}: packs format {manifest.get('format_version')}, this dexnoma reads "
            f"{PACKS_VERSION}; re-pack the dataset into a new folder"
        )
    if recipe is not None and manifest["recipe"] != recipe:
        diff = sorted(
            k for k in {*recipe, *manifest["recipe"]} if recipe.get(k) != manifest["recipe"].get(k)
        )
        raise ConfigError(
            f"{packs_dir} holds another recipe (differs in {', '.join(diff)}); use the "
            "recipe of its manifest.json to resume, or a new packs folder"
        )
    return manifest


def packed_unit_ids(packs_dir: str | os.PathLike, recipe: dict) -> set[str]:
    """Ids of the units in ``packs_dir`` (empty without a manifest); refuses another recipe."""
    manifest = read_manifest(packs_dir, recipe)
    return {u for p in manifest["packs"] for u in p["unit_ids"]} if manifest else set()


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_pack(packs_dir: str | os.PathLike, entry: dict) -> dict[str, np.ndarray]:
    """The arrays of one pack of the manifest, after checking its SHA-256."""
    path = Path(packs_dir) / entry["file"]
    fix = f"delete {path} and its entry in {MANIFEST}, then re-run the pack or generate"
    if not path.is_file():
        raise ConfigError(f"{path} is listed in {MANIFEST} but missing; {fix}")
    if _sha256(path) != entry["sha256"]:
        raise ConfigError(f"{path} does not match its SHA-256 in {MANIFEST}; {fix}")
    with np.load(path, allow_pickle=False) as z:
        return {k: np.asarray(z[k]) for k in z.files}


def _recipe_units(dataset_dir: Path, recipe: dict) -> list[UnitSpec]:
    objects = list_objects(recipe["objects"], dataset_dir, seed=recipe["seed"])
    return list_units(objects, recipe["directions"], tuple(recipe["scales"]))


def pack_units(
    dataset_dir: str | os.PathLike,
    packs_dir: str | os.PathLike,
    max_units: int | None = None,
    units_per_pack: int = UNITS_PER_PACK,
) -> list[Path]:
    """Pack the finished shards of ``dataset_dir`` not yet in ``packs_dir``; new pack paths.

    Shards are read (checksums verified) in the runner's unit order; at most ``max_units``
    are packed. Units with an error are packed too (no poses).
    """
    if units_per_pack < 1 or (max_units is not None and max_units < 0):
        raise ConfigError("units_per_pack must be >= 1 and max_units >= 0")
    folder, packs = Path(dataset_dir), Path(packs_dir)
    recipe = dataset_recipe(folder)
    manifest = read_manifest(packs, recipe) or {
        "format_version": PACKS_VERSION,
        "recipe": recipe,
        "packs": [],
    }
    units = _recipe_units(folder, recipe)
    manifest["units_planned"] = len(units)
    manifest["objects_planned"] = sorted({u.object_id for u in units})  # fixes the splits
    # the final splits, listed (every object keeps its split while the campaign grows)
    manifest["splits"] = assign_splits(
        manifest["objects_planned"], tuple(recipe["split_fractions"]), recipe["seed"]
    )
    done = {u for p in manifest["packs"] for u in p["unit_ids"]}
    written: list[Path] = []
    batch: list[tuple[int, UnitSpec, Shard]] = []
    size = 0
    left = len(units) if max_units is None else max_units
    for index, unit in enumerate(units):
        if left == 0:
            break
        if unit.unit_id in done:
            continue
        shard = read_shard(shard_path(folder / "shards", unit.unit_id))
        if shard is None:
            continue
        batch.append((index, unit, shard))
        left -= 1
        size += _estimate(shard)
        if len(batch) >= units_per_pack or size >= PACK_BYTES:
            written.append(_flush(packs, manifest, batch))
            batch, size = [], 0
    if batch:
        written.append(_flush(packs, manifest, batch))
    if not (packs / MANIFEST).is_file():
        _write_manifest(packs, manifest)
    return written


def _estimate(shard: Shard) -> int:
    """Bytes of a unit in a pack before compression (an upper bound of its packed size)."""
    return 2 * 4096 + 64 + 62 * len(shard.arrays.get("pose", ()))


def _flush(packs: Path, manifest: dict, batch: list[tuple[int, UnitSpec, Shard]]) -> Path:
    arrays = pack_arrays(batch)
    path = packs / f"pack_{len(manifest['packs']):05d}.npz"
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)
    manifest["packs"].append(
        {
            "file": path.name,
            "sha256": _sha256(path),
            "bytes": path.stat().st_size,
            "num_units": len(batch),
            "num_poses": int(len(arrays["pose"])),
            "num_success": int(arrays["success"].sum()),
            "unit_ids": [u.unit_id for _, u, _ in batch],
        }
    )
    _write_manifest(packs, manifest)
    return path


def _write_manifest(packs: Path, manifest: dict) -> None:
    entries = manifest["packs"]
    manifest["totals"] = {
        "packs": len(entries),
        "units": sum(p["num_units"] for p in entries),
        "poses": sum(p["num_poses"] for p in entries),
        "successful_poses": sum(p["num_success"] for p in entries),
        "bytes": sum(p["bytes"] for p in entries),
    }
    atomic_write_text(packs / MANIFEST, json.dumps(manifest, indent=1))


def packed_shards(packs_dir: str | os.PathLike, recipe: dict | None = None) -> dict[str, Shard]:
    """Every packed unit as a ``Shard`` (unit id → shard), checksums verified.

    Pass this as ``generate(..., skip_units=...)``: the units count as finished.
    """
    manifest = read_manifest(packs_dir, recipe)
    if manifest is None:
        return {}
    packs = [read_pack(packs_dir, entry) for entry in manifest["packs"]]
    columns = {c for z in packs for c in z["metric_columns"].tolist()}
    return {s.meta["unit_id"]: s for z in packs for s in unit_shards(z, columns)}


def generate_packed(
    objects_spec: str,
    out: str | os.PathLike,
    config: GenerateConfig,
    packs_dir: str | os.PathLike,
    **kwargs,
) -> dict:
    """Resume a campaign from ``packs_dir``, run the rest into ``out``, pack what is new.

    ``kwargs`` go to ``runner.generate``. The summary gains ``packs`` (new pack files and
    the manifest's totals).
    """
    from dexnoma.data.runner import generate, run_recipe

    skip = packed_shards(packs_dir, run_recipe(objects_spec, config))
    summary = generate(objects_spec, out, config, skip_units=skip, **kwargs)
    new = pack_units(out, packs_dir)
    totals = read_manifest(packs_dir)["totals"]
    summary["packs"] = {"dir": str(packs_dir), "new": [p.name for p in new], **totals}
    return summary


def unpack(packs_dir: str | os.PathLike, out: str | os.PathLike, partial: bool = False) -> dict:
    """Write ``out/config.json`` and ``out/data.zarr`` from the packs (no shards needed).

    Refuses an incomplete campaign unless ``partial``. The splits are drawn over every
    object of the recipe (``objects_planned``), so a partial unpack puts each object in
    the split the finished campaign gives it.
    """
    from dexnoma.data.store import consolidate

    manifest = read_manifest(packs_dir)
    if manifest is None:
        raise ConfigError(f"no {MANIFEST} in {packs_dir}; make packs with `dexnoma dataset pack`")
    recipe = manifest["recipe"]
    shards = sorted(packed_shards(packs_dir).values(), key=lambda s: s.meta["unit_index"])
    planned = manifest.get("units_planned", len(shards))
    if len(shards) < planned and not partial:
        raise ConfigError(
            f"{packs_dir} holds {len(shards)} of the recipe's {planned} units; finish the "
            "campaign with `dexnoma generate --packs`, or pass --partial"
        )
    folder = Path(out)
    config_path = folder / "config.json"
    if config_path.is_file() and dataset_recipe(folder) != recipe:
        raise ConfigError(f"{folder} holds another recipe; unpack into a new folder")
    from dexnoma import __version__
    from dexnoma.provenance import versions

    folder.mkdir(parents=True, exist_ok=True)
    doc = {**recipe, "dexnoma_version": __version__, "versions": versions()}
    atomic_write_text(config_path, json.dumps(doc, indent=1))
    units = [UnitSpec(**s.meta["unit"]) for s in shards]
    store = consolidate(
        folder,
        units,
        shards,
        recipe,
        recipe["generator_version"],
        split_objects=manifest.get("objects_planned"),
    )
    return {
        "out": str(folder),
        "store": str(store),
        "num_units": len(units),
        "num_units_planned": planned,
        "num_poses": int(sum(s.meta["num_success"] for s in shards)),
    }
