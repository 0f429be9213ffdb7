"""Robust labels for a shipped dataset: a resumable relabelling campaign over its packs.

    summary = relabel("data/reference", "data/robust", WorldsConfig(worlds=8))

Every unit of the packs, in unit-id order, gets robust labels (``sim/robust_labels.py``)
for its successes (the optimised poses and the kept perturbations) and for the optimised
failures that moved the object (``off_target``, ``rotated``, ``toppled``: the failures
near a success; a pose that never moved it or started inside it stays a plain negative),
each pushed in the M worlds in the unit's canonical frame with the recipe's validation
settings. ``units_per_pack`` finished units make one pack ``OUT/pack_NNNNN.npz``, written
atomically, then ``OUT/manifest.json`` (the worlds' config and draws, the reason codes,
per pack its units and counts, the totals); a run resumes after the last finished pack
(at most one pack of work is lost), and refuses an ``OUT`` made with other worlds.

A pack's arrays, ``P`` labelled poses of its units: ``unit_ids (U,)``,
``unit_offsets (U + 1,)`` (unit ``u``'s rows are ``offsets[u]:offsets[u + 1]``),
``pose_index (P,)`` (the row of the unit's pose in the dataset), ``p_success (P,)``,
``p_topple (P,)``, ``world_success (P, M)`` and ``world_reason (P, M)`` (codes into
``manifest["reasons"]``, ``sim.trial.REASONS``).
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from dexnoma.errors import ConfigError

NEAR_FAILURES = ("off_target", "rotated", "toppled")
MANIFEST = "manifest.json"


def unit_targets(arrays: dict[str, np.ndarray]) -> np.ndarray:
    """The rows of a unit's poses to relabel: successes and the failures near them."""
    success = np.asarray(arrays["success"], bool)
    near = np.isin(np.asarray(arrays["reason"]).astype(str), NEAR_FAILURES)
    optimised = ~np.asarray(arrays["augmented"], bool)
    return np.flatnonzero(success | (near & optimised))


def label_unit(shard, worlds_config, validate_config, workers: int = 1) -> dict:
    """The robust labels of one unit's ``unit_targets`` (a ``Shard`` of the packs)."""
    from dexnoma.data.pipeline import canonical_object
    from dexnoma.sim.robust_labels import world_labels
    from dexnoma.sim.trial import REASONS

    rows = unit_targets(shard.arrays)
    m = worlds_config.worlds
    if len(rows) == 0:
        return {
            "pose_index": rows.astype(np.int32), "p_success": np.zeros(0, np.float32),
            "p_topple": np.zeros(0, np.float32), "world_success": np.zeros((0, m), bool),
            "world_reason": np.zeros((0, m), np.uint8),
        }  # fmt: skip
    u = shard.meta["unit"]
    mesh, parts = canonical_object(u["path"], u["scale"], u["direction_angle"])
    poses = shard.arrays["pose"][rows].astype(np.float64)
    labels = world_labels(mesh, parts, poses, (1.0, 0.0, 0.0), worlds_config, validate_config,
                          workers)  # fmt: skip
    code = {r: i for i, r in enumerate(REASONS)}
    return {
        "pose_index": rows.astype(np.int32),
        "p_success": labels["p_success"].astype(np.float32),
        "p_topple": labels["p_topple"].astype(np.float32),
        "world_success": labels["world_success"],
        "world_reason": np.vectorize(code.__getitem__, otypes=[np.uint8])(labels["world_reason"]),
    }


def read_relabel_manifest(out: str | Path) -> dict | None:
    path = Path(out) / MANIFEST
    return json.loads(path.read_text()) if path.is_file() else None


