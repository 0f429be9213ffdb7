"""``generate``: list units, skip finished shards, run the rest, consolidate.

    summary = generate("procedural:200", "datasets/ref", GenerateConfig(directions=4))

Re-running the same call resumes: finished units (valid shards) are skipped, partial or
corrupt shards are redone. The dataset folder holds ``config.json`` (the recipe: a
different recipe in the same folder is refused), ``shards/``, ``objects/`` (procedural
objects) and ``data.zarr`` (rebuilt from all shards at the end, in unit order, so a resumed
run gives exactly the dataset of an uninterrupted one).
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Mapping
from pathlib import Path

from dexnoma import __version__
from dexnoma.atomic import atomic_write_text
from dexnoma.data.backends import BACKENDS, run_local, run_ray
from dexnoma.data.pipeline import GenerateConfig, generator_version
from dexnoma.data.shards import Shard, read_shard, shard_path, write_shard
from dexnoma.data.store import consolidate
from dexnoma.data.units import list_objects, list_units
from dexnoma.errors import ConfigError
from dexnoma.provenance import versions


def run_recipe(objects_spec: str, config: GenerateConfig) -> dict:
    """The recipe of a run as ``config.json`` records it (JSON values, less
    ``dexnoma_version`` and ``versions``, which record what made it)."""
    recipe = {"objects": str(objects_spec), "generator_version": generator_version(config.task)}
    return json.loads(json.dumps({**recipe, **config.to_dict()}))


def _check_config(folder: Path, objects_spec: str, config: GenerateConfig) -> dict:
    recipe = run_recipe(objects_spec, config)
    path = folder / "config.json"
    if path.is_file():
        previous = json.loads(path.read_text())
        previous.pop("dexnoma_version", None)
        previous.pop("versions", None)
        if previous != recipe:
            raise ConfigError(
                f"{folder} was generated with another recipe (see its "
                "config.json); use the same options to resume or a new --out"
            )
    else:
        doc = {**recipe, "dexnoma_version": __version__, "versions": versions()}
        atomic_write_text(path, json.dumps(doc, indent=1))
    return recipe


def generate(
    objects_spec: str,
    out: str | os.PathLike,
    config: GenerateConfig,
    backend: str = "local",
    workers: int | None = None,
    ray_address: str | None = None,
    show_progress: bool = True,
    skip_units: Mapping[str, Shard] | None = None,
) -> dict:
    """Run (or resume) a dataset generation; returns the JSON summary.

    ``skip_units`` (unit id → shard, e.g. ``packs.packed_shards``): units finished
    elsewhere; they are not rerun, need no shard file, and their shard is consolidated
    when ``shards/`` has no valid one.
    """
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; valid: {', '.join(BACKENDS)}")
    t0 = time.perf_counter()
    folder = Path(out)
    config.validate_recipe()
    recipe = _check_config(folder, objects_spec, config)
    objects = list_objects(objects_spec, folder, seed=config.seed)
    units = list_units(objects, config.directions, config.scales)
    shard_dir = folder / "shards"
    shards = {u.unit_id: read_shard(shard_path(shard_dir, u.unit_id)) for u in units}
    for uid, shard in (skip_units or {}).items():
        if uid in shards and shards[uid] is None:
            shards[uid] = shard
    todo = [u for u in units if shards[u.unit_id] is None]
    workers = workers or os.cpu_count() or 1
    bar = _progress(len(units), len(units) - len(todo), show_progress)
    successes = sum(s.meta.get("num_success", 0) for s in shards.values() if s is not None)
    if todo:
        stream = (
            run_local(todo, config, workers)
            if backend == "local"
            else run_ray(todo, config, workers, ray_address)
        )
        for unit, shard in stream:
            write_shard(shard_path(shard_dir, unit.unit_id), shard)
            shards[unit.unit_id] = shard
            successes += shard.meta.get("num_success", 0)
            if bar is not None:
                bar.set_postfix(successes=successes)
                bar.update(1)
            if shard.error:
                sys.stderr.write(f"\ngenerate: {unit.object_id}: {shard.error}\n")
    if bar is not None:
        bar.close()
    ordered = [shards[u.unit_id] for u in units]
    store = consolidate(folder, units, ordered, recipe, recipe["generator_version"])
    failed = sorted({u.object_id for u, s in zip(units, ordered, strict=True) if s.error})
    optimised = sum(s.meta.get("num_optimised", 0) for s in ordered)
    opt_success = sum(s.meta.get("num_success_optimised", 0) for s in ordered)
    summary = {
        "out": str(folder),
        "store": str(store),
        "num_objects": len(objects),
        "num_units": len(units),
        "num_units_run": len(todo),
        "num_poses": int(sum(s.meta.get("num_success", 0) for s in ordered)),
        "num_optimised": int(optimised),
        "optimised_success_rate": opt_success / optimised if optimised else 0.0,
        "failed_objects": failed,
        "backend": backend,
        "workers": workers,
        "seconds": round(time.perf_counter() - t0, 3),
    }
    atomic_write_text(folder / "summary.json", json.dumps(summary, indent=1))
    return summary


def _progress(total: int, done: int, show: bool):
    if not show:
        return None
    from tqdm import tqdm

    return tqdm(
        total=total, initial=done, unit="unit", desc="generate", file=sys.stderr, dynamic_ncols=True
    )