def relabel(
    packs: str | Path,
    out: str | Path,
    worlds_config,
    max_units: int | None = None,
    units_per_pack: int = 25,
    workers: int = 1,
    progress=None,
) -> dict:
    """Run (or resume) the campaign of the module docstring over the units of ``packs``;
    at most ``max_units`` new units this call. Returns the manifest's totals and what this
    call did."""
    from dexnoma.atomic import atomic_savez, atomic_write_text
    from dexnoma.data.packs import packed_shards, read_manifest
    from dexnoma.sim.robust_labels import label_worlds
    from dexnoma.sim.trial import REASONS
    from dexnoma.sim.validate import ValidateConfig

    worlds_config.validate()
    source = read_manifest(packs)
    if source is None:
        raise ConfigError(f"{packs} holds no packs (manifest.json); pass a packs folder")
    recipe = source["recipe"]
    vcfg = dataclasses.replace(
        ValidateConfig(hand=recipe.get("hand", "allegro")), **(recipe.get("validate") or {})
    )
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    worlds = {"config": worlds_config.to_dict(),
              "draws": [w.to_dict() for w in label_worlds(worlds_config)]}  # fmt: skip
    manifest = read_relabel_manifest(out) or {
        "format_version": 1, "source": str(packs), "recipe": recipe, "worlds": worlds,
        "near_failures": list(NEAR_FAILURES), "reasons": list(REASONS), "packs": [],
    }  # fmt: skip
    if json.loads(json.dumps(manifest["worlds"])) != json.loads(json.dumps(worlds)):
        raise ConfigError(
            f"{out} holds labels of other worlds; use a new folder or the same --worlds"
        )
    if manifest["recipe"] != recipe:
        raise ConfigError(f"{out} relabels another dataset recipe than {packs}'s")
    done = {u for p in manifest["packs"] for u in p["units"]}
    shards = packed_shards(packs)
    todo = [k for k in sorted(shards) if k not in done and shards[k].arrays]
    if max_units is not None:
        todo = todo[:max_units]
    t0 = time.perf_counter()
    new_units = 0
    for start in range(0, len(todo), units_per_pack):
        batch = todo[start : start + units_per_pack]
        parts = [label_unit(shards[k], worlds_config, vcfg, workers) for k in batch]
        offsets = np.cumsum([0] + [len(p["pose_index"]) for p in parts]).astype(np.int64)
        arrays = {
            name: np.concatenate([p[name] for p in parts])
            for name in ("pose_index", "p_success", "p_topple", "world_success", "world_reason")
        }
        name = f"pack_{len(manifest['packs']):05d}.npz"
        atomic_savez(out / name, unit_ids=np.array(batch), unit_offsets=offsets, **arrays)
        manifest["packs"].append({
            "file": name, "units": batch, "poses": int(offsets[-1]),
            "robust": int((arrays["p_success"] >= 0.5).sum()),
            "bytes": (out / name).stat().st_size,
        })  # fmt: skip
        manifest["totals"] = {
            "units": sum(len(p["units"]) for p in manifest["packs"]),
            "poses": sum(p["poses"] for p in manifest["packs"]),
            "robust": sum(p["robust"] for p in manifest["packs"]),
            "bytes": sum(p["bytes"] for p in manifest["packs"]),
        }
        atomic_write_text(out / MANIFEST, json.dumps(manifest, indent=1))
        new_units += len(batch)
        if progress is not None:
            progress(manifest["totals"], time.perf_counter() - t0)
    totals = manifest.get("totals", {"units": 0, "poses": 0, "robust": 0, "bytes": 0})
    remaining = sum(1 for k in shards if shards[k].arrays) - totals["units"]
    return {"out": str(out), **totals, "new_units": new_units, "remaining_units": remaining,
            "seconds": round(time.perf_counter() - t0, 3)}  # fmt: skip


def read_relabel_pack(out: str | Path, entry: dict) -> dict[str, np.ndarray]:
    """One pack's arrays (``entry``: its manifest entry); never unpickles."""
    with np.load(Path(out) / entry["file"], allow_pickle=False) as z:
        return {k: z[k] for k in z.files}
